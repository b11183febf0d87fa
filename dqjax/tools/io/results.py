"""evo's results file (``evo_ape ... --save_results a.zip``, read by ``evo_res``): the
absolute trajectory error of one estimate, as ``evo_ape`` keeps it, written with evo's own
:class:`evo.core.result.Result` and ``save_res_file`` (evo, the ``evo`` extra: ``pip install
'dqjax[evo]'``), so that ``evo_res`` reads it as it reads its own.

What it holds (evo 1.38's layout): ``info`` (the title ``evo_ape`` gives the translation
part's APE with the alignment used, the label ``APE (m)``, the names of the reference and the
estimate), ``stats`` (``rmse``, ``mean``, ``median``, ``std``, ``min``, ``max``, ``sse`` of the
position errors), the arrays ``error_array``, ``timestamps``, ``seconds_from_start``,
``distances_from_start`` (along the reference) and ``distances`` (along the estimate), and the
matched trajectories (the reference, and the estimate after the alignment).
"""

from __future__ import annotations

import io as _io
import os
from typing import Any

import numpy as np

from .common import atomic_write, rt_from_dq

__all__ = ["write_results", "TITLES"]

TITLES = {
    "none": "\n(not aligned)",
    "se3": "\n(with SE(3) Umeyama alignment)",
    "sim3": "\n(with Sim(3) Umeyama alignment)",
    "origin": "\n(with origin alignment)",
}
"""What ``evo_ape`` adds to its title for each alignment."""


def _evo() -> Any:
    try:
        from evo.core import result, trajectory
        from evo.tools import file_interface
    except ImportError:
        raise ImportError(
            "a results file is written with evo itself: pip install 'dqjax[evo]'"
        ) from None
    return result, trajectory, file_interface


def write_results(
    path: str | os.PathLike,
    report: Any,
    est_name: str,
    ref_name: str,
    overwrite: bool = False,
) -> None:
    """Write the ATE (position) of ``report`` (:func:`dqjax.metrics.report`, whose
    ``matches`` it keeps) to ``path`` as evo's results file (module doc), the estimate and
    the reference named ``est_name`` and ``ref_name`` (``evo_res`` labels its rows by
    ``est_name``). An existing ``path`` is replaced only with ``overwrite``."""
    result, trajectory, file_interface = _evo()
    m = report.matches
    if m is None:
        raise ValueError("write_results: the report keeps no matched samples")
    err = np.asarray(m.ate_t, np.float64)
    res = result.Result()
    res.add_info({
        "title": "APE w.r.t. translation part (m)" + TITLES[report.align],
        "ref_name": ref_name,
        "est_name": est_name,
        "label": "APE (m)",
    })  # fmt: skip
    res.add_stats({
        "rmse": float(np.sqrt(np.mean(err**2))),
        "mean": float(np.mean(err)),
        "median": float(np.median(err)),
        "std": float(np.std(err)),
        "min": float(np.min(err)),
        "max": float(np.max(err)),
        "sse": float(np.sum(err**2)),
    })  # fmt: skip
    res.add_np_array("error_array", err)
    trajs = {}
    for name, Q in ((ref_name, m.ref), (est_name, m.est)):
        r, p = rt_from_dq(np.asarray(Q, np.float64))
        trajs[name] = trajectory.PoseTrajectory3D(p, r, np.asarray(m.t, np.float64))
    res.add_trajectory(ref_name, trajs[ref_name])
    res.add_trajectory(est_name, trajs[est_name])
    res.add_np_array("seconds_from_start", m.t - m.t[0])
    res.add_np_array("timestamps", np.asarray(m.t, np.float64))
    res.add_np_array("distances_from_start", trajs[ref_name].distances)
    res.add_np_array("distances", trajs[est_name].distances)
    buf = _io.BytesIO()
    file_interface.save_res_file(buf, res)
    atomic_write(path, buf.getvalue(), overwrite=overwrite)
