"""Online smoothing (``dqjax.online.Stream``, ``dqjax stream``): every pose out of the stream
against the oracle of its definition, ``smooth`` of the prefix known when it was released
(a plain loop of batch calls), each pose released exactly once and when its lag is met;
``push_many`` and ``vmap`` against single pushes; the command line against the Python stream.
"""

from __future__ import annotations

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters, io
from dqjax.online import Stream
from tests.registry import tier
from tests.trajectories import curved

TOL = {np.float32: 2e-5, np.float64: 1e-10}
N = 36
RATE = 20.0


def _data(dtype, n=N, seed=0):
    rng = np.random.default_rng(seed)
    return curved(rng, n).astype(dtype), (np.arange(n) / RATE).astype(dtype)


def _released(stream, Q, t):
    """``{index: (the push that released it, pose)}`` over the whole stream and its flush
    (push ``len(t)``)."""
    push = jax.jit(stream.push)
    state, out = stream.init(Q.dtype), {}

    def take(o, j):
        for k in np.nonzero(np.asarray(o.ready))[0]:
            i = int(o.index[k])
            assert i not in out, f"sample {i} released twice"
            out[i] = (j, np.asarray(o.q[k]))

    for j in range(len(t)):
        state, o = push(state, t[j], Q[j])
        take(o, j)
    take(jax.jit(stream.flush)(state), len(t))
    return out


CASES = [
    (filters.Loess(9), 2),
    (filters.Loess(9, degree=2, space="split"), 4),
    (filters.Loess(bandwidth=0.2), 0.1),
    (filters.PCA(7), 1),
    (filters.IRLS(5), 3),
    (filters.Kalman(), 0),
    (filters.Kalman(rts=True), 5),
]


_NAMES = [type(c[0]).__name__ for c in CASES]
_IDS = [n + (str(_NAMES[:k].count(n)) if _NAMES.count(n) > 1 else "") for k, n in enumerate(_NAMES)]
QUICK_STREAMS = ("Loess0", "Kalman0")  # the quick tier's; the full suite runs all


STREAMS = [tier(k, quick=i in QUICK_STREAMS, id=i) for k, i in enumerate(_IDS)]


@pytest.mark.parametrize("case", STREAMS)
def test_stream_is_the_prefix_smooth(case, dtype):
    filt, lag = CASES[case]
    Q, t = _data(dtype)
    stream = Stream(filt.astype(dtype), lag=lag, rate=RATE)
    out = _released(stream, Q, t)
    assert sorted(out) == list(range(N))  # each exactly once
    win = filt.window.size if hasattr(filt, "window") and not isinstance(lag, float) else 1
    first = max(win, stream.capacity) - 1  # the first prefix end that holds the buffer
    ends = {first, first + 6, first + 12, N - 1}  # a few prefixes (a compilation each)
    checked = 0
    for i, (j, q) in out.items():
        if j < N:  # released on time: the lag met, and not before
            wait = j - i if isinstance(lag, int) else t[j] - t[i]
            assert wait >= lag - 1e-6
            before = j - 1 - i if isinstance(lag, int) else t[j - 1] - t[i]
            assert j == i or before < lag - 1e-6
        j = min(j, N - 1)
        if j in ends:
            ref = np.asarray(dqjax.smooth(Q[: j + 1], filt, timestamps=t[: j + 1]))[i]
            np.testing.assert_allclose(q, ref, atol=TOL[dtype], err_msg=f"sample {i} at {j}")
            checked += 1
    assert checked >= 4


def test_stream_at_the_half_width_is_the_batch(dtype):
    Q, t = _data(dtype)
    filt = filters.Loess(9)
    out = _released(Stream(filt, lag=4), Q, t)
    batch = np.asarray(dqjax.smooth(Q, filt, timestamps=t))
    got = np.stack([out[i][1] for i in range(N)])
    np.testing.assert_allclose(got, batch, atol=TOL[dtype])


@pytest.mark.slow
def test_push_many_and_vmap_equal_single_pushes():
    Q, t = _data(np.float32)
    stream = Stream(filters.Loess(9), lag=3)
    one = _released(stream, Q, t)
    many = jax.jit(stream.push_many)
    state, got = stream.init(np.float32), {}
    for a, b in ((0, 5), (5, 6), (6, 30), (30, N)):  # blocks of 5, 1 and 24 poses, padded
        pad = np.minimum(np.arange(a, a + 24), b - 1)
        state, o = many(state, t[pad], Q[pad], np.arange(24) < b - a)
        for k in np.nonzero(np.asarray(o.ready))[0]:
            assert int(o.index[k]) not in got
            got[int(o.index[k])] = np.asarray(o.q[k])
    assert sorted(got) == [i for i in range(N) if one[i][0] < N]
    for i, q in got.items():  # one engine call for a block: the same fits, rounded apart
        np.testing.assert_allclose(q, one[i][1], atol=2e-6, err_msg=str(i))
    # Kalman's pushes run as a scan: the same poses
    ks = Stream(filters.Kalman(rts=True), lag=3)
    kone = _released(ks, Q, t)
    _, o = jax.jit(ks.push_many)(ks.init(np.float32), t, Q)
    r = np.asarray(o.ready)
    for i, q in zip(np.asarray(o.index)[r], np.asarray(o.q)[r], strict=True):
        np.testing.assert_array_equal(q, kone[int(i)][1])
    # two streams side by side (the second reversed in time order of poses)
    Q2, _ = _data(np.float32, seed=1)
    states = jax.vmap(lambda _: stream.init(np.float32))(jnp.arange(2))
    push = jax.jit(jax.vmap(stream.push))
    for j in range(12):
        states, o = push(states, jnp.stack([t[j], t[j]]), jnp.stack([Q[j], Q2[j]]))
    k = np.nonzero(np.asarray(o.ready[0]))[0][0]
    np.testing.assert_allclose(np.asarray(o.q[0, k]), one[int(o.index[0, k])][1], atol=2e-6)
    alone = _released(stream, Q2[:12], t[:12])
    np.testing.assert_allclose(np.asarray(o.q[1, k]), alone[int(o.index[1, k])][1], atol=2e-6)


def test_stream_errors():
    with pytest.raises(ValueError, match="rate="):
        Stream(filters.Loess(9), lag=0.2)
    with pytest.raises(ValueError, match="rate="):
        Stream(filters.Loess(bandwidth=0.2), lag=2)
    with pytest.raises(ValueError, match="lag must be at least 0"):
        Stream(filters.Loess(9), lag=-1)
    with pytest.raises(ValueError, match="lag must be seconds"):
        Stream(filters.Loess(9), lag=True)
    with pytest.raises(ValueError, match="cannot stream"):
        Stream(filters.Auto(), lag=2)
    with pytest.raises(ValueError, match=r"q must be \(8,\)"):
        Stream(filters.Loess(9), lag=2).push(Stream(filters.Loess(9), lag=2).init(), 0.0, [1, 0])
    # the default chooses on the host: under jit it says so and what to do
    with pytest.raises(ValueError, match="cannot run under jit or vmap: call push outside jit"):
        s = Stream(lag=0.2)
        jax.jit(s.push)(s.init(), 0.0, np.array([1.0, 0, 0, 0, 0, 0, 0, 0]))


def test_the_default_stream_is_a_stream_of_its_own_class():
    """``Stream(lag=)`` is a :class:`DefaultStream` (its own methods, no branch on a missing
    filter in each); given a filter (by ``replace`` or as a pytree) it is a plain stream that
    pushes as one built with that filter; a pytree round trip keeps the class."""
    from dqjax.online import DefaultStream

    s = Stream(lag=2)
    assert type(s) is DefaultStream and isinstance(s, Stream)
    assert type(Stream(filters.Loess(9), lag=2)) is Stream
    with pytest.raises(TypeError, match="DefaultStream takes no filter"):
        DefaultStream(filters.Loess(9), lag=2)
    for x in (s, Stream(filters.Loess(9), lag=2)):
        leaves, tree = jax.tree_util.tree_flatten(x)
        assert type(jax.tree_util.tree_unflatten(tree, leaves)) is type(x)
    plain = Stream(filters.Loess(9), lag=2)
    moved = s.replace(filt=plain.filt, capacity=plain.capacity)
    assert type(moved) is Stream
    rng = np.random.default_rng(3)
    Q = np.asarray(curved(rng, 30, noise=0.01), np.float32)
    t = np.arange(30) * 0.05
    a = moved.push_many(moved.init(jnp.float32), t, Q)[1]
    b = plain.push_many(plain.init(jnp.float32), t, Q)[1]
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))


@pytest.mark.parametrize(
    "make",
    [lambda: Stream(filters.Loess(9), lag=2), lambda: Stream(lag=0.2, rate=20.0)],
    ids=["loess", "default"],
)
def test_a_bad_push_is_an_error_that_names_the_pose(make):
    """A push outside a trace is checked as ``smooth``'s input is (the stream took a NaN
    pose, a non-unit one and a time before the last without a word): each an error naming
    the pose; the state it had is still good. A time equal to the last's is a simultaneous
    sample, on an epoch clock too (the float32 buffer's rounding is not a step back)."""
    s = make()
    Q = curved(np.random.default_rng(2), 12, noise=0.0).astype(np.float32)
    t = 1.7e9 + 0.05 * np.arange(12)
    state = s.init(np.float32)
    for k in range(6):
        state, _ = s.push(state, t[k], Q[k])
    state, _ = s.push(state, t[5], Q[5])  # the same time again
    nan, big = Q[6].copy(), Q[6] * 3
    nan[2] = np.nan
    cases = [(t[6], nan, r"the pose at t = 1700000000.300000 s holds NaN or Inf"),
             (t[6], big, r"the pose at t = 1700000000.300000 s is not a unit dual quaternion"),
             (t[3], Q[6], r"t = 1700000000.150000 s is before the pose pushed before it "
                          r"\(t = 1700000000.250000 s\): push the poses in time order"),
             (np.nan, Q[6], "the time of the pose is NaN or Inf"),
             (t[6], Q[6, :7], r"q must be \(8,\) and t a number, got \(7,\)")]  # fmt: skip
    for tk, qk, match in cases:
        with pytest.raises(ValueError, match=match):
            s.push(state, tk, qk)
    many = np.stack([Q[6], nan])
    with pytest.raises(ValueError, match=r"pose 1 of the push \(t = 1700000000.350000 s\) holds"):
        s.push_many(state, t[6:8], many)
    state, _ = s.push_many(state, t[6:12], Q[6:12])  # the state is still good
    out = s.flush(state)
    assert np.all(np.isfinite(np.asarray(out.q)[np.asarray(out.ready)]))


def _pushed(s, t, Q, block):
    """The poses and times a stream releases over ``t`` (pushed ``block`` at a time outside
    a trace) and its flush, by index."""
    n = len(t)
    state, got, times = s.init(Q.dtype), np.full((n, 8), np.nan, Q.dtype), np.zeros(n)
    outs = []
    for a in range(0, n, block):
        state, o = s.push_many(state, t[a : a + block], Q[a : a + block])
        outs.append(o)
    for o in outs + [s.flush(state)]:
        r = np.asarray(o.ready)
        got[np.asarray(o.index)[r]], times[np.asarray(o.index)[r]] = np.asarray(o.q)[r], o.t[r]
    return got, times


@pytest.mark.parametrize("filt", [filters.Loess(9), pytest.param(filters.Kalman(),
                         marks=pytest.mark.slow)], ids=["loess", "kalman"])  # fmt: skip
def test_a_stream_on_an_epoch_clock_is_the_stream_from_zero(filt):
    """Float32 poses pushed outside a trace with Unix-epoch times (float64 on the host) for
    150 s, past a move of the clock's origin: the poses released are those of the same
    stream with seconds since the start, and ``Out.t`` gives back the epoch times pushed
    (float64); a Loess released at a lag of its half-width is the batch ``smooth`` (float64
    timestamps). Under the caller's ``jit`` seconds since the start give the same poses, and
    so do float64 epoch times; float32 epoch times (as a trace without x64 holds them, to
    128 s) make every pose released NaN, never a finite wrong pose."""
    n, rate = 300, 2.0  # 150 s
    Q, _ = _data(np.float32, n=n)
    t0 = np.arange(n) / rate
    t = 1.4e9 + t0
    s = Stream(filt, lag=4)
    got, times = _pushed(s, t, Q, 100)
    ref, _ = _pushed(s, t0, Q, 100)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    np.testing.assert_allclose(times, t, atol=1e-5, rtol=0)
    if isinstance(filt, filters.Loess):
        want = np.asarray(dqjax.smooth(Q, filt, timestamps=t))
        aligned = np.where(np.sum(got * want, -1, keepdims=True) < 0, -got, got)
        np.testing.assert_allclose(aligned, want, atol=1e-4)  # float32 poses up to ~100 away
    one, state = {}, s.init(np.float32)
    for j in range(12):  # one at a time: the same poses
        state, o = s.push(state, t[j], Q[j])
        assert o.t.dtype == np.float64
        for k in np.nonzero(np.asarray(o.ready))[0]:
            one[int(o.index[k])] = np.asarray(o.q[k])
    traced = _released(s, Q[:12], t0[:12].astype(np.float32))  # jit, seconds since the start
    assert one and set(one) <= set(traced)
    for i, q in one.items():
        np.testing.assert_allclose(q, traced[i][1], atol=2e-6)
    push, state = jax.jit(s.push), s.init(np.float32)  # jit, epoch times in float64 (x64)
    for j in range(12):
        state, o = push(state, t[j], Q[j])
        for k in np.nonzero(np.asarray(o.ready))[0]:
            np.testing.assert_allclose(np.asarray(o.q[k]), traced[int(o.index[k])][1], atol=2e-6)
    state = s.init(np.float32)  # jit, epoch times in float32 (as without x64)
    for j in range(12):
        state, o = push(state, np.float32(t[j]), Q[j])
        assert not np.isfinite(np.asarray(o.q)[np.asarray(o.ready)]).any()


@pytest.mark.slow
def test_command_line_equals_the_python_stream(tmp_path):
    Q, t = _data(np.float64, n=60)
    t = t + 1.4e9  # epoch seconds: the command line streams them relative to the first
    far = dqjax.dualquat.from_rt(np.array([1.0, 0, 0, 0]), np.array([4.6e5, 5.4e6, 0]))
    Q = np.asarray(dqjax.dualquat.mul(far, Q))  # georeferenced
    path = tmp_path / "in.txt"
    io.write(str(path), t, Q)
    text = path.read_text().splitlines()
    text.insert(5, "# a comment in the stream")
    args = [sys.executable, "-m", "dqjax.cli", "stream", "--lag-frames", "3", "--filter", "loess",
            "--window", "9", "--no-cache"]  # fmt: skip
    res = subprocess.run(args, input="\n".join(text) + "\n", capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = [s for s in res.stdout.splitlines() if not s.startswith("#")]
    assert len(lines) == 60
    out_path = tmp_path / "out.txt"
    out_path.write_text(res.stdout)
    got = io.read(str(out_path))
    # the Python stream on the same poses moved to the first one's origin and clock
    r, p = dqjax.dualquat.to_rt(Q)
    p0 = np.asarray(p)[0]
    local = np.asarray(dqjax.dualquat.from_rt(np.asarray(r), np.asarray(p) - p0), np.float32)
    stream = Stream(filters.Loess(9), lag=3)
    ref = _released(stream, local, (t - t[0]).astype(np.float32))
    want = np.stack([ref[i][1] for i in range(60)]).astype(np.float64)
    rw, pw = dqjax.dualquat.to_rt(want)
    rg, pg = dqjax.dualquat.to_rt(np.asarray(got.Q))
    np.testing.assert_allclose(np.asarray(pg) - p0, np.asarray(pw), atol=2e-6)
    dots = np.abs(np.sum(np.asarray(rg) * np.asarray(rw), axis=1))
    assert np.all(np.abs(dots - 1) < 1e-6)  # float32 rotations, 9 digits written
    np.testing.assert_array_equal(got.t, t)
    strict = args + ["--strict"]
    bad = subprocess.run(strict, input="1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", text=True,
                         capture_output=True)  # fmt: skip
    assert bad.returncode == 2 and "<stdin>:2: timestamp 0.5 is before" in bad.stderr
    bad = subprocess.run(strict, input="1.0 0 0 0 0 0 nan 1\n", text=True, capture_output=True)
    assert bad.returncode == 2 and "<stdin>:1: NaN" in bad.stderr and not bad.stdout
    # not text: stopped before anything is written, strict or not
    bad = subprocess.run(args, input=b"1.0 0 0 0 0 0 0 1\n\xbc\xff\n", capture_output=True)
    assert bad.returncode == 2 and not bad.stdout and b"<stdin>:2: not text" in bad.stderr


@pytest.mark.slow
def test_a_live_stream_skips_a_bad_line_and_says_so(tmp_path):
    """One bad line in a live stream (NaN, a short line, a timestamp going back): the other
    poses are written, each bad line named in one warning and counted at the end; with the
    default filter standard error says what its warm-up does and when it ends."""
    Q, t = _data(np.float64, n=300)
    path = tmp_path / "in.txt"
    io.write(str(path), t, Q)
    text = path.read_text().splitlines()
    first = next(k for k, x in enumerate(text) if not x.startswith("#"))
    cols = text[first + 99].split()
    text[first + 99] = " ".join(cols[:3] + ["nan"] + cols[4:])  # line first + 100
    text[first + 199] = " ".join(text[first + 199].split()[:5])
    text[first + 249] = " ".join([f"{t[10]:.6f}"] + text[first + 249].split()[1:])  # back in time
    args = [sys.executable, "-m", "dqjax.cli", "stream", "--lag", "0.2", "--no-cache"]
    res = subprocess.run(args, input="\n".join(text) + "\n", capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = [s for s in res.stdout.splitlines() if not s.startswith("#")]
    assert len(lines) == 297
    err = res.stderr
    assert f"<stdin>:{first + 100}: NaN or Inf; line skipped" in err
    assert f"<stdin>:{first + 200}: expected 8 columns" in err
    assert f"<stdin>:{first + 250}: timestamp" in err and "3 bad lines skipped" in err
    assert "passes its first 128 poses through unchanged" in err
    assert "warm-up over after 128 poses: smoothing with" in err
    at0 = subprocess.run(args[:4] + ["--lag", "0", "--no-cache"], input="\n".join(text) + "\n",
                         capture_output=True, text=True)  # fmt: skip
    assert at0.returncode == 0 and "at lag 0 the default filter passes every pose" in at0.stderr


@pytest.mark.slow
def test_replay_far_away_on_an_epoch_clock_is_the_stream_at_the_origin():
    """``online.replay`` of a georeferenced trajectory on an epoch clock (float64) against
    the stream of the same poses at the origin from time 0, moved back: within 5e-6 m (float32
    at 8 m from the start, the pushes blocked apart); and each pose's releasing sample is the
    push that released it from the stream."""
    from dqjax import online

    Q, t = _data(np.float64, n=60)
    far = dqjax.dualquat.from_rt(np.array([1.0, 0, 0, 0]), np.array([4.6e5, 5.4e6, 163.0]))
    got, by = online.replay(np.asarray(dqjax.dualquat.mul(far, Q)), t + 1.4e9, filters.Loess(9),
                            lag=0.1, rate=RATE)  # fmt: skip
    ref = _released(Stream(filters.Loess(9), lag=0.1, rate=RATE), Q.astype(np.float32),
                    t.astype(np.float32))  # fmt: skip
    at0 = np.stack([ref[i][1] for i in range(60)]).astype(np.float64)
    at0 /= np.linalg.norm(at0[:, :4], axis=1, keepdims=True)  # unit in float64 before the move
    want = np.asarray(dqjax.dualquat.mul(far, at0))
    _, pg = dqjax.dualquat.to_rt(got)
    _, pw = dqjax.dualquat.to_rt(want)
    np.testing.assert_allclose(np.asarray(pg), np.asarray(pw), atol=5e-6, rtol=0)
    assert [int(b) for b in by[:5]] == [ref[i][0] for i in range(5)]


def test_a_stream_shorter_than_its_window_without_jit():
    """Flushed without ``jit`` (concrete arrays), a stream of fewer poses than the window
    gives each pose back, fitted on the poses there are (no error)."""
    Q, t = _data(np.float32, n=4)
    s = Stream(filters.Loess(9, iters=0), lag=2)
    state, got, push = s.init(np.float32), [], jax.jit(s.push)
    for j in range(4):
        state, o = push(state, t[j], Q[j])
        got += [int(i) for i in np.asarray(o.index)[np.asarray(o.ready)]]
    o = s.flush(state)
    got += [int(i) for i in np.asarray(o.index)[np.asarray(o.ready)]]
    assert got == [0, 1, 2, 3]
    assert np.all(np.isfinite(np.asarray(o.q)))


@pytest.mark.slow
def test_a_buffer_overrun_is_flagged_and_loses_no_pose():
    """Poses at 40 Hz into a stream sized for 10 Hz at a lag of 0.5 s: the buffer overruns,
    every pose still comes out exactly once, ``by`` is the push that released it, and
    ``early`` is set exactly where its lag had not passed (checked from the times); at the
    rate it was sized for, none is early."""
    Q, _ = _data(np.float32, n=40)
    t = (np.arange(40) / 40.0).astype(np.float32)
    for rate, overrun in ((10.0, True), (40.0, False)):
        s = Stream(filters.Loess(bandwidth=0.1, iters=0), lag=0.5, rate=rate)
        push, state, seen, flagged = jax.jit(s.push), s.init(np.float32), [], 0
        for j in range(40):
            state, o = push(state, t[j], Q[j])
            r = np.asarray(o.ready)
            for i, by, early in zip(np.asarray(o.index)[r], np.asarray(o.by)[r],
                                    np.asarray(o.early)[r], strict=True):  # fmt: skip
                assert by == j
                assert early == (t[j] - t[i] < 0.5 - 1e-6), (rate, i, j)
                seen.append(int(i))
                flagged += int(early)
        o = s.flush(state)
        assert not np.asarray(o.early).any() and (np.asarray(o.by) == 39).all()
        seen += [int(i) for i in np.asarray(o.index)[np.asarray(o.ready)]]
        assert sorted(seen) == list(range(40)), rate
        assert (flagged > 0) == overrun, (rate, flagged)


@pytest.mark.slow
def test_the_command_line_says_when_its_buffer_overran(tmp_path, capsys):
    """``dqjax stream --rate 10`` on poses at 40 Hz: every pose is written, and standard
    error says that some were released before their lag and to pass a higher ``--rate``."""
    from dqjax.cli import main

    Q, _ = _data(np.float64, n=40)
    path = tmp_path / "in.txt"
    io.write(str(path), np.arange(40) / 40.0, Q)
    argv = ["stream", str(path), "--lag", "0.5", "--rate", "10", "--filter", "loess",
            "--bandwidth", "0.1", "--no-cache"]  # fmt: skip
    assert main(argv) == 0
    res = capsys.readouterr()
    assert len([s for s in res.out.splitlines() if not s.startswith("#")]) == 40
    assert "pass a higher --rate" in res.err and "poses were released before their lag" in res.err


CASES_AT_A_REPEATED_TIME = [
    (None, 0.2),
    (None, 3),
    (filters.Loess(9), 0),
    (filters.Loess(9), 0.2),
    (filters.Loess(bandwidth=0.3), 0.0),
    (filters.Kalman(), 0),
    (filters.Kalman(rts=True), 3),
]


@pytest.mark.slow
def test_a_repeated_time_at_the_start_of_a_stream_gives_finite_poses():
    """A stream whose first samples share one timestamp (a duplicate at the start, or the
    first three at one time), on a regular clock and a keyframe-like one (steps of 0.1 to
    2 s), with the default, ``Loess`` (samples and seconds) and ``Kalman``, at lags 0,
    0.2 s and 3 samples: every pose released, each finite (the one-sided fit at lag 0 saw
    no positive step, and its kernel's width was a NaN)."""
    rng = np.random.default_rng(11)
    Q = curved(rng, 40, noise=0.01).astype(np.float32)
    clocks = [np.arange(40) * 0.05, np.cumsum(rng.uniform(0.1, 2.0, 40))]
    for base in clocks:
        for dup in ([1], [1, 2]):
            t = np.asarray(base, np.float64)
            t = t - t[0]
            for d in dup:
                t[d] = t[0]
            t = t.astype(np.float32)
            for filt, lag in CASES_AT_A_REPEATED_TIME:
                stream = Stream(filt, lag=lag, rate=30.0)
                state, seen = stream.init(np.float32), []
                push = stream.push if filt is None else jax.jit(stream.push)
                for k in range(40):
                    state, o = push(state, t[k], Q[k])
                    seen.append(o)
                seen.append(stream.flush(state))
                ready = [np.asarray(o.ready).reshape(-1) for o in seen]
                idx = np.concatenate(
                    [np.asarray(o.index).reshape(-1)[r] for o, r in zip(seen, ready, strict=True)]
                )
                q = np.concatenate(
                    [np.asarray(o.q).reshape(-1, 8)[r] for o, r in zip(seen, ready, strict=True)]
                )
                assert sorted(idx.tolist()) == list(range(40)), (filt, lag)
                assert np.all(np.isfinite(q)), (filt, lag, dup)


@pytest.mark.slow
def test_the_first_poses_of_a_stream_in_seconds_are_smooth_of_what_was_known():
    """``Loess(bandwidth=0.3)`` at a lag of 0.25 s on a 20 Hz clock: each of the first
    poses, released when the pose a lag later arrives, equals ``smooth`` of the poses known
    then, to rounding (float64). The batch's window on such a short sequence was cut to its
    length, so its first pose saw half of the later poses within the bandwidth (the
    stream's differed from it by up to 5e-4 on the shared MH_04 run)."""
    Q = curved(np.random.default_rng(4), 40, noise=0.01).astype(np.float64)
    t = np.arange(40) * 0.05
    filt = filters.Loess(bandwidth=0.3)
    s = Stream(filt, lag=0.25, rate=30.0)
    state, released = s.init(np.float64), {}
    for k in range(12):
        state, o = s.push(state, t[k], Q[k])
        for i, q in zip(np.asarray(o.index)[np.asarray(o.ready)],
                        np.asarray(o.q)[np.asarray(o.ready)], strict=True):  # fmt: skip
            released[int(i)] = (k, q)
    assert sorted(released)[:6] == list(range(6))
    for i in range(6):
        k, q = released[i]
        want = np.asarray(dqjax.smooth(Q[: k + 1], filt, timestamps=t[: k + 1]))[i]
        np.testing.assert_allclose(q * np.sign(q @ want), want, atol=1e-12)
