"""The simulator end to end: `markercl simulate` writes a dataset that loads and tells the truth."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from markercl.cli import cli
from markercl.dataset import load_dataset
from markercl.frames import pair_frames, read_timestamps
from markercl.geometry import compose_poses, invert_pose, rotation_distance, transform_points
from markercl.io.calibration import load_camera
from markercl.io.motive import read_motive_csv
from markercl.io.poses import read_poses
from tests.tolerances import (
    SIM_CENTROID_PX,
    SIM_IMAGE_CENTROID_PX,
    SIM_MOCAP_EXACT_M,
    SIM_MOCAP_EXACT_RAD,
    SIM_MOCAP_M,
    SIM_MOCAP_RAD,
)


def _simulate(out: Path, *args: str) -> None:
    r = CliRunner().invoke(cli, ["simulate", str(out), "--quiet", *args])
    assert r.exit_code == 0, r.output
    return r


@pytest.fixture(scope="module")
def ds_default(tmp_path_factory) -> Path:
    """Exactly the command of issue #2: `markercl simulate OUT --frames 5 --seed 1` (1600x1200)."""
    out = tmp_path_factory.mktemp("sim") / "out"
    _simulate(out, "--frames", "5", "--seed", "1")
    return out


def _truth_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _read_grey(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None, path
    if img.ndim == 3:
        img = img.sum(axis=2)
    return img.astype(np.float64)


def _centroid(img: np.ndarray, u: float, v: float, r: int) -> np.ndarray:
    """Intensity-weighted centroid in a (2r+1)^2 window, minus the mean of a ring around it."""
    i0, j0 = int(round(v)) - r, int(round(u)) - r
    outer = img[i0 - 4 : i0 + 2 * r + 5, j0 - 4 : j0 + 2 * r + 5]
    inner = img[i0 : i0 + 2 * r + 1, j0 : j0 + 2 * r + 1]
    bg = (outer.sum() - inner.sum()) / (outer.size - inner.size)
    w = inner - bg
    jj, ii = np.meshgrid(np.arange(j0, j0 + 2 * r + 1), np.arange(i0, i0 + 2 * r + 1))
    return np.array([(w * jj).sum() / w.sum(), (w * ii).sum() / w.sum()])


def _reprojection(ds, R_ab, t_ab) -> np.ndarray:
    """Our own projection of the truth: [camera A/B, marker L/R, u/v]."""
    R_ba, t_ba = invert_pose(R_ab, t_ab)
    uv_a = ds.rig_a.camera.pixels_from_rays(transform_points(R_ab, t_ab, ds.rig_b.markers))
    uv_b = ds.rig_b.camera.pixels_from_rays(transform_points(R_ba, t_ba, ds.rig_a.markers))
    return np.stack([uv_a, uv_b])


def _check_images_against_truth(out: Path, tol_px: float) -> int:
    ds = load_dataset(out)
    gt = read_poses(ds.groundtruth)
    rows = _truth_rows(out / "truth_centroids.csv")
    by = {(r["frame"], r["camera"], r["marker"]): r for r in rows}
    pairs = pair_frames(ds).pairs
    checked = 0
    for i, p in enumerate(pairs):
        assert gt.frame[i] == p.frame
        proj = _reprojection(ds, gt.R_ab[i], gt.t_ab[i])
        for ci, path in enumerate((p.image_a, p.image_b)):
            img = _read_grey(path)
            for m, marker in enumerate("LR"):
                row = by[(p.frame, "AB"[ci], marker)]
                uv_file = np.array([float(row["u"]), float(row["v"])])
                # the file says what the ground truth projects to
                assert np.max(np.abs(uv_file - proj[ci, m])) < 1e-6
                if row["visible"] != "1":
                    continue
                c = _centroid(img, *uv_file, r=3)  # +-3 sigma of the spot
                assert np.max(np.abs(c - uv_file)) < tol_px, (p.frame, "AB"[ci], marker, c, uv_file)
                checked += 1
    return checked


def test_default_dataset_loads(ds_default):
    ds = load_dataset(ds_default)
    assert ds.rig_a.baseline == pytest.approx(0.831) and ds.rig_b.baseline == pytest.approx(0.757)
    pairs = pair_frames(ds).pairs
    assert [p.frame for p in pairs] == [f"{k:06d}" for k in range(5)]
    assert all(p.image_a and p.image_b for p in pairs)
    ts = read_timestamps(ds.a.timestamps)
    assert list(ts) == [p.frame for p in pairs]
    assert ds.extra["simulation"]["seed"] == 1
    assert ds.a.mocap_body == "RigA" and ds.b.mocap_body == "RigB"
    cam = ds.rig_a.camera
    assert cam.size == (1600, 1200)
    assert math.degrees(cam.diagonal_fov()) == pytest.approx(75.0, abs=1.5)  # "about 75 degrees"


def test_default_images_show_leds_where_truth_projects(ds_default):
    n = _check_images_against_truth(ds_default, SIM_IMAGE_CENTROID_PX)
    assert n == 20  # every LED in view by default


def test_noise_free_images_show_leds_exactly(tmp_path):
    out = tmp_path / "clean"
    _simulate(
        out,
        "--frames",
        "3",
        "--seed",
        "4",
        "--resolution",
        "640x480",
        "--read-noise",
        "0",
        "--full-well",
        "0",
        "--black-level",
        "0",
        "--background",
        "0",
        "--bit-depth",
        "16",
        "--led-brightness",
        "0.3",
        "--no-mocap",
        "--offset-b",
        "0.2",
        "--offset-b-dir",
        "60",
    )
    assert _check_images_against_truth(out, SIM_CENTROID_PX) == 12


def test_paper_geometry(ds_default):
    ds = load_dataset(ds_default)
    gt = read_poses(ds.groundtruth)
    d = np.linalg.norm(gt.t_ab, axis=1)
    assert np.all((d >= 3.5) & (d <= 6.5))
    # facing each other, roughly upright: B's optical axis points back at A, B's y axis near A's
    zb_in_a = gt.R_ab[:, :, 2]
    to_a = -gt.t_ab / d[:, None]
    assert np.all(np.einsum("ij,ij->i", zb_in_a, to_a) > math.cos(math.radians(45)))
    assert np.all(gt.R_ab[:, 1, 1] > math.cos(math.radians(45)))
    # B's left LED appears on the right of A's image (conventions.md)
    rows = _truth_rows(ds_default / "truth_centroids.csv")
    u = {(r["frame"], r["camera"], r["marker"]): float(r["u"]) for r in rows}
    for f in gt.frame:
        assert u[(f, "A", "L")] > u[(f, "A", "R")]
        assert u[(f, "B", "L")] > u[(f, "B", "R")]


def _pose_of(entry) -> tuple[np.ndarray, np.ndarray]:
    T = np.array(entry["matrix"], dtype=np.float64)
    return T[:3, :3], T[:3, 3]


def _mocap_vs_truth(out: Path, moving_a: bool) -> tuple[float, float, int]:
    ds = load_dataset(out)
    gt = read_poses(ds.groundtruth)
    truth = yaml.safe_load((out / "mocap_truth.yaml").read_text())
    take = read_motive_csv(ds.mocap)
    body_b = take.body(ds.b.mocap_body)
    body_a = take.body(ds.a.mocap_body)
    R_bodyb_b, t_bodyb_b = _pose_of(truth["T_bodyb_b"])
    offset = truth["time_offset_s"]
    worst_t = worst_r = 0.0
    n = 0
    for i in range(len(gt)):
        t_m = gt.timestamp[i] + offset  # t_mocap = t_camera + time_offset_s
        k = int(np.argmin(np.abs(body_b.time_s - t_m)))
        assert abs(body_b.time_s[k] - t_m) < 1e-6
        if not (np.all(np.isfinite(body_b.t_w_body[k])) and np.all(np.isfinite(body_a.t_w_body[k]))):
            continue  # a tracking gap
        if moving_a:
            R_a_bodya, t_a_bodya = _pose_of(truth["T_a_bodya"])
            R_bodya_w, t_bodya_w = invert_pose(body_a.R_w_body[k], body_a.t_w_body[k])
            R_a_w, t_a_w = compose_poses(R_a_bodya, t_a_bodya, R_bodya_w, t_bodya_w)
        else:
            assert truth["T_a_w"] is not None
            R_a_w, t_a_w = _pose_of(truth["T_a_w"])
        R, t = compose_poses(*compose_poses(R_a_w, t_a_w, body_b.R_w_body[k], body_b.t_w_body[k]), R_bodyb_b, t_bodyb_b)
        worst_t = max(worst_t, float(np.linalg.norm(t - gt.t_ab[i])))
        worst_r = max(worst_r, float(rotation_distance(R, gt.R_ab[i])))
        n += 1
    return worst_t, worst_r, n


def test_groundtruth_is_mocap_composed_with_the_fixed_transforms(ds_default):
    worst_t, worst_r, n = _mocap_vs_truth(ds_default, moving_a=False)
    assert n >= 4
    assert worst_t < SIM_MOCAP_M and worst_r < SIM_MOCAP_RAD


def test_smooth_motion_moving_a_clock_offset_mocap(tmp_path):
    out = tmp_path / "smooth"
    _simulate(
        out,
        "--frames",
        "8",
        "--seed",
        "3",
        "--resolution",
        "320x240",
        "--motion",
        "smooth",
        "--a-moving",
        "--mocap-time-offset",
        "0.25",
        "--mocap-version",
        "1.21",
        "--mocap-units",
        "Millimeters",
        "--mocap-dropout",
        "0",
        "--mocap-noise",
        "0",
        "--mocap-noise-deg",
        "0",
    )
    truth = yaml.safe_load((out / "mocap_truth.yaml").read_text())
    assert truth["T_a_w"] is None and truth["time_offset_s"] == 0.25
    # noise-free mocap: only the file's 6 decimals separate it from the truth (A's orientation error
    # is multiplied by the ~5 m distance, so the noisy case is checked with static A above)
    worst_t, worst_r, n = _mocap_vs_truth(out, moving_a=True)
    assert n == 8
    assert worst_t < SIM_MOCAP_EXACT_M and worst_r < SIM_MOCAP_EXACT_RAD
    # smooth: consecutive poses move a little, not jump
    gt = read_poses(out / "groundtruth.csv")
    steps = np.linalg.norm(np.diff(gt.t_ab, axis=0), axis=1)
    assert np.all(steps < 0.5) and np.any(steps > 1e-3)


def _rows(path: Path, n: int = 8) -> list[list[str]]:
    with open(path, newline="", encoding="utf-8-sig") as f:
        return [row for _, row in zip(range(n), csv.reader(f))]


@pytest.mark.parametrize(
    "version, sample", [("1.23", "motive-1.23-no-assets.csv"), ("1.21", "motive-1.21-rigid-body.csv")]
)
def test_motive_header_matches_real_exports(ds_default, tmp_path, formats_dir, version, sample):
    if version == "1.23":
        ours_path = ds_default / "mocap.csv"
    else:
        ours_path = tmp_path / "s121" / "mocap.csv"
        _simulate(
            ours_path.parent, "--frames", "2", "--seed", "5", "--resolution", "320x240", "--mocap-version", "1.21"
        )
    ours, real = _rows(ours_path), _rows(formats_dir / sample)
    # row 1: key/value pairs, the same keys in the same order as the real export
    keys = lambda row: row[0::2]  # noqa: E731
    assert keys(ours[0]) == keys(real[0])
    meta = dict(zip(ours[0][0::2], ours[0][1::2]))
    assert meta["Format Version"] == version and meta["Rotation Type"] == "Quaternion"
    assert meta["Length Units"] == "Meters" and meta["Coordinate Space"] == "Global"
    # row 2 blank; rows 3-5 Type/Name/ID (labelled in 1.23, blank labels in 1.21)
    assert ours[1] == [] and real[1] == []
    for j in (2, 3, 4):
        assert ours[j][:2] == real[j][:2]
    assert set(ours[2][2:]) >= {"Rigid Body"}
    assert {"RigA", "RigB"} <= set(ours[3][2:])
    # row 6: Rotation/Position kinds; row 7: Frame, Time
    assert ours[5][:2] == ["", ""] and ours[5][2:9] == ["Rotation"] * 4 + ["Position"] * 3
    if real[5][2:]:
        assert real[5][2:9] == ours[5][2:9]
    assert ours[6][:2] == real[6][:2]
    assert ours[6][2:9] == ["X", "Y", "Z", "W", "X", "Y", "Z"]
    # every header row has the width of the data rows
    assert len({len(r) for r in ours[2:8]}) == 1


def test_motive_leaves_untracked_samples_blank(ds_default):
    with open(ds_default / "mocap.csv", newline="") as f:
        rows = list(csv.reader(f))[7:]
    blank_b = [r for r in rows if all(c == "" for c in r[10:18])]
    assert 0 < len(blank_b) < 0.05 * len(rows)
    assert all(r[0] != "" and r[1] != "" for r in blank_b)  # Frame and Time are still there
    t = np.array([float(r[1]) for r in rows])
    assert t[0] == 0.0 and np.allclose(np.diff(t), 1 / 120, atol=2e-6)
    gt = read_poses(ds_default / "groundtruth.csv")
    assert t[-1] >= gt.timestamp[-1]  # covers the camera time span


def test_deterministic_for_a_seed(tmp_path):
    args = [
        "--frames",
        "3",
        "--resolution",
        "200x150",
        "--distractors",
        "1-3",
        "--hot-pixels",
        "5",
        "--drop-prob",
        "0.3",
        "--led-colors",
        "distinct",
        "--motion",
        "smooth",
        "--bloom",
        "0.2",
    ]
    _simulate(tmp_path / "one", "--seed", "7", *args)
    _simulate(tmp_path / "two", "--seed", "7", *args)
    _simulate(tmp_path / "three", "--seed", "8", *args)
    files = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*") if p.is_file())
    assert len(files) == 3 * 2 + 9
    for rel in files:
        assert (tmp_path / "one" / rel).read_bytes() == (tmp_path / "two" / rel).read_bytes(), rel
    assert (tmp_path / "one" / "a" / "000000.png").read_bytes() != (
        tmp_path / "three" / "a" / "000000.png"
    ).read_bytes()
    assert (tmp_path / "one" / "groundtruth.csv").read_bytes() != (tmp_path / "three" / "groundtruth.csv").read_bytes()


def test_given_calibration_and_colour_images(tmp_path, formats_dir):
    import cv2

    out = tmp_path / "ros"
    _simulate(
        out,
        "--frames",
        "2",
        "--seed",
        "2",
        "--calib-a",
        str(formats_dir / "ros-camera-info.yaml"),
        "--led-colors",
        "distinct",
        "--calib-format",
        "kalibr",
        "--resolution",
        "640x480",
    )
    ds = load_dataset(out)
    given = load_camera(formats_dir / "ros-camera-info.yaml")
    np.testing.assert_array_equal(ds.rig_a.camera.K, given.K)
    np.testing.assert_array_equal(ds.rig_a.camera.dist[:4], given.dist[:4])
    assert not np.any(ds.rig_a.camera.dist[4:]) and not np.any(given.dist[4:])
    assert ds.rig_a.camera.size == given.size == ds.rig_b.camera.size
    img = cv2.imread(str(out / "a" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert img.ndim == 3 and img.shape[:2] == (given.height, given.width)
    # B's L is red, R green (BGR): check the channel at the true projections
    rows = {(r["camera"], r["marker"]): r for r in _truth_rows(out / "truth_centroids.csv") if r["frame"] == "000000"}
    uL = rows[("A", "L")]
    uR = rows[("A", "R")]
    pL = img[int(round(float(uL["v"]))), int(round(float(uL["u"])))].astype(int)
    pR = img[int(round(float(uR["v"]))), int(round(float(uR["u"])))].astype(int)
    assert pL[2] > 3 * pL[1] and pR[1] > 3 * pR[2]


def test_dropped_leds_are_not_drawn(tmp_path):
    out = tmp_path / "drop"
    _simulate(
        out,
        "--frames",
        "4",
        "--seed",
        "9",
        "--resolution",
        "320x240",
        "--drop-prob",
        "0.5",
        "--no-mocap",
        "--read-noise",
        "0",
        "--full-well",
        "0",
        "--background",
        "0",
        "--black-level",
        "0",
    )
    rows = _truth_rows(out / "truth_centroids.csv")
    dropped = [r for r in rows if r["reason"] == "dropped"]
    assert dropped and all(r["visible"] == "0" for r in dropped)
    for r in dropped:
        img = _read_grey(out / r["camera"].lower() / f"{r['frame']}.png")
        u, v = int(round(float(r["u"]))), int(round(float(r["v"])))
        others = [o for o in rows if o["frame"] == r["frame"] and o["camera"] == r["camera"] and o["visible"] == "1"]
        if all(abs(float(o["u"]) - u) > 10 or abs(float(o["v"]) - v) > 10 for o in others):
            assert img[v - 3 : v + 4, u - 3 : u + 4].max() == 0
    assert not (out / "mocap.csv").exists() and "mocap" not in yaml.safe_load((out / "dataset.yaml").read_text())


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--frames", "0"], "--frames"),
        (["--distance", "7-3"], "--distance"),
        (["--distance", "far"], "--distance"),
        (["--resolution", "big"], "--resolution"),
        (["--led-colors", "purple"], "--led-colors"),
        (["--distractors", "3-1"], "--distractors"),
        (["--distractor-kinds", "ghost"], "--distractor-kinds"),
        (["--bit-depth", "12"], "--bit-depth"),
        (["--drop-prob", "1.5"], "--drop-prob"),
        (["--distance", "0.3-0.4", "--resolution", "160x120"], "--distance"),
        (["--calib", "/no/such/file.yaml"], "--calib"),
        (["--fov", "200"], "--fov"),
    ],
)
def test_bad_options_are_clear_errors(tmp_path, args, needle):
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "o"), "--quiet", *args])
    assert r.exit_code != 0
    assert needle in r.output and "Traceback" not in r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)


def test_refuses_a_non_empty_folder_without_overwrite(tmp_path):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "notes.txt").write_text("mine")
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "o"), "-n", "1", "--resolution", "160x120"])
    assert r.exit_code == 1 and "--overwrite" in r.output
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "o"), "-n", "1", "--resolution", "160x120", "--overwrite"])
    assert r.exit_code == 1 and "refusing" in r.output
    assert (tmp_path / "o" / "notes.txt").read_text() == "mine"
    _simulate(tmp_path / "p", "-n", "3", "--resolution", "160x120", "--no-mocap")
    _simulate(tmp_path / "p", "-n", "1", "--resolution", "160x120", "--no-mocap", "--overwrite")
    assert len(list((tmp_path / "p" / "a").iterdir())) == 1


def test_calibration_without_image_size_needs_resolution(tmp_path, formats_dir):
    calib = formats_dir / "opencv-filestorage-camera.yml"
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "o"), "-n", "1", "--calib", str(calib)])
    assert r.exit_code == 1 and "--resolution" in r.output and calib.name in r.output
    assert not (tmp_path / "o").exists()  # nothing written before the options are known to work
    _simulate(tmp_path / "o", "-n", "1", "--calib", str(calib), "--resolution", "640x480", "--no-mocap")
    assert load_dataset(tmp_path / "o").rig_b.camera.size == (640, 480)
