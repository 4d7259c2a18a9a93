"""Ground truth other than Motive: generic CSV, EuRoC-style CSV, TUM, markercl poses CSV."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from markercl.errors import MocapFormatError
from markercl.geometry import rotation_distance
from markercl.io.mocap import list_bodies, make_trajectory, mocap_kind, read_mocap
from markercl.io.poses import PoseTable, write_poses_csv, write_tum


def _f(x) -> str:
    return f"{float(x):.17g}"


@pytest.fixture
def track(rng):
    n = 30
    return (np.arange(n) * 0.01 + 5.0, rng.normal(size=(n, 3)), Rotation.random(n, random_state=2).as_quat())


def _check(b, t, p, q, atol=1e-9):
    assert np.allclose(b.time_s, t, atol=1e-12) and np.allclose(b.t_w_body, p, atol=atol)
    assert float(np.max(rotation_distance(b.R_w_body, Rotation.from_quat(q).as_matrix()))) < 1e-8


def test_generic_csv_any_column_order_and_a_body_column(tmp_path, track):
    t, p, q = track
    lines = ["body,qw,x,y,z,qx,qy,qz,time"]
    for name in ("B1", "B2"):
        for k in range(len(t)):
            lines.append(",".join([name, _f(q[k, 3]), *map(_f, p[k]), *map(_f, q[k, :3]), _f(t[k])]))
    f = tmp_path / "gt.csv"
    f.write_text("\n".join(lines) + "\n")
    assert mocap_kind(f) == "csv" and list_bodies(f) == ["B1", "B2"]
    _check(read_mocap(f, "B2"), t, p, q)
    with pytest.raises(MocapFormatError, match="several bodies"):
        read_mocap(f)
    with pytest.raises(MocapFormatError, match="no body named 'B3'.*'B1', 'B2'"):
        read_mocap(f, "B3")


def test_euroc_style_header_in_nanoseconds_with_blanks(tmp_path, track):
    t, p, q = track
    lines = ["#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"]
    for k in range(len(t)):
        cells = [str(int(round(t[k] * 1e9))), *map(_f, p[k]), _f(q[k, 3]), *map(_f, q[k, :3])]
        if k in (4, 5):
            cells[1:] = [""] * 7  # not tracked: blank, never zero
        lines.append(",".join(cells))
    f = tmp_path / "data.csv"
    f.write_text("\n".join(lines) + "\n")
    b = read_mocap(f)
    keep = np.setdiff1d(np.arange(len(t)), [4, 5])
    _check(b, t[keep], p[keep], q[keep], atol=1e-9)
    assert np.allclose(b.untracked_time_s, t[[4, 5]])


def test_position_only_csv(tmp_path, track):
    t, p, _ = track
    f = tmp_path / "pos.csv"
    f.write_text("t,x,y,z\n" + "\n".join(",".join(map(_f, (t[k], *p[k]))) for k in range(len(t))))
    b = read_mocap(f)
    assert not b.has_orientation and np.allclose(b.t_w_body, p) and np.all(np.isnan(b.R_w_body))


def test_tum_and_poses_csv(tmp_path, track):
    t, p, q = track
    tab = PoseTable.from_arrays(
        [f"{k:04d}" for k in range(len(t))],
        Rotation.from_quat(q).as_matrix(),
        p,
        timestamp=t,
        status=["ok"] * 3 + ["no_detection"] + ["ok"] * (len(t) - 4),
    )
    tab.t_ab[3] = np.nan
    tab.quat_xyzw[3] = np.nan
    tum = write_tum(tmp_path / "gt.tum", tab)
    csvf = write_poses_csv(tmp_path / "gt.csv", tab)
    keep = np.r_[0:3, 4 : len(t)]
    assert mocap_kind(tum) == "tum" and mocap_kind(csvf) == "poses"
    _check(read_mocap(tum), t[keep], p[keep], q[keep], atol=1e-11)
    g = read_mocap(csvf)
    _check(g, t[keep], p[keep], q[keep], atol=1e-11)
    assert g.n_untracked == 1


def test_unreadable_ground_truth_is_named(tmp_path):
    f = tmp_path / "x.csv"
    f.write_text("foo,bar\n1,2\n")
    with pytest.raises(MocapFormatError, match="x.csv: not a Motive export.*foo,bar"):
        read_mocap(f)
    f.write_text("time,x,y,z\n0.0,1,2,oops\n")
    with pytest.raises(MocapFormatError, match="x.csv: line 2: column 'z': 'oops' is not a number"):
        read_mocap(f)
    f.write_text("time,x,y,z,qx,qy\n0.0,1,2,3,0,0\n")
    with pytest.raises(MocapFormatError, match="2 of the quaternion columns"):
        read_mocap(f)
    f.write_text("1 2 3 4\n")
    with pytest.raises(MocapFormatError, match="8 numbers per line"):
        read_mocap(f)
    with pytest.raises(MocapFormatError, match="file not found"):
        read_mocap(tmp_path / "none.csv")
    gt = PoseTable.from_arrays(["0"], np.eye(3)[None], np.zeros((1, 3)))
    with pytest.raises(MocapFormatError, match="no timestamp column"):
        read_mocap(write_poses_csv(tmp_path / "nots.csv", gt))


def test_make_trajectory_sorts_and_drops_duplicate_times():
    b = make_trajectory("B", [0.2, 0.1, 0.1, 0.3], np.arange(12.0).reshape(4, 3), np.tile([0, 0, 0, 2.0], (4, 1)))
    assert np.allclose(b.time_s, [0.1, 0.2, 0.3]) and np.allclose(b.t_w_body[0], [3, 4, 5])
    assert np.allclose(np.linalg.norm(b.quat_xyzw, axis=1), 1.0)
