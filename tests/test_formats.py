"""Trajectory files (dqjax.io): every format read back equal to what was written, on real
files; each bad input named with its file and line; writes atomic and never destructive.
The oracle for the conversions is scipy's Rotation (independent of dqjax's quaternions)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dqjax import io
from tests.data import data_file, needs_data
from tests.trajectories import curved


def same_pose(a, b, atol):
    """Equal up to the double cover, pose by pose."""
    d = np.minimum(np.abs(a - b).max(axis=1), np.abs(a + b).max(axis=1))
    assert d.max() < atol, d.max()


def write_read(tmp_path, fmt, f):
    p = tmp_path / f"x.{fmt}"
    times = tmp_path / "times.txt" if fmt == "kitti" else None
    assert io.write(p, f.t, f.Q, fmt, like=f, times=times) == fmt
    assert io.guess(p) == fmt
    return p, io.read(p, times=times)


@pytest.mark.parametrize("fmt", io.FORMATS)
def test_round_trip_of_synthetic_poses(tmp_path, fmt):
    Q = curved(np.random.default_rng(0), 40, noise=0.01)
    t = 1403636579.0 + np.arange(40) * 0.05
    f = io.PoseFile(t, np.asarray(Q, np.float64))
    _, g = write_read(tmp_path, fmt, f)
    assert g.format == fmt and g.Q.dtype == np.float64
    same_pose(g.Q, f.Q, 1e-8)
    np.testing.assert_allclose(g.t, t, rtol=0, atol=1e-6)


@needs_data
@pytest.mark.parametrize("fmt", io.FORMATS)
@pytest.mark.parametrize(
    "rel", ["euroc/V2_01_easy_vio_stereo_estimate.tum", "tum_vi/room1_groundtruth.tum"]
)
def test_round_trip_of_real_files(tmp_path, fmt, rel):
    src = io.read(data_file(rel))
    assert src.format == "tum"
    f = src.select(slice(0, 2000))
    p, g = write_read(tmp_path, fmt, f)
    same_pose(g.Q, f.Q, 1e-6)  # the input's own decimal places (6 for TUM-VI)
    if fmt == "euroc":
        np.testing.assert_allclose(g.t, f.t, rtol=0, atol=1e-6)  # nanoseconds
    else:
        assert g.stamps == f.stamps  # the timestamps as written in the input
    # the conversions agree with scipy: matrices of the KITTI file against the TUM quaternions
    if fmt == "kitti":
        M = np.loadtxt(p).reshape(-1, 3, 4)
        lines = [ln.split() for ln in open(data_file(rel)) if ln.strip() and ln[0] != "#"]
        xyzw = np.asarray([[float(v) for v in ln[4:8]] for ln in lines[:2000]])
        R = Rotation.from_quat(xyzw).as_matrix()
        np.testing.assert_allclose(M[:, :, :3], R, atol=2e-6)


def test_the_input_precision_is_kept(tmp_path):
    p = tmp_path / "a.tum"
    p.write_text("1.5 1.25 2.5 3.0 0.0 0.0 0.0 1.0\n2.5 1.5 2.25 3.125 0.0 0.0 0.0 1.0\n")
    f = io.read(p)
    out = tmp_path / "b.tum"
    io.write(out, f.t + 1.0, f.Q, like=f)  # (new times: every field printed anew)
    body = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]
    # per column group (time, translation, rotation) the most places the input used
    assert body == [
        "2.5 1.250 2.500 3.000 0.0 0.0 0.0 1.0",
        "3.5 1.500 2.250 3.125 0.0 0.0 0.0 1.0",
    ]
    io.write(out, f.t, f.Q, like=f, overwrite=True)  # its own poses: as they were written
    assert out.read_text() == p.read_text()


def test_euroc_keeps_nanoseconds_and_ignores_extra_columns(tmp_path):
    p = tmp_path / "gt.csv"
    p.write_text(
        "#timestamp [ns],p_x [m],p_y [m],p_z [m],q_w [],q_x [],q_y [],q_z [],v_x\n"
        "1403636579763555584,1.0,2.0,3.0,1.0,0.0,0.0,0.0,9\n"
        "1403636579768555520,1.1,2.0,3.0,0.0,0.0,0.0,1.0,9\n"
    )
    assert io.guess(p) == "euroc"
    f = io.read(p)
    assert f.stamps == ("1403636579763555584", "1403636579768555520")
    np.testing.assert_allclose(np.diff(f.t), 0.004999936, atol=5e-7)  # float64 seconds near 1.4e9
    # sign continuity: the second rotation (180 deg about z) stays in the first's hemisphere
    assert f.Q[1, 3] == 1.0
    out = tmp_path / "out.csv"
    io.write(out, f.t, f.Q, like=f)
    assert [ln.split(",")[0] for ln in out.read_text().splitlines()[1:]] == list(f.stamps)


def test_csv_with_a_header_in_any_column_order(tmp_path):
    p = tmp_path / "poses.csv"
    p.write_text("qx,qy,qz,qw,time [s],x,y,z,extra\n0,0,0,1,0.0,1,2,3,a\n0,0,1,0,0.1,4,5,6,b\n")
    f = io.read(p)
    assert f.format == "csv"
    np.testing.assert_allclose(f.t, [0.0, 0.1])
    np.testing.assert_allclose(io.common.rt_from_dq(f.Q)[1], [[1, 2, 3], [4, 5, 6]], atol=1e-12)


def test_kitti_without_times_has_none(tmp_path):
    p = tmp_path / "poses.txt"
    p.write_text("1 0 0 0.5 0 1 0 0 0 0 1 0\n0 -1 0 1.0 1 0 0 0 0 0 1 0\n")
    f = io.read(p)
    assert f.format == "kitti" and f.t is None
    with pytest.raises(ValueError, match="poses.txt:1: expected 8 columns"):
        io.read(p, "tum")  # the wrong format given: the line says what was expected


BAD = [
    ("tum", "a.tum", "0.9 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0\n", "a.tum:2: expected 8 columns"),
    ("tum", "a.tum", "0.9 0 0 0 0 0 0 1\n1.0 0 0 x 0 0 0 1\n", "a.tum:2: column 4 is not a number"),
    ("tum", "a.tum", "0.9 0 0 0 0 0 0 1\n1.0 0 0 inf 0 0 0 1\n", "a.tum:2: NaN or Inf"),
    ("tum", "a.tum", "0.9 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 2\n", "a.tum:2: quaternion norm 2"),
    ("tum", "a.tum", "0.9 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", "a.tum:2: timestamp 0.5 is before"),
    ("tum", "a.tum", "# only a comment\n", "a.tum: no poses"),
    (
        "kitti",
        "k.txt",
        "1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n",
        "k.txt:2: not a rotation",
    ),
    ("kitti", "k.txt", "1 0 0 0 0 1 0 0 0 0 -1 0\n", "k.txt:1: not a rotation"),
    ("euroc", "e.csv", "#timestamp [ns],x\n1.5,0,0,0,1,0,0,0\n", "e.csv:2: the timestamp '1.5'"),
    ("euroc", "e.csv", "#timestamp [ns]\n10,0,0,0,1,0,0\n", "e.csv:2: expected at least 8"),
    ("csv", "c.csv", "t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0\n", "c.csv:2: expected 8 columns"),
    ("csv", "c.csv", "a,b,c\n0,0,0\n", "c.csv:1: the header must name"),
]


@pytest.mark.parametrize("fmt,name,text,match", BAD, ids=[b[3].split(": ")[1][:24] for b in BAD])
def test_a_bad_file_names_the_file_and_line(tmp_path, fmt, name, text, match):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(io.FormatError) as e:
        io.read(p, fmt)
    assert match in str(e.value), str(e.value)


def test_guessing_fails_clearly(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("1 2 3 4 5\n")
    with pytest.raises(io.FormatError, match="x.txt:1: cannot tell the format from 5 columns"):
        io.read(p)


def test_writes_are_atomic_and_never_destructive(tmp_path, monkeypatch):
    Q = np.asarray(curved(np.random.default_rng(1), 20, noise=0.0), np.float64)
    t = np.arange(20) * 0.1
    p = tmp_path / "out.tum"
    io.write(p, t, Q)
    before = p.read_text()
    with pytest.raises(FileExistsError, match="exists"):
        io.write(p, t, Q)
    bad = Q.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        io.write(p, t, bad, overwrite=True)
    assert p.read_text() == before

    # a write that dies half-way (here: the rename fails) leaves the old file and no temporary
    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        io.write(p, t + 1, Q, overwrite=True)
    monkeypatch.undo()
    assert p.read_text() == before
    assert sorted(os.listdir(tmp_path)) == ["out.tum"]


@pytest.mark.parametrize("fmt", ["tum", "csv"])
@pytest.mark.parametrize("unit,scale,t0", [("ns", 1e9, 1.4e9), ("us", 1e6, 1.4e9),
                                           ("ms", 1e3, 1.4e9), ("ns", 1e9, 0.0),
                                           ("s", 1.0, 1.4e9), ("s", 1.0, 0.0)])  # fmt: skip
def test_micro_and_nanosecond_stamps_are_read_as_such(tmp_path, fmt, unit, scale, t0):
    """TUM and CSV files whose stamps are whole milli-, micro- or nanoseconds (epoch, or a
    nanosecond clock from zero) are read in seconds, their unit said (``PoseFile.unit``),
    and written back in it: the stamps as they were where the times are the input's, and
    new times in the same unit; seconds stay seconds."""
    n = 40
    secs = t0 + 0.05 * np.arange(n)
    stamps = [f"{round(v * scale)}" if unit != "s" else f"{v:.6f}" for v in secs]
    Q = np.tile([1.0, 0, 0, 0, 0, 0, 0, 0], (n, 1))
    Q[:, 5] = 0.5 * 0.01 * np.arange(n)  # s = 1/2 t r: x = 0.01 i
    if fmt == "tum":
        text = "".join(f"{s} {0.01 * i} 0 0 0 0 0 1\n" for i, s in enumerate(stamps))
    else:
        text = "t,x,y,z,qw,qx,qy,qz\n" + "".join(f"{s},{0.01 * i},0,0,1,0,0,0\n"
                                                 for i, s in enumerate(stamps))  # fmt: skip
    path = tmp_path / f"in.{'tum' if fmt == 'tum' else 'csv'}"
    path.write_text(text)
    f = io.read(path)
    assert f.unit == unit
    np.testing.assert_allclose(f.t, secs, atol=1e-6, rtol=0)
    io.write(tmp_path / f"same.{fmt}", f.t, f.Q, like=f)
    back = [ln.replace(",", " ").split()[0] for ln in (tmp_path / f"same.{fmt}").read_text()
            .splitlines() if ln and not ln.startswith(("#", "t,", "t "))]  # fmt: skip
    assert back == stamps
    io.write(tmp_path / f"new.{fmt}", f.t + 0.025, f.Q, like=f)
    g = io.read(tmp_path / f"new.{fmt}")
    assert g.unit == unit
    np.testing.assert_allclose(g.t, secs + 0.025, atol=1e-6, rtol=0)


AS_THEY_CAME = {
    # a space-separated file with a one-line header: read as CSV (the header names columns)
    "spaced.txt": "t x y z qx qy qz qw\n"
    "0.00 1.000 2.000 3.000 0.000000 0.000000 0.000000 1.000000\n"
    "# a comment between poses\n"
    "0.05 1.010 2.000 3.000 0.000000 0.000000 0.099833 0.995004\n"
    "0.10 1.020 2.000 3.000 0.000000 0.000000 0.198669 0.980067\n",
    # renamed, reordered columns with units, another column, comments before and after
    "named.csv": "# exported by a tracker\n"
    "QX, QY, QZ, QW, Time [s], PX [m], PY [m], PZ [m], quality\n"
    "0.0000, 0.0000, 0.0000, 1.0000, 10.000, 0.50, 0.25, 0.00, good\n"
    "0.0000, 0.0000, 0.0998, 0.9950, 10.033, 0.51, 0.25, 0.00, fair\n"
    "# tracking lost here\n"
    "0.0000, 0.0000, 0.1987, 0.9801, 10.067, 0.52, 0.26, 0.00, good\n"
    "# end\n",
    # a TUM file with commas, its own header comment and a comment inside
    "comma.tum": "# time,x,y,z,qx,qy,qz,qw (from a phone)\n"
    "1.5,0.1,0.2,0.3,0.0,0.0,0.0,1.0\n"
    "# pause\n"
    "1.6,0.1,0.2,0.4,0.0,0.0,0.0,1.0\n",
    # a EuRoC ground truth: its header, the velocity and bias columns after the pose
    "gt.csv": "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],"
    "q_RS_y [],q_RS_z [],v_RS_R_x [m s^-1],b_w_RS_S_x [rad s^-1]\n"
    "1403636579763555584,4.688319,-1.786938,0.783338,0.995004,0.000000,0.000000,"
    "0.099833,-0.027876,-0.003172\n"
    "1403636579768555520,4.688177,-1.786770,0.787350,0.980067,0.000000,0.000000,"
    "0.198669,-0.029272,-0.003172\n",
}


@pytest.mark.parametrize("name", AS_THEY_CAME)
def test_a_file_is_written_back_as_it_came(tmp_path, name):
    """A file read and written back with its own poses is the same text, byte for byte: its
    format, separator, column order and names, other columns, header and comments (the
    oracle is the input itself). New poses at its times keep all of that; poses at other
    times keep the header and separator, leave out the other columns (which belong to the
    input's rows) and read back as written."""
    src = tmp_path / name
    src.write_text(AS_THEY_CAME[name])
    f = io.read(src)
    out = tmp_path / f"out{src.suffix}"
    io.write(out, f.t, f.Q, like=f)
    assert out.read_text() == src.read_text()

    # new poses (a shift of 1 m in x) at the input's times: only the pose fields change
    Q = f.Q.copy()
    w, x, y, z = Q[:, :4].T
    Q[:, 4:] += 0.5 * np.stack([-x, w, -z, y], axis=1)  # s += 1/2 (0, 1, 0, 0) r, by hand
    io.write(out, f.t, Q, like=f, overwrite=True)
    a, b = src.read_text().splitlines(), out.read_text().splitlines()
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if x.lstrip().startswith("#") or not x[:1].isdigit():
            assert x == y  # comments and the header
        else:
            sep = ", " if ", " in x else "," if "," in x else " "
            fx, fy = x.split(sep), y.split(sep)
            assert sum(p != q for p, q in zip(fx, fy, strict=True)) == 1, (x, y)
    same_pose(io.read(out).Q, Q, 1e-3)

    # other times: a re-readable file of the same layout, less the input's own columns
    io.write(out, f.t + 0.001, f.Q, like=f, overwrite=True)
    g = io.read(out)
    assert g.format == f.format and g.layout.sep == f.layout.sep
    assert [s for s in g.layout.slots if s] == [s for s in f.layout.slots if s]
    np.testing.assert_allclose(g.t, f.t + 0.001, atol=1e-6, rtol=0)
    same_pose(g.Q, f.Q, 1e-9)

    def comments(lay):
        return [h for i, h in enumerate(lay.head) if i != lay.header]

    assert comments(g.layout) == comments(f.layout) and not g.layout.notes


def test_a_file_of_another_format_is_written_in_the_writers_own(tmp_path):
    """Converting (a CSV read, a TUM written) lays the file out as TUM does, not as the CSV."""
    src = tmp_path / "named.csv"
    src.write_text(AS_THEY_CAME["named.csv"])
    f = io.read(src)
    out = tmp_path / "out.tum"
    io.write(out, f.t, f.Q, "tum", like=f)
    lines = out.read_text().splitlines()
    assert lines[0] == io.tum.HEADER and len(lines) == 4
    assert [len(ln.split(" ")) for ln in lines[1:]] == [8, 8, 8]
    assert [ln.split(" ")[0] for ln in lines[1:]] == ["10.000", "10.033", "10.067"]


@needs_data
@pytest.mark.parametrize(
    "rel", ["tum_rgbd/freiburg2_desk_groundtruth.tum", "euroc/V2_01_easy_vio_stereo_estimate.tum"]
)
def test_a_real_file_written_back_is_byte_for_byte_the_same(tmp_path, rel):
    """Real files (their comment headers, 18-digit exponent fields, 4-place TUM RGB-D ones):
    read and written back with their own poses, the very same bytes."""
    f = io.read(data_file(rel))
    io.write(tmp_path / "out.tum", f.t, f.Q, like=f)
    assert (tmp_path / "out.tum").read_bytes() == data_file(rel).read_bytes()
