"""``markercl calibrate`` end to end on rendered boards (issue #8).

The images come from ``markercl simulate-board`` (a known camera, exact
distortion); the calibration goes through the command line and the file it
writes is read back with ``load_camera``.
"""

import shutil

import cv2
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from markercl.calibration import Board, calibrate_detections, detect_board
from markercl.cli import cli
from markercl.io.calibration import load_camera
from markercl.sim.checkerboard import PRESET_POSES, preset_camera, simulate_board_views
from tests.tolerances import CALIB_INTRINSICS_REL, CALIB_RMS_PX, CALIB_STD_FACTOR

BOARD_ARGS = ["--cols", "9", "--rows", "6", "--square", "0.03"]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def simulate(out, camera, views, seed):
    r = run("simulate-board", out, "--camera", camera, "--views", views, "--seed", seed, *BOARD_ARGS)
    assert r.exit_code == 0, r.output
    assert "markercl calibrate" in r.output
    return out


@pytest.fixture(scope="module")
def radtan_set(tmp_path_factory):
    """15 views of a 9x6 board from the k1 = -0.30 camera at 800x600."""
    return simulate(tmp_path_factory.mktemp("radtan"), "radtan", 15, 21)


@pytest.fixture(scope="module")
def fisheye_set(tmp_path_factory):
    return simulate(tmp_path_factory.mktemp("fisheye"), "fisheye", 16, 22)


def assert_close_to_truth(cam, true):
    for name in ("fx", "fy", "cx", "cy"):
        got, want = getattr(cam, name), getattr(true, name)
        assert abs(got / want - 1) < CALIB_INTRINSICS_REL, f"{name}: {got} vs {want}"


def test_calibrate_recovers_the_simulating_camera(radtan_set, tmp_path):
    """Issue #8: fx, fy, cx, cy within 0.3 % and RMS below 0.2 px, with k1 = -0.30."""
    true = load_camera(radtan_set / "camera_true.yaml")
    assert true.dist[0] == pytest.approx(-0.30)
    out = tmp_path / "cam.yaml"
    r = run("calibrate", radtan_set / "images", *BOARD_ARGS, "--out", out, "--report", tmp_path / "report.yaml")
    assert r.exit_code == 0, r.output
    cam = load_camera(out)
    assert cam.model == "radtan" and cam.size == (800, 600)
    assert_close_to_truth(cam, true)
    rep = yaml.safe_load((tmp_path / "report.yaml").read_text())
    assert rep["rms_px"] < CALIB_RMS_PX
    assert rep["views_used"] >= 12
    # the reported uncertainties are honest: the truth lies within a few standard deviations
    for name, want in zip(("fx", "fy", "cx", "cy", "k1", "k2"), (true.fx, true.fy, true.cx, true.cy, *true.dist[:2])):
        p = rep["parameters"][name]
        assert abs(p["value"] - want) < CALIB_STD_FACTOR * p["std"], (name, p, want)
    # what the terminal shows
    assert "RMS reprojection error" in r.output and "fx =" in r.output and "+-" in r.output
    # the heat map is a PNG of the image's width with a title bar
    png = cv2.imread(str(tmp_path / "cam_coverage.png"))
    assert png is not None and png.shape[1] == 800 and png.shape[0] > 600


def test_ros_and_opencv_files_read_back_to_the_same_camera(radtan_set, tmp_path):
    r = run(
        "calibrate",
        radtan_set / "images",
        *BOARD_ARGS,
        "--out",
        tmp_path / "ros.yaml",
        "--format",
        "ros",
        "--no-heatmap",
        "-q",
        "--report",
        tmp_path / "rep.yaml",
    )
    assert r.exit_code == 0, r.output
    assert "distortion_model: plumb_bob" in (tmp_path / "ros.yaml").read_text()
    assert not (tmp_path / "ros_coverage.png").exists()
    rep = yaml.safe_load((tmp_path / "rep.yaml").read_text())
    cam = load_camera(tmp_path / "ros.yaml")
    np.testing.assert_array_equal(cam.K, rep["K"])
    np.testing.assert_array_equal(cam.dist, rep["dist"])
    r = run("calibrate", radtan_set / "images", *BOARD_ARGS, "--out", tmp_path / "cv.yaml", "--no-heatmap", "-q")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "cv.yaml").read_text().startswith("%YAML:1.0")
    cv = load_camera(tmp_path / "cv.yaml")
    np.testing.assert_array_equal(cv.K, cam.K)
    np.testing.assert_array_equal(cv.dist, cam.dist)


def test_unusable_images_are_listed_not_fatal(radtan_set, tmp_path):
    imgs = tmp_path / "imgs"
    shutil.copytree(radtan_set / "images", imgs)
    (imgs / "broken.png").write_text("this is not a PNG")
    first = cv2.imread(str(imgs / "view_000.png"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(imgs / "small.png"), cv2.resize(first, (400, 300)))
    cv2.imwrite(str(imgs / "blank.png"), np.full_like(first, 110))
    r = run(
        "calibrate",
        imgs,
        tmp_path / "gone.png",
        *BOARD_ARGS,
        "--out",
        tmp_path / "cam.yaml",
        "--report",
        tmp_path / "rep.yaml",
        "--no-heatmap",
    )
    assert r.exit_code == 0, r.output
    status = {e["path"].split("/")[-1]: e for e in yaml.safe_load((tmp_path / "rep.yaml").read_text())["images"]}
    assert status["broken.png"]["status"] == "unreadable" and "decode" in status["broken.png"]["reason"]
    assert status["gone.png"]["status"] == "unreadable" and "no such file" in status["gone.png"]["reason"]
    assert status["small.png"]["status"] == "wrong_size" and "400x300" in status["small.png"]["reason"]
    assert status["blank.png"]["status"] == "not_found" and "9x6" in status["blank.png"]["reason"]
    for name in ("broken.png", "gone.png", "small.png", "blank.png"):
        assert name in r.output
    assert load_camera(tmp_path / "cam.yaml").size == (800, 600)


def test_too_few_views_is_a_clear_error(radtan_set, tmp_path):
    images = sorted((radtan_set / "images").glob("*.png"))[:2]
    out = tmp_path / "cam.yaml"
    r = run("calibrate", *images, *BOARD_ARGS, "--out", out)
    assert r.exit_code == 1
    assert "only 2 usable views of 2 images; at least 3 are needed" in r.output
    assert "Traceback" not in r.output and not out.exists()
    # a board larger than the printed one: nothing found, and the message says so per image (a smaller
    # one may be found inside the printed board, which is a valid, if smaller, board)
    r = run("calibrate", *images, "--cols", "10", "--rows", "7", "--square", "0.03", "--out", out)
    assert r.exit_code == 1 and "only 0 usable views" in r.output and "no 10x7 inner-corner" in r.output


@pytest.mark.parametrize(
    "args, message",
    [
        (["--format", "kalibr", "--coeffs", "5"], "Kalibr's radtan model has 4 coefficients"),
        (["--model", "fisheye", "--coeffs", "5"], "--coeffs applies to --model radtan"),
        (["--marker", "0.02"], "apply to --board charuco only"),
        (["--board", "charuco", "--marker", "0.05"], "smaller than the square"),
        (["--board", "charuco"], "needs the side of its markers"),
    ],
)
def test_option_mistakes_are_usage_errors(tmp_path, args, message):
    r = run("calibrate", tmp_path, *BOARD_ARGS, "--out", tmp_path / "c.yaml", *args)
    assert r.exit_code == 2 and message in r.output, r.output


def test_cols_rows_count_inner_corners(tmp_path):
    r = run("calibrate", tmp_path, "--cols", "2", "--rows", "6", "--square", "0.03", "--out", tmp_path / "c.yaml")
    assert r.exit_code == 2 and "inner corners" in r.output


def test_fisheye_model_end_to_end_and_kalibr_output(fisheye_set, tmp_path):
    true = load_camera(fisheye_set / "camera_true.yaml")
    out = tmp_path / "fe.yaml"
    r = run(
        "calibrate",
        fisheye_set / "images",
        *BOARD_ARGS,
        "--model",
        "fisheye",
        "--format",
        "kalibr",
        "--out",
        out,
        "--report",
        tmp_path / "rep.yaml",
        "--no-heatmap",
    )
    assert r.exit_code == 0, r.output
    cam = load_camera(out)
    assert cam.model == "fisheye" and "equidistant" in out.read_text()
    assert_close_to_truth(cam, true)
    rep = yaml.safe_load((tmp_path / "rep.yaml").read_text())
    assert rep["rms_px"] < CALIB_RMS_PX and rep["views_used"] >= 10
    for name, want in zip(("fx", "fy", "cx", "cy", "k1"), (true.fx, true.fy, true.cx, true.cy, true.dist[0])):
        p = rep["parameters"][name]
        assert abs(p["value"] - want) < CALIB_STD_FACTOR * p["std"], (name, p, want)


def test_charuco_board_end_to_end():
    # markers of 0.6 square: larger ones crowd the corners (corner RMS 0.15 px at 0.75 against 0.05 px)
    board = Board("charuco", 9, 6, 0.03, marker=0.018, dictionary="DICT_5X5_100")
    cam = preset_camera("radtan")
    views = simulate_board_views(cam, board, 14, seed=23, **PRESET_POSES["radtan"])
    dets = [(f"v{k}", detect_board(v.image, board)) for k, v in enumerate(views)]
    # partial views are the point of ChArUco: corners come with their ids
    for (_, d), v in zip(dets, views):
        if d.ok:
            assert np.sqrt(np.mean(np.sum((d.uv_px - v.uv_px[d.corner_ids]) ** 2, axis=1))) < 1.0
    rep = calibrate_detections(dets, board, cam.size)
    assert len(rep.used) >= 10
    assert_close_to_truth(rep.camera, cam)
    assert rep.rms_px < CALIB_RMS_PX
    truth = np.array([cam.fx, cam.fy, cam.cx, cam.cy, cam.dist[0]])
    assert np.all(np.abs(rep.fit.params[:5] - truth) < CALIB_STD_FACTOR * rep.fit.std[:5])
