"""Poses CSV read by its column names; motion capture given as POSES is named as such."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.errors import InputFileError
from markercl.io.motive import MotiveBody, write_motive_csv
from markercl.io.poses import PoseTable, read_poses, write_poses_csv


@pytest.fixture
def table(rng):
    n = 6
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    from markercl.geometry import matrix_from_quat_xyzw

    t = PoseTable.from_arrays(
        [f"{k:04d}" for k in range(n)],
        matrix_from_quat_xyzw(q),
        rng.normal(size=(n, 3)),
        timestamp=np.arange(n) * 0.1,
        status=["ok", "ok", "leds_not_found", "ok", "ok", "ok"],
    )
    t.t_ab[2] = np.nan
    t.quat_xyzw[2] = np.nan
    return t


def _rewrite(src, dst, order, rename=None, extra=None):
    rows = list(csv.reader(io.StringIO(src.read_text())))
    header = rows[0]
    cols = [header.index(c) for c in order]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [(rename or {}).get(header[j], header[j]) for j in cols]
    w.writerow(names + list(extra or {}))
    for r in rows[1:]:
        w.writerow([r[j] for j in cols] + list((extra or {}).values()))
    dst.write_text(buf.getvalue())
    return dst


def test_columns_in_any_order_with_more_columns_and_any_case(tmp_path, table):
    src = write_poses_csv(tmp_path / "a.csv", table)
    order = ["qw", "timestamp", "z", "status", "qx", "x", "frame", "qz", "y", "qy"]
    p = _rewrite(src, tmp_path / "b.csv", order, rename={"qw": "QW", "x": "X"}, extra={"note": "hello"})
    back = read_poses(p)
    assert back.frame == table.frame and back.status == table.status
    np.testing.assert_allclose(back.t_ab, table.t_ab, rtol=1e-11, equal_nan=True)
    np.testing.assert_allclose(back.quat_xyzw, table.quat_xyzw, rtol=1e-11, equal_nan=True)
    np.testing.assert_allclose(back.timestamp, table.timestamp)
    assert back.columns == {"note": ["hello"] * len(table)}


def test_a_missing_column_is_named(tmp_path, table):
    src = write_poses_csv(tmp_path / "a.csv", table)
    p = _rewrite(src, tmp_path / "b.csv", ["frame", "status", "x", "y", "z", "qx", "qy", "qw"])
    with pytest.raises(InputFileError, match="missing: qz") as e:
        read_poses(p)
    assert "b.csv" in str(e.value)


def test_motion_capture_given_as_poses_gets_a_hint(tmp_path, rng):
    n = 20
    body = MotiveBody("RigB", rng.normal(size=(n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)))
    motive = write_motive_csv(tmp_path / "take.csv", np.arange(n) / 120, [body])
    with pytest.raises(InputFileError, match="Motive export.*other way round"):
        read_poses(motive)
    generic = tmp_path / "gt.csv"
    generic.write_text("timestamp,x,y,z,qx,qy,qz,qw\n0.0,1,2,3,0,0,0,1\n0.1,1,2,3,0,0,0,1\n")
    with pytest.raises(InputFileError, match="motion-capture trajectory.*other way round"):
        read_poses(generic)


def test_cli_evaluate_with_poses_and_mocap_swapped_says_so(tmp_path, table, rng):
    n = 20
    body = MotiveBody("RigB", rng.normal(size=(n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)))
    motive = write_motive_csv(tmp_path / "take.csv", np.arange(n) / 120, [body])
    poses = write_poses_csv(tmp_path / "poses.csv", table)
    r = CliRunner().invoke(
        cli, ["evaluate", str(motive), str(poses), "--body-b", "RigB", "--out", str(tmp_path / "o"), "--no-plots"]
    )
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert r.output.startswith("markercl: error:") and r.output.strip().count("\n") == 0
    assert "take.csv" in r.output and "other way round" in r.output
