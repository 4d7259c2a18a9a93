"""``markercl info`` on every kind of file, and datasets whose calibration is a multi-camera file
(issue 13, sections 1 and 2)."""

from __future__ import annotations

import textwrap

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.dataset import load_dataset
from markercl.io.calibration import load_camera
from markercl.io.motive import MotiveBody, write_motive_csv
from markercl.io.poses import read_poses
from tests.conftest import ROOT
from tests.test_calibration_io import OPEN_VINS_STYLE
from tests.test_solve import small_copy


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def info(path):
    r = run("info", path)
    assert r.exit_code == 0 and "Traceback" not in r.output, r.output
    return r.output


# --- calibration files ---------------------------------------------------------------------------


def test_info_lists_every_camera_of_a_kalibr_camchain_and_the_default(tmp_path):
    p = tmp_path / "kalibr_imucam_chain.yaml"
    p.write_text(textwrap.dedent(OPEN_VINS_STYLE).lstrip())
    out = info(p)
    assert "format: Kalibr camchain, 2 cameras" in out
    assert "  cam0: radtan, fx 458.600 fy 457.300 cx 367.200 cy 248.400, distortion [-0.2834, 0.074" in out
    assert "752x480" in out and "cam1: fisheye, fx 282.000" in out and "848x800" in out
    assert "a dataset takes camera 'cam0' unless its rigs.X.camera_name names another ('cam0', 'cam1')" in out


def _stereo(path, K1, K2, size=None):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in (("M1", K1.K), ("D1", K1.dist[None]), ("M2", K2.K), ("D2", K2.dist[None])):
        fs.write(k, np.asarray(v, dtype=np.float64))
    fs.write("R", np.eye(3))
    fs.write("T", np.array([[-0.1], [0.0], [0.0]]))
    fs.release()
    return path


def test_info_lists_both_cameras_of_a_stereo_calibration(tmp_path):
    a, b = load_camera(ROOT / "calib" / "cam_a.yaml"), load_camera(ROOT / "calib" / "cam_b.yaml")
    out = info(_stereo(tmp_path / "intrinsics.yml", a, b))
    assert "format: OpenCV stereo calibration, 2 cameras" in out
    assert f"  1 (also left): radtan, fx {a.fx:.3f}" in out and f"  2 (also right): radtan, fx {b.fx:.3f}" in out
    assert "image size not given" in out and "a dataset takes camera '1'" in out
    assert "note: R, T: camera 2 relative to camera 1" in out


# --- motion-capture files ------------------------------------------------------------------------


def test_info_describes_a_motive_export_body_by_body(tmp_path, rng):
    n = 240
    t = np.arange(n) / 120.0
    pos_b = rng.normal(size=(n, 3))
    pos_b[100:130] = np.nan  # 30 rows lost
    pos_b[200:205] = np.nan
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    bodies = [
        MotiveBody("RigA", rng.normal(size=(n, 3)), q, markers=rng.normal(size=(n, 3, 3))),
        MotiveBody("RigB", pos_b, q, markers=rng.normal(size=(n, 4, 3))),
    ]
    p = write_motive_csv(tmp_path / "take.csv", t, bodies, frame_rate=120.0, length_units="Millimeters")
    out = info(p)
    assert "format: OptiTrack Motive CSV export, format version 1.23" in out
    assert "rate: 120 Hz; length units: Millimeters (read as metres); rotation: Quaternion" in out
    assert f"rows: 240, time 0.000..{t[-1]:.3f} s" in out and "rigid bodies: 2" in out
    assert "Rigid Body 'RigA': tracked in 240 of 240 rows, never lost" in out
    assert "Rigid Body 'RigB': tracked in 205 of 240 rows, longest gap 0.258 s (30 rows, 0.825..1.083 s)" in out
    assert "markers: 14" in out  # 7 rigid-body markers and their 7 labelled markers


def test_info_and_evaluate_on_an_export_without_rigid_bodies(formats_dir, tmp_path):
    out = info(formats_dir / "motive-1.23-no-assets.csv")
    assert "rigid bodies: none; this file has no rigid bodies: it holds no assets at all" in out
    assert "rows: 1353" in out and "rate: 360 Hz; length units: Millimeters" in out
    poses = tmp_path / "p.tum"
    poses.write_text("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0 1\n")
    for extra in ([], ["--body-b", "RigB"]):
        r = run("evaluate", poses, formats_dir / "motive-1.23-no-assets.csv", "--out", tmp_path / "e", *extra)
        assert r.exit_code == 1 and "Traceback" not in r.output
        assert "no rigid bodies" in r.output and "no assets at all" in r.output


def test_info_describes_tum_and_generic_csv_trajectories(tmp_path):
    tum = tmp_path / "gt.tum"
    tum.write_text("# timestamp tx ty tz qx qy qz qw\n" + "".join(f"{k / 10:.1f} {k} 0 0 0 0 0 1\n" for k in range(20)))
    out = info(tum)
    assert "format: TUM trajectory" in out and "rate: 10 Hz" in out and "rows: 20, time 0.000..1.900 s" in out
    assert "rotation: quaternion" in out and "tracked in 20 of 20 rows, never lost" in out
    csv = tmp_path / "gt.csv"
    rows = ["time,body,x,y,z"] + [
        f"{k / 100:.2f},{b},{k},0,{'' if b == 'B' and 10 <= k < 14 else 1}" for k in range(30) for b in ("A", "B")
    ]
    csv.write_text("\n".join(rows) + "\n")
    out = info(csv)
    assert "format: generic CSV trajectory" in out and "bodies: 2" in out and "positions only" in out
    assert "CSV 'B': tracked in 26 of 30 rows, longest gap 0.050 s (4 rows, 0.090..0.140 s)" in out


def test_info_on_something_else_says_what_it_tried(tmp_path):
    p = tmp_path / "notes.yaml"
    p.write_text("hello: world\n")
    r = run("info", p)
    assert r.exit_code == 1 and "Traceback" not in r.output and r.output.strip().count("\n") == 0
    assert "not a dataset, a calibration or a motion-capture file" in r.output


# --- a dataset with a stereo calibration ---------------------------------------------------------


def _stereo_dataset(tmp_path, scale=1.0):
    """The sample's frames, both cameras from one stereo file (no image size), camera_name 1 and 2."""
    ds = small_copy(tmp_path, 2)
    a, b = load_camera(ROOT / "calib" / "cam_a.yaml"), load_camera(ROOT / "calib" / "cam_b.yaml")
    if scale != 1.0:
        from dataclasses import replace

        S = np.diag([scale, scale, 1.0])
        a, b = replace(a, K=S @ a.K), replace(b, K=S @ b.K)
    _stereo(ds / "stereo.yml", a, b)
    text = (ds / "dataset.yaml").read_text()
    for k, name in ((1, "cam_a"), (2, "cam_b")):
        text = text.replace(f"camera: {ROOT / 'calib' / name}.yaml", f"camera: stereo.yml\n    camera_name: {k}")
    (ds / "dataset.yaml").write_text(text)
    return ds


def test_a_dataset_takes_its_cameras_from_a_stereo_file_and_the_size_from_its_images(tmp_path):
    ds_dir = _stereo_dataset(tmp_path)
    ds = load_dataset(ds_dir)
    assert ds.rig_a.camera.size == (800, 600) and ds.rig_b.camera.size == (800, 600)
    assert ds.a.camera_name == "1" and ds.b.camera_name == "2" and not ds.warnings
    assert any("gives no image size; taken from the images: 800x600" in n for n in ds.notes)
    np.testing.assert_allclose(ds.rig_b.camera.K, load_camera(ROOT / "calib" / "cam_b.yaml").K)
    out = info(ds_dir)
    assert "(camera '1')" in out and "note: rigs.A.camera: stereo.yml gives no image size" in out
    r = run("solve", ds_dir, "--out", tmp_path / "p.csv", "-q", "--workers", "1")
    assert r.exit_code == 0, r.output
    ref = small_copy(tmp_path / "ref", 2)
    assert run("solve", ref, "--out", tmp_path / "ref.csv", "-q", "--workers", "1").exit_code == 0
    got, want = read_poses(tmp_path / "p.csv"), read_poses(tmp_path / "ref.csv")
    assert got.status == ["ok", "ok"]
    np.testing.assert_allclose(got.t_ab, want.t_ab, atol=1e-9)


@pytest.mark.parametrize("scale,words", [(1.6, "far from the centre"), (2.2, "lies outside the 800x600 images")])
def test_a_stereo_calibration_made_at_another_resolution_is_reported(tmp_path, scale, words):
    ds = load_dataset(_stereo_dataset(tmp_path, scale))
    assert any(words in w for w in ds.warnings) and len(ds.warnings) == 2
    assert words in info(ds.path.parent)


# --- evaluate takes the mocap and its bodies from a dataset --------------------------------------


def test_evaluate_takes_the_mocap_file_and_bodies_from_the_dataset(tmp_path):
    sample = ROOT / "data" / "sample"
    assert run("solve", sample, "--out", tmp_path / "p.csv", "-q", "--workers", "1").exit_code == 0
    r = run("evaluate", tmp_path / "p.csv", sample, "--out", tmp_path / "e", "--no-plots")
    assert r.exit_code == 0, r.output
    assert "bodies rig B: 'RigB', rig A: 'RigA'" in r.output and "reference body_a" in r.output
    r2 = run(
        "evaluate",
        tmp_path / "p.csv",
        sample / "dataset.yaml",
        "--body-a",
        "RigA",
        "--body-b",
        "RigB",
        "--out",
        tmp_path / "e2",
        "--no-plots",
    )
    assert r2.exit_code == 0 and r2.output.splitlines()[1:-1] == r.output.splitlines()[1:-1]
    ds = small_copy(tmp_path, 1)
    (ds / "dataset.yaml").write_text((ds / "dataset.yaml").read_text().replace("mocap: mocap.csv\n", ""))
    r = run("evaluate", tmp_path / "p.csv", ds, "--out", tmp_path / "e3")
    assert r.exit_code == 1 and "dataset.yaml: mocap: names no motion-capture file" in r.output
