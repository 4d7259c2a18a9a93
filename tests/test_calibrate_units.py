"""Calibration building blocks: boards, corner validation, Jacobians and uncertainties, outliers, images."""

import cv2
import numpy as np
import pytest

from markercl.calibration import Board, calibrate_detections
from markercl.calibration.boards import aruco_dictionary_names
from markercl.calibration.detect import BoardDetection, corner_spacing_px, detect_board, validate_corners
from markercl.calibration.fit import _project, fit_camera, projection_std_px
from markercl.calibration.images import collect_images, read_gray
from markercl.calibration.report import compute_coverage, find_outliers
from markercl.camera import Camera
from markercl.sim.checkerboard import BoardRenderer, preset_camera, random_board_poses
from tests.tolerances import (
    CALIB_NOISE_FREE_PX,
    CALIB_NOISE_FREE_REL,
    CALIB_STD_FACTOR,
    CALIB_STD_MATCH_REL,
    JACOBIAN_REL,
)

BOARD = Board("checkerboard", 9, 6, 0.03)


# ------------------------------------------------------------------ boards
def test_board_corners_follow_opencv_order_and_counts():
    assert BOARD.pattern_size == (9, 6) and BOARD.squares == (10, 7) and BOARD.n_corners == 54
    P = BOARD.object_points
    np.testing.assert_allclose(P[0], [0, 0, 0])
    np.testing.assert_allclose(P[1], [0.03, 0, 0])  # along a row first
    np.testing.assert_allclose(P[9], [0, 0.03, 0])  # then the next row
    np.testing.assert_allclose(P[-1], [8 * 0.03, 5 * 0.03, 0])


@pytest.mark.skipif("DICT_5X5_100" not in aruco_dictionary_names(), reason="no cv2.aruco")
def test_charuco_board_matches_opencv_corner_ids():
    b = Board("charuco", 6, 4, 0.04, marker=0.03)
    cvb = b.cv_charuco_board()
    assert tuple(cvb.getChessboardSize()) == (7, 5)
    np.testing.assert_allclose(b.object_points + [0.04, 0.04, 0], cvb.getChessboardCorners(), atol=1e-7)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kind="checkerboard", cols=2, rows=6), "inner corners"),
        (dict(kind="checkerboard", cols=9.5, rows=6), "integer"),
        (dict(kind="checkerboard", cols=9, rows=6, square=-1), "positive"),
        (dict(kind="checkerboard", cols=9, rows=6, marker=0.01), "ChArUco"),
        (dict(kind="charuco", cols=9, rows=6, square=0.03, marker=0.04), "smaller"),
        (dict(kind="charuco", cols=9, rows=6, marker=0.01, dictionary="DICT_NOPE"), "dictionary"),
        (dict(kind="charuco", cols=19, rows=14, marker=0.01, dictionary="DICT_4X4_50"), "needs 150 markers"),
        (dict(kind="charuco", cols=9, rows=6), "needs the side of its markers"),
        (dict(kind="hexagons"), "unknown board"),
    ],
)
def test_board_rejects_impossible_boards(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Board(**kwargs)


# ------------------------------------------------------- corner validation
@pytest.fixture(scope="module")
def one_view():
    cam = preset_camera("radtan", 640, 480)
    rng = np.random.default_rng(3)
    ((R, t),) = random_board_poses(cam, BOARD, 1, rng)
    img = BoardRenderer(cam, 2).render(BOARD, R, t, blur_px=0.7)
    uv = cam.pixels_from_rays(BOARD.object_points @ R.T + t)
    return img, uv


def test_validation_keeps_true_corners_and_drops_edge_points_and_duplicates(one_view):
    img, uv = one_view
    ids = np.arange(BOARD.n_corners)
    assert np.all(validate_corners(img, uv, ids, BOARD.cols))
    bad = uv.copy()
    # corner 20 slid 40% of a square along the edge towards corner 21; corner 30 on top of corner 31
    bad[20] = uv[20] + 0.4 * (uv[21] - uv[20])
    bad[30] = uv[31] + 0.05
    keep = validate_corners(img, bad, ids, BOARD.cols)
    assert not keep[20] and not keep[30] and not keep[31]
    assert keep.sum() == BOARD.n_corners - 3


def test_corner_spacing_uses_grid_distance(one_view):
    _, uv = one_view
    full = corner_spacing_px(uv, np.arange(54), 9)
    # with every other corner missing, the spacing estimate stays the same (not doubled)
    sub = np.arange(0, 54, 2)
    part = corner_spacing_px(uv[sub], sub, 9)
    assert np.all(part < 1.6 * full[sub])


# ------------------------------------------------- Jacobians, uncertainties
@pytest.mark.parametrize("model", ["radtan", "fisheye"])
def test_projection_jacobian_columns_match_finite_differences(model):
    """The intrinsic and pose columns we take from OpenCV's Jacobians are what we think they are."""
    cam = preset_camera(model)
    rng = np.random.default_rng(5)
    obj = np.column_stack([rng.uniform(0, 0.2, 10), rng.uniform(0, 0.15, 10), np.zeros(10)])
    rvec, tvec = np.array([0.2, -0.3, 0.1]), np.array([-0.1, -0.05, 0.6])
    _, J_int, J_pose = _project(cam, obj, rvec, tvec)

    def proj(K, dist, rv, tv):
        return _project(Camera(K=K, dist=dist, model=model), obj, rv, tv)[0].ravel()

    K, d = cam.K.copy(), cam.dist.copy()
    cols = []
    for idx in [(0, 0), (1, 1), (0, 2), (1, 2)]:
        h = 1e-4 * abs(K[idx])
        Kp, Km = K.copy(), K.copy()
        Kp[idx] += h
        Km[idx] -= h
        cols.append((proj(Kp, d, rvec, tvec) - proj(Km, d, rvec, tvec)) / (2 * h))
    for i in range(len(d)):
        h = 1e-6
        dp, dm = d.copy(), d.copy()
        dp[i] += h
        dm[i] -= h
        cols.append((proj(K, dp, rvec, tvec) - proj(K, dm, rvec, tvec)) / (2 * h))
    num_int = np.stack(cols, axis=1)
    np.testing.assert_allclose(J_int, num_int, rtol=JACOBIAN_REL, atol=JACOBIAN_REL * np.abs(num_int).max())
    cols = []
    for vec in (0, 1):
        for i in range(3):
            h = 1e-6
            a = [rvec.copy(), tvec.copy()]
            b = [rvec.copy(), tvec.copy()]
            a[vec][i] += h
            b[vec][i] -= h
            cols.append((proj(K, d, *a) - proj(K, d, *b)) / (2 * h))
    num_pose = np.stack(cols, axis=1)
    np.testing.assert_allclose(J_pose, num_pose, rtol=JACOBIAN_REL, atol=JACOBIAN_REL * np.abs(num_pose).max())


def _synthetic_views(cam, n_views, sigma_px, seed):
    """Exact projections of the board at random poses plus Gaussian pixel noise (no rendering)."""
    rng = np.random.default_rng(seed)
    poses = random_board_poses(cam, BOARD, n_views, rng)
    objs, uvs = [], []
    for R, t in poses:
        uv = cam.pixels_from_rays(BOARD.object_points @ R.T + t)
        objs.append(BOARD.object_points)
        uvs.append(uv + rng.normal(0, sigma_px, uv.shape))
    return objs, uvs


def test_standard_deviations_reproduce_opencv_for_the_pinhole_model():
    cam = preset_camera("radtan")
    objs, uvs = _synthetic_views(cam, 12, 0.05, seed=8)
    fit = fit_camera(objs, uvs, cam.size)
    out = cv2.calibrateCameraExtended(
        [o.astype(np.float32) for o in objs],
        [u.astype(np.float32) for u in uvs],
        cam.size,
        None,
        None,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12),
    )
    std_cv = np.asarray(out[5]).ravel()[:9]
    np.testing.assert_allclose(fit.std, std_cv, rtol=CALIB_STD_MATCH_REL)


@pytest.mark.parametrize("model", ["radtan", "fisheye"])
def test_noise_free_views_give_the_camera_back_and_noisy_ones_within_their_std(model):
    cam = preset_camera(model)
    objs, uvs = _synthetic_views(cam, 12, 0.0, seed=9)
    fit = fit_camera(objs, uvs, cam.size, model=model)
    assert fit.rms_px < CALIB_NOISE_FREE_PX
    np.testing.assert_allclose(fit.camera.K, cam.K, rtol=CALIB_NOISE_FREE_REL)
    objs, uvs = _synthetic_views(cam, 12, 0.1, seed=10)
    fit = fit_camera(objs, uvs, cam.size, model=model)
    truth = np.concatenate([[cam.fx, cam.fy, cam.cx, cam.cy], cam.dist[: len(fit.params) - 4]])
    z = (fit.params - truth) / fit.std
    assert np.all(np.abs(z) < CALIB_STD_FACTOR), dict(zip(fit.param_names, np.round(z, 2)))
    # the residual noise estimate recovers the injected 0.1 px per coordinate
    assert 0.08 < fit.sigma_px < 0.12
    # propagated uncertainty at the image centre is smaller than at the border
    centre = fit.camera.rays_from_pixels(np.array([[cam.cx, cam.cy]]))
    corner = fit.camera.rays_from_pixels(np.array([[0.0, 0.0]]))
    assert projection_std_px(fit, centre)[0] < projection_std_px(fit, corner)[0]


# ----------------------------------------------------- outliers, rejection
def _detections(objs_uvs):
    return [(f"view_{k:02d}.png", BoardDetection("ok", uv, np.arange(len(uv)), "sb")) for k, uv in enumerate(objs_uvs)]


def test_an_inconsistent_view_is_named_as_outlier_and_can_be_dropped():
    cam = preset_camera("radtan")
    _, uvs = _synthetic_views(cam, 12, 0.05, seed=11)
    # view 4 seen through another lens (k1 = -0.24 instead of -0.30): consistent in itself, inconsistent
    # with the rest (a focal length change alone would not do: a board's distance absorbs it)
    other = Camera(K=cam.K, dist=[-0.24, 0.09, 0.0008, -0.0005, 0.0], width=cam.width, height=cam.height)
    rng = np.random.default_rng(12)
    R, t = random_board_poses(other, BOARD, 1, rng)[0]
    uvs[4] = other.pixels_from_rays(BOARD.object_points @ R.T + t) + rng.normal(0, 0.05, (54, 2))
    rep = calibrate_detections(_detections(uvs), BOARD, cam.size)
    assert [r.name for r in rep.outliers] == ["view_04.png"]
    assert any("view_04.png" in w and "outlier" in w for w in rep.warnings)
    dropped = calibrate_detections(_detections(uvs), BOARD, cam.size, drop_outliers=True)
    assert [r.name for r in dropped.images if r.status == "dropped_outlier"] == ["view_04.png"]
    # without it the error is back at the injected noise (0.05 px per coordinate: 0.071 px RMS)
    noise_rms = 0.05 * np.sqrt(2)
    assert rep.rms_px > 1.3 * noise_rms and dropped.rms_px < 1.1 * noise_rms
    assert abs(dropped.camera.fx / cam.fx - 1) < abs(rep.camera.fx / cam.fx - 1)


def test_single_wrong_corners_are_rejected_and_only_those():
    cam = preset_camera("radtan")
    _, uvs = _synthetic_views(cam, 10, 0.05, seed=13)
    uvs[2][17] += [4.0, -3.0]
    uvs[7][40] += [0.0, 6.0]
    uvs[7][41] += [2.5, 0.0]
    rep = calibrate_detections(_detections(uvs), BOARD, cam.size)
    rejected = {r.name: sorted(r.rejected_ids.tolist()) for r in rep.images if len(r.rejected_ids)}
    assert rejected == {"view_02.png": [17], "view_07.png": [40, 41]}
    assert rep.rms_px < 0.1
    kept = calibrate_detections(_detections(uvs), BOARD, cam.size, reject_corners=False)
    assert not any(len(r.rejected_ids) for r in kept.images) and kept.rms_px > 2 * rep.rms_px


def test_outlier_rule():
    e = np.array([0.10, 0.11, 0.09, 0.12, 0.10, 0.35])
    np.testing.assert_array_equal(find_outliers(e), [0, 0, 0, 0, 0, 1])
    assert not np.any(find_outliers(np.array([0.10, 0.11, 0.13, 0.09, 0.12])))
    assert not np.any(find_outliers(np.array([0.1, 5.0])))  # too few to tell


def test_coverage_counts_cells_and_border():
    uv = [np.array([[0.0, 0.0], [799.0, 599.0], [400.0, 300.0]])]
    cov = compute_coverage(uv, (800, 600), grid_cols=8)
    assert cov.counts.shape == (6, 8) and cov.counts.sum() == 3
    assert cov.counts[0, 0] == 1 and cov.counts[-1, -1] == 1 and cov.counts[3, 4] == 1
    assert cov.fraction == pytest.approx(3 / 48)
    assert cov.border_fraction == pytest.approx(2 / 24)
    assert cov.radial_reach == pytest.approx(np.hypot(399.5, 299.5) / 500.0)


# ---------------------------------------------------------------- images
def test_images_are_collected_and_bad_ones_explained(tmp_path):
    good = np.full((40, 60), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "b.png"), good)
    cv2.imwrite(str(tmp_path / "a.png"), cv2.cvtColor(good, cv2.COLOR_GRAY2BGR))
    cv2.imwrite(str(tmp_path / "deep.png"), (good.astype(np.uint16) * 200))
    (tmp_path / "text.png").write_text("not an image")
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "notes.txt").write_text("ignored: not an image extension")
    (tmp_path / "sub").mkdir()
    paths, problems = collect_images([tmp_path, tmp_path / "missing.png", str(tmp_path / "*.bmp"), tmp_path / "sub"])
    assert [p.name for p in paths] == ["a.png", "b.png", "deep.png", "empty.jpg", "text.png"]
    why = dict(problems)
    assert set(why) == {str(tmp_path / "missing.png"), str(tmp_path / "*.bmp"), str(tmp_path / "sub")}
    assert why[str(tmp_path / "missing.png")] == "no such file or folder"
    assert why[str(tmp_path / "*.bmp")] == "pattern matches no files"
    assert "no image files" in why[str(tmp_path / "sub")]
    gray, why = read_gray(tmp_path / "a.png")
    assert gray.shape == (40, 60) and gray.dtype == np.uint8 and why == ""
    deep, _ = read_gray(tmp_path / "deep.png")
    assert deep.dtype == np.uint8 and deep.max() == 255
    assert read_gray(tmp_path / "text.png") == (None, "not an image OpenCV can decode")
    assert read_gray(tmp_path / "empty.jpg") == (None, "empty file")


def test_each_detector_finds_the_board_and_a_missing_board_is_a_status(one_view):
    img, uv = one_view
    for detector in ("sb", "classic", "auto"):
        det = detect_board(img, BOARD, detector)
        assert det.ok and det.method == ("classic" if detector == "classic" else "sb")
        assert np.max(np.linalg.norm(det.uv_px[:, None] - uv[None], axis=-1).min(axis=1)) < 0.2
    blank = np.full_like(img, 110)
    det = detect_board(blank, BOARD)
    assert det.status == "not_found" and "9x6" in det.reason and len(det.uv_px) == 0
    charuco = Board("charuco", 9, 6, 0.03, marker=0.018)
    det = detect_board(img, charuco)  # a checkerboard has no markers
    assert det.status == "not_found" and "no DICT_5X5_100 markers" in det.reason
    with pytest.raises(ValueError, match="detector"):
        detect_board(img, BOARD, "magic")
