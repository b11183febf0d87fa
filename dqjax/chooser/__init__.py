"""The default's evidence and decision, on the host in NumPy, apart from the filter classes
(:mod:`dqjax.filters`, whose :class:`~dqjax.filters.Auto` asks them): the increments' noise
models (:mod:`~dqjax.chooser.noise`), each candidate's predicted one-frame RPE and its
standard error (:mod:`~dqjax.chooser.risk`), the decision per block
(:mod:`~dqjax.chooser.decide`), the stretches of a trajectory that are judged apart
(:mod:`~dqjax.chooser.stretches`), a loess's equivalent kernels
(:mod:`~dqjax.chooser.equivalent`) and the noise propagated through them: the covariance of its
output (:mod:`~dqjax.chooser.propagate`)."""
