"""markercl solve: the whole path on simulated data, bad input, resume, workers, formats, rerun."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.dataset import load_dataset
from markercl.geometry import rotation_distance
from markercl.io.poses import read_poses
from markercl.pipeline import OUTPUT_COLUMNS, SolveOptions, solve_dataset
from tests.conftest import ROOT, read_rrd

SAMPLE = ROOT / "data" / "sample"


def errors(poses, truth):
    """Position (m) and orientation (rad) errors of the rows with a pose, by frame."""
    t = {f: i for i, f in enumerate(truth.frame)}
    idx = [i for i in range(len(poses)) if poses.ok[i]]
    j = [t[poses.frame[i]] for i in idx]
    dp = np.linalg.norm(poses.t_ab[idx] - truth.t_ab[j], axis=1)
    dr = rotation_distance(poses.R_ab[idx], truth.R_ab[j])
    return dp, dr


def run(args, cwd=None):
    r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return r


def small_copy(tmp_path, n=6):
    """A copy of the first n frames of the sample dataset (calibrations included)."""
    ds = tmp_path / "ds"
    (ds / "a").mkdir(parents=True)
    (ds / "b").mkdir()
    for k in range(n):
        for f in ("a", "b"):
            shutil.copy(SAMPLE / f / f"{k:06d}.png", ds / f / f"{k:06d}.png")
    text = (SAMPLE / "dataset.yaml").read_text().replace("../../calib/", str(ROOT / "calib") + "/")
    for name in (
        "groundtruth.csv",
        "mocap.csv",
        "timestamps_a.csv",
        "timestamps_b.csv",
        "truth_centroids.csv",
        "mocap_truth.yaml",
    ):
        if (SAMPLE / name).exists():
            shutil.copy(SAMPLE / name, ds / name)
    (ds / "dataset.yaml").write_text(text)
    return ds


# ------------------------------------------------------------------ accuracy
def test_whole_path_on_the_sample_dataset(tmp_path):
    out = tmp_path / "poses.csv"
    r = run(["solve", SAMPLE, "--out", out, "--workers", "1"])
    assert r.exit_code == 0, r.output
    poses = read_poses(out)
    truth = read_poses(SAMPLE / "groundtruth.csv")
    assert poses.frame == truth.frame, "every frame accounted for, in order"
    assert all(s == "ok" for s in poses.status)
    dp, dr = errors(poses, truth)
    assert np.median(dp) < 0.005 and np.median(dr) < 0.002
    header = out.read_text().splitlines()[0].split(",")
    assert tuple(header) == OUTPUT_COLUMNS and header[:9] == ["frame", "status", "x", "y", "z", "qx", "qy", "qz", "qw"]
    assert "ok: 30" in r.output and "ms per frame pair" in r.output


@pytest.mark.slow
def test_whole_path_paper_resolution_with_clutter(tmp_path):
    ds = tmp_path / "sim"
    r = run(
        [
            "simulate",
            ds,
            "--frames",
            "8",
            "--seed",
            "11",
            "--distractors",
            "1-2",
            "--roll",
            "-40,40",
            "-q",
            "--no-mocap",
        ]
    )
    assert r.exit_code == 0, r.output
    out = tmp_path / "poses.csv"
    r = run(["solve", ds, "--out", out, "-q"])
    assert r.exit_code == 0, r.output
    poses, truth = read_poses(out), read_poses(ds / "groundtruth.csv")
    assert poses.frame == truth.frame
    dp, dr = errors(poses, truth)
    assert poses.ok.sum() >= 7, poses.status
    assert np.median(dp) < 0.005 and np.median(dr) < 0.002
    # no confidently wrong pose
    assert dp.max() < 0.05 and dr.max() < 0.02


def test_centroids_input_skips_detection(tmp_path):
    out = tmp_path / "p.csv"
    r = run(["solve", SAMPLE, "--centroids", SAMPLE / "truth_centroids.csv", "--out", out])
    assert r.exit_code == 0, r.output
    poses, truth = read_poses(out), read_poses(SAMPLE / "groundtruth.csv")
    dp, dr = errors(poses, truth)
    assert poses.ok.all() and dp.max() < 1e-6 and dr.max() < 1e-6  # the true projections: exact


def test_detect_then_solve_centroids_reproduces_the_image_solve(tmp_path):
    """detect's sigma_px column is the per-LED noise of `solve --centroids`: same poses and uncertainties
    as solving from the images."""
    ds = small_copy(tmp_path, 4)
    cen, p_img, p_cen = tmp_path / "c.csv", tmp_path / "img.csv", tmp_path / "cen.csv"
    assert run(["detect", ds, "--out", cen, "-q"]).exit_code == 0
    assert run(["solve", ds, "--out", p_img, "-q", "--workers", "1"]).exit_code == 0
    r = run(["solve", ds, "--centroids", cen, "--out", p_cen, "-q"])
    assert r.exit_code == 0, r.output
    a, b = read_poses(p_img), read_poses(p_cen)
    assert a.frame == b.frame and a.ok.all() and b.ok.all()
    np.testing.assert_allclose(b.t_ab, a.t_ab, atol=1e-4)  # centroids round-tripped through text
    ca = np.array([float(x) for x in a.columns["sigma_pos_m"]])
    cb = np.array([float(x) for x in b.columns["sigma_pos_m"]])
    np.testing.assert_allclose(cb, ca, rtol=0.01)


def _solve_two_frames_of_edited_centroids(tmp_path, row: int, edit):
    """Solve the sample's first two frames from its true centroids, row ``row`` (0-7) of them edited by
    ``edit(cells)``; returns the poses read back."""
    lines = (SAMPLE / "truth_centroids.csv").read_text().splitlines()
    head, rows = lines[0], lines[1:9]  # two frames
    cells = rows[row].split(",")
    edit(cells)
    rows[row] = ",".join(cells)
    cen = tmp_path / "c.csv"
    cen.write_text("\n".join([head] + rows) + "\n")
    out = tmp_path / "p.csv"
    r = run(["solve", SAMPLE, "--centroids", cen, "--out", out, "-q"])
    assert r.exit_code == 0, r.output
    return read_poses(out)


def test_centroids_with_a_blank_led_give_that_frame_a_status(tmp_path):
    def blank(cells):
        cells[3] = cells[4] = ""  # the user's detector missed this LED

    p = _solve_two_frames_of_edited_centroids(tmp_path, 1, blank)
    assert list(p.status) == ["leds_not_found", "ok"]


def test_centroids_outside_the_image_give_that_frame_invalid_input(tmp_path):
    """A centroid beyond the image (a user's detector that reports in another image size, or a typo) is
    named in the frame's detail, not solved."""
    seen = {}

    def far(cells):
        seen["led"] = f"{cells[1]}:{cells[2]}"
        cells[3] = "5000.0"

    p = _solve_two_frames_of_edited_centroids(tmp_path, 2, far)
    assert list(p.status) == ["invalid_input", "ok"]
    detail = p.columns["detail"][0]
    assert f"{seen['led']} (5000, " in detail and "outside the" in detail


def test_workers_give_the_same_rows_as_one_process(tmp_path):
    ds = load_dataset(small_copy(tmp_path, 6))
    a = solve_dataset(ds, tmp_path / "one.csv", options=SolveOptions(workers=1))
    b = solve_dataset(ds, tmp_path / "two.csv", options=SolveOptions(workers=2, chunk=2))
    assert a.n_ok == b.n_ok == 6
    strip = lambda p: [ln.rsplit(",", 2)[0] for ln in p.read_text().splitlines()]  # noqa: E731  (drop timing)
    assert strip(tmp_path / "one.csv") == strip(tmp_path / "two.csv")


def test_tum_output(tmp_path):
    ds = small_copy(tmp_path, 3)
    out = tmp_path / "p.tum"
    r = run(["solve", ds, "--format", "tum", "--out", out, "-q"])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == 3 and all(len(ln.split()) == 8 for ln in lines)
    assert not (tmp_path / "p.tum.partial").exists()


# ------------------------------------------------------------------ bad input
def test_bad_frames_get_a_status_and_the_run_goes_on(tmp_path):
    ds = small_copy(tmp_path, 6)
    (ds / "a" / "000000.png").write_bytes(b"")  # empty
    (ds / "b" / "000001.png").write_bytes(b"\x89PNG\r\n\x1a\n corrupt")  # corrupt
    data = (ds / "a" / "000002.png").read_bytes()
    (ds / "a" / "000002.png").write_bytes(data[: len(data) // 3])  # truncated
    (ds / "b" / "000003.png").unlink()  # missing partner
    cv2.imwrite(str(ds / "a" / "000004.png"), np.zeros((100, 120), np.uint8))  # wrong size
    img = cv2.imread(str(ds / "b" / "000005.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(ds / "b" / "000005.png"), np.zeros_like(img))  # no LEDs
    cv2.imwrite(str(ds / "a" / "000099.png"), np.zeros_like(img))  # only in A
    out = tmp_path / "p.csv"
    r = run(["solve", ds, "--out", out])
    assert r.exit_code == 0, r.output
    poses = read_poses(out)
    st = dict(zip(poses.frame, poses.status))
    assert st == {
        "000000": "empty_image",
        "000001": "unreadable_image",
        "000002": "unreadable_image",
        "000003": "missing_image",
        "000004": "wrong_image_size",
        "000005": "leds_not_found",
        "000099": "missing_image",
    }
    # pose cells are empty where there is no pose
    rows = [ln.split(",") for ln in out.read_text().splitlines()[1:]]
    assert all(all(c == "" for c in row[2:9]) for row in rows)
    assert "empty_image: 1" in r.output and "unreadable_image: 2" in r.output


def test_three_leds_and_degenerate_centroids(tmp_path):
    ds = small_copy(tmp_path, 2)
    img = cv2.imread(str(ds / "a" / "000000.png"), cv2.IMREAD_UNCHANGED)
    cv2.circle(img, (60, 80), 2, 255, -1)  # a third bright spot, far from the LEDs
    cv2.imwrite(str(ds / "a" / "000000.png"), img)
    out = tmp_path / "p.csv"
    r = run(["solve", ds, "--out", out, "-q"])
    assert r.exit_code == 0
    p = read_poses(out)
    assert p.status[0] == "ok"
    # centroids that make the geometry collapse: both LEDs of one image at the same pixel
    c = tmp_path / "c.csv"
    c.write_text(
        "frame,camera,marker,u,v\n"
        "000000,A,L,400,300\n000000,A,R,400,300\n000000,B,L,380,300\n000000,B,R,420,300\n"
        "000001,A,L,400,300\n"
    )
    out2 = tmp_path / "p2.csv"
    r = run(["solve", ds, "--centroids", c, "--out", out2, "-q"])
    assert r.exit_code == 0, r.output
    p = read_poses(out2)
    assert p.status == ["degenerate", "leds_not_found"]
    assert np.all(np.isnan(p.t_ab))


def test_unusable_dataset_is_a_clear_error(tmp_path):
    r = CliRunner().invoke(cli, ["solve", str(tmp_path)])
    assert r.exit_code == 1 and "no dataset.yaml" in r.output
    ds = small_copy(tmp_path, 1)
    (ds / "dataset.yaml").write_text(
        (ds / "dataset.yaml").read_text().replace(str(ROOT / "calib") + "/cam_a.yaml", "nope.yaml")
    )
    r = CliRunner().invoke(cli, ["solve", str(ds)])
    assert r.exit_code == 1 and "nope.yaml" in r.output and "Traceback" not in r.output


def test_bad_outputs_and_options_are_refused_before_any_work(tmp_path):
    ds = small_copy(tmp_path, 2)
    r = run(["solve", ds, "--out", tmp_path, "--overwrite"])  # a folder
    assert r.exit_code == 1 and "is a folder" in r.output and not list(tmp_path.glob("*.partial"))
    for bad in ("0", "-1", "nan"):
        r = run(["solve", ds, "--out", tmp_path / "p.csv", "--sigma-px", bad])
        assert r.exit_code == 2 and "--sigma-px" in r.output
    r = run(["solve", ds, "--out", tmp_path / "p.csv", "--workers", "0"])
    assert r.exit_code == 2 and "--workers" in r.output
    # a finished CSV run resumed as TUM would lose its statuses: refused
    assert run(["solve", ds, "--out", tmp_path / "p.csv", "-q"]).exit_code == 0
    before = (tmp_path / "p.csv").read_text()
    r = run(["solve", ds, "--out", tmp_path / "p.csv", "--resume", "--format", "tum"])
    assert r.exit_code == 1 and "TUM" in r.output and (tmp_path / "p.csv").read_text() == before


def test_dataset_without_any_image_is_an_error(tmp_path):
    ds = small_copy(tmp_path, 1)
    for cam in ("a", "b"):
        for f in (ds / cam).iterdir():
            f.unlink()
    r = run(["solve", ds, "--out", tmp_path / "p.csv"])
    assert r.exit_code == 1 and "no frames to solve" in r.output and "no images in" in r.output


def test_existing_output_is_not_overwritten_silently(tmp_path):
    ds = small_copy(tmp_path, 1)
    out = tmp_path / "p.csv"
    out.write_text("precious\n")
    r = CliRunner().invoke(cli, ["solve", str(ds), "--out", str(out)])
    assert r.exit_code == 1 and "--resume" in r.output and out.read_text() == "precious\n"
    r = CliRunner().invoke(cli, ["solve", str(ds), "--out", str(out), "--overwrite", "-q"])
    assert r.exit_code == 0 and read_poses(out).status == ["ok"]


# ------------------------------------------------------------------ resume
class _Stop(Exception):
    pass


def _interrupt_after(ds, out, n):
    """Start solving ``ds`` into ``out`` and stop it (as Ctrl-C would) after ``n`` frames."""

    def stop(done, total):
        if done == n:
            raise _Stop

    with pytest.raises(_Stop):
        solve_dataset(ds, out, options=SolveOptions(workers=1), progress=stop)


def test_interrupted_run_keeps_rows_and_resumes_without_redoing(tmp_path):
    ds = load_dataset(small_copy(tmp_path, 6))
    out = tmp_path / "p.csv"
    _interrupt_after(ds, out, 3)
    partial = tmp_path / "p.csv.partial"
    assert not out.exists() and len(partial.read_text().splitlines()) == 1 + 3

    logged = []

    class Logger:
        def log_frame(self, res):
            logged.append(res.frame)

    s = solve_dataset(ds, out, options=SolveOptions(workers=1), resume=True, logger=Logger())
    assert logged == ["000003", "000004", "000005"], "finished frames are not redone"
    assert s.resumed == 3 and s.n_frames == 6
    assert read_poses(out).frame == [f"{k:06d}" for k in range(6)]
    assert not partial.exists() and not list(tmp_path.glob("p.csv.partial*"))


def test_resume_with_other_settings_is_refused(tmp_path):
    """Resuming an interrupted run with other options would mix two kinds of rows in one file."""
    ds = load_dataset(small_copy(tmp_path, 4))
    out = tmp_path / "p.csv"
    _interrupt_after(ds, out, 2)
    r = run(["solve", ds.path.parent, "--out", out, "--resume", "--no-refine", "-q"])
    assert r.exit_code == 1 and "other settings" in r.output and "refine: True then, False now" in r.output
    r = run(["solve", ds.path.parent, "--out", out, "--resume", "--centroid", "binary", "-q"])
    assert r.exit_code == 1 and "detection options" in r.output
    r = run(["solve", ds.path.parent, "--out", out, "--resume", "-q", "--workers", "2"])  # workers do not matter
    assert r.exit_code == 0, r.output
    assert read_poses(out).ok.all() and len(read_poses(out)) == 4


# ------------------------------------------------------------------ rerun
def test_rerun_recording_reads_back_with_the_poses(tmp_path):
    pytest.importorskip("rerun")
    ds = small_copy(tmp_path, 3)
    out, rrd = tmp_path / "p.csv", tmp_path / "run.rrd"
    r = run(["solve", ds, "--out", out, "--rrd", rrd, "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    poses = read_poses(out)
    table = read_rrd(rrd)
    cols = set(table.column_names)
    for ent in (
        "/world/rig_b:Transform3D:translation",
        "/world/rig_b:Transform3D:mat3x3",
        "/world/rig_a/camera/image:EncodedImage:blob",
        "/world/rig_b/camera/image:EncodedImage:blob",
        "/world/rig_a/camera/image/leds:Points2D:positions",
        "/world/rig_a/camera/image/blobs:Points2D:positions",
        "/world/rays/a:LineStrips3D:strips",
        "/metrics/residual_px:Scalars:scalars",
        "/log/status:TextLog:text",
        "/world/rig_a/camera:Pinhole:image_from_camera",
    ):
        assert ent in cols, ent
    frames = table.column("frame").to_pylist()
    tr = table.column("/world/rig_b:Transform3D:translation").to_pylist()
    got = {f: np.array(t[0]) for f, t in zip(frames, tr) if t is not None}
    assert sorted(got) == [0, 1, 2]
    for k in range(3):
        np.testing.assert_allclose(got[k], poses.t_ab[k], atol=1e-5)  # float32 in the recording
    texts = [t for t in table.column("/log/status:TextLog:text").to_pylist() if t]
    assert any("000002: ok" in t[0] for t in texts)
    labels = [x for x in table.column("/world/rig_a/camera/image/leds:Points2D:labels").to_pylist() if x]
    assert labels[0] == ["B.L", "B.R"]


def test_process_pair_reuses_the_selection_closed_form_with_the_same_result():
    """process_pair hands the LED choice's rays and closed form to the solver; the pose, residual
    and covariance must equal those of solving the chosen pixels from scratch."""
    from markercl.frames import pair_frames, read_image
    from markercl.pipeline import _solve_one, process_pair

    ds = load_dataset(ROOT / "data" / "sample")
    checked = 0
    for p in pair_frames(ds).pairs[:5]:
        res = process_pair(read_image(p.image_a), read_image(p.image_b), ds.rig_a, ds.rig_b)
        assert res.status == "ok", res.detail
        sel = res.selection
        assert sel.closed_form is not None and sel.closed_form.n == 1
        np.testing.assert_allclose(sel.rays_a, ds.rig_a.camera.rays_from_pixels(sel.uv_a), atol=1e-12)
        np.testing.assert_allclose(sel.rays_b, ds.rig_b.camera.rays_from_pixels(sel.uv_b), atol=1e-12)
        sigma = np.stack([sel.sigma_a, sel.sigma_b])
        fresh = _solve_one(sel.uv_a, sel.uv_b, ds.rig_a, ds.rig_b, sigma, True)
        assert fresh.status == res.status
        np.testing.assert_allclose(res.t_ab, fresh.t_ab, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.R_ab, fresh.R_ab, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.residual_px, fresh.residual_px, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(res.covariance, fresh.covariance, rtol=1e-5, atol=1e-15)
        checked += 1
    assert checked == 5


def _rolling_run(tmp_path, seed, **kw):
    """A smooth run of rig B rolling through large angles about its line of sight to A."""
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    root = tmp_path / f"roll{seed}"
    simulate_dataset(
        root,
        SimConfig(
            frames=24,
            seed=seed,
            width=640,
            height=480,
            motion="smooth",
            roll=(-180.0, 180.0),
            motion_period=1.0,
            mocap=False,
            **kw,
        ),
        overwrite=True,
    )
    return root, read_poses(root / "groundtruth.csv")


def _labels(poses, truth):
    """Per frame: 'o' ok and right, 'W' ok but turned by ~180 degrees (wrong L/R labels), 'a' not ok."""
    err = np.degrees(rotation_distance(poses.R_ab, truth.R_ab))
    return "".join("a" if s != "ok" else ("W" if e > 90 else "o") for s, e in zip(np.asarray(poses.status), err))


def test_solve_temporal_rule_carries_labels_across_the_whole_run_with_workers(tmp_path):
    """With --identify temporal the frames are solved in order in one process, so the labels found on
    the first (upright) frame are carried through rolls where the upright rule alone cannot decide."""
    root, truth = _rolling_run(tmp_path, 10)
    out_u, out_t = tmp_path / "upright.csv", tmp_path / "temporal.csv"
    r = run(["solve", root, "--out", out_u, "-q", "--workers", "2"])
    assert r.exit_code == 0, r.output
    upright = _labels(read_poses(out_u), truth)
    assert "a" in upright and "W" not in upright  # the run reaches rolls the upright rule leaves ambiguous
    r = run(["solve", root, "--out", out_t, "--workers", "2", "--identify", "temporal,upright"])
    assert r.exit_code == 0, r.output
    assert _labels(read_poses(out_t), truth) == "o" * 24
    assert "(1 worker" in r.stderr  # said, not hidden


def test_solve_colour_rule_identifies_any_roll(tmp_path):
    root, truth = _rolling_run(tmp_path, 5, led_colors=("red", "green", "red", "green"))
    out_u, out_c = tmp_path / "upright.csv", tmp_path / "color.csv"
    r = run(["solve", root, "--out", out_u, "-q", "--workers", "2"])
    assert r.exit_code == 0, r.output
    assert "W" in _labels(read_poses(out_u), truth)  # B upside down: the upright rule's documented limit
    r = run(
        [
            "solve",
            root,
            "--out",
            out_c,
            "-q",
            "--workers",
            "2",
            "--identify",
            "color,upright",
            "--led-colors",
            "red,green",
        ]
    )
    assert r.exit_code == 0, r.output
    assert _labels(read_poses(out_c), truth) == "o" * 24
    # the colours alone turn the colour rule on
    r = run(["solve", root, "--out", out_c, "-q", "--overwrite", "--led-colors", "red,green"])
    assert r.exit_code == 0, r.output
    assert _labels(read_poses(out_c), truth) == "o" * 24


def test_solve_detector_options_are_checked(tmp_path):
    r = run(["solve", ROOT / "data" / "sample", "--out", tmp_path / "p.csv", "--led-colors", "purple-ish"])
    assert r.exit_code != 0 and "--led-colors" in r.output
    r = run(["solve", ROOT / "data" / "sample", "--out", tmp_path / "p.csv", "--distance-range", "3"])
    assert r.exit_code != 0 and "--distance-range" in r.output
