"""The board renderer (markercl.sim.checkerboard): exact geometry, anti-aliasing, poses in view."""

import numpy as np
import pytest

from markercl.calibration.boards import Board
from markercl.calibration.detect import detect_board
from markercl.camera import Camera
from markercl.sim import checkerboard as sim
from tests.tolerances import BOX_FILTER_EXACT, CALIB_CORNER_RMS_PX

BOARD = Board("checkerboard", 9, 6, 0.03)


def _stripes_exact(x, w, p):
    """Mean of the 'floor(x/p) even' indicator over [x - w/2, x + w/2], by summing stripe overlaps."""
    a, b = x - w / 2, x + w / 2
    total = 0.0
    for k in range(int(np.floor(a / (2 * p))) - 1, int(np.floor(b / (2 * p))) + 2):
        lo, hi = 2 * k * p, (2 * k + 1) * p
        total += max(0.0, min(b, hi) - max(a, lo))
    return total / w


def test_box_filter_of_stripes_is_exact():
    rng = np.random.default_rng(1)
    p = 0.03
    x = rng.uniform(-0.2, 0.3, 500)
    w = rng.uniform(1e-4, 0.2, 500)
    got = sim._box_mean_stripes(x, w, p)
    want = np.array([_stripes_exact(a, b, p) for a, b in zip(x, w)])
    np.testing.assert_allclose(got, want, atol=BOX_FILTER_EXACT)
    # zero width: the indicator itself
    np.testing.assert_array_equal(sim._box_mean_stripes(np.array([0.01, 0.04, -0.01]), np.zeros(3), p), [1, 0, 0])


def test_box_filter_of_interval_is_exact():
    x = np.array([0.0, 0.5, 1.0, 1.2, -0.3])
    w = np.array([0.4, 0.4, 0.4, 0.2, 1.0])
    # overlap of [x - w/2, x + w/2] with [0, 1], divided by w
    want = np.array([0.5, 1.0, 0.5, 0.0, 0.2 / 1.0])
    np.testing.assert_allclose(sim._box_mean_interval(x, w, 0.0, 1.0), want, atol=BOX_FILTER_EXACT)


def test_fronto_parallel_board_has_the_expected_grey_levels():
    """A board facing the camera: squares black/white where the geometry says, background outside."""
    cam = Camera(K=[[400.0, 0, 159.5], [0, 400.0, 119.5], [0, 0, 1]], dist=[0, 0, 0, 0, 0], width=320, height=240)
    board = Board("checkerboard", 3, 3, 0.02)
    # board centre on the axis, 1 m away: a square is 8 px; the origin corner at the centre minus one square
    t_cb = np.array([-0.02, -0.02, 1.0])
    img = sim.BoardRenderer(cam, 2).render(board, np.eye(3), t_cb)
    # centre of the top-left square (-1, -1) is black; of square (0, -1) white
    uv = cam.pixels_from_rays(np.array([[-0.01, -0.01, 0], [0.01, -0.01, 0]]) + t_cb)
    assert img[int(round(uv[0, 1])), int(round(uv[0, 0]))] == round(sim.BLACK)
    assert img[int(round(uv[1, 1])), int(round(uv[1, 0]))] == round(sim.WHITE)
    assert img[2, 2] == round(sim.BACKGROUND)
    # the symmetric board on the optical axis renders symmetric (the pixel-centre convention is right)
    sub = img.astype(float)
    assert np.max(np.abs(sub - sub[::-1, ::-1])) <= 1.0


def test_same_seed_same_images_and_truth_matches_projection():
    cam = sim.preset_camera("radtan", 320, 240)
    r = sim.BoardRenderer(cam, 1)
    a = sim.simulate_board_views(cam, Board("checkerboard", 5, 4, 0.03), 2, seed=4, renderer=r)
    b = sim.simulate_board_views(cam, Board("checkerboard", 5, 4, 0.03), 2, seed=4, renderer=r)
    for va, vb in zip(a, b):
        np.testing.assert_array_equal(va.image, vb.image)
        X_c = Board("checkerboard", 5, 4, 0.03).object_points @ va.R_cb.T + va.t_cb
        np.testing.assert_allclose(va.uv_px, cam.pixels_from_rays(X_c), atol=1e-12)


@pytest.mark.parametrize("model", ["radtan", "fisheye"])
def test_random_poses_keep_the_whole_board_in_view(model):
    cam = sim.preset_camera(model)
    rng = np.random.default_rng(7)
    poses = sim.random_board_poses(cam, BOARD, 12, rng, **sim.PRESET_POSES[model])
    r = sim.BoardRenderer(cam, 1)
    w, h = cam.size
    cells = set()
    for R_cb, t_cb in poses:
        np.testing.assert_allclose(R_cb @ R_cb.T, np.eye(3), atol=1e-12)
        out = r.board_outline_px(BOARD, R_cb, t_cb)
        assert np.all(np.isfinite(out))
        assert out[:, 0].min() >= -0.5 and out[:, 0].max() <= w - 0.5
        assert out[:, 1].min() >= -0.5 and out[:, 1].max() <= h - 0.5
        c = cam.pixels_from_rays(R_cb @ BOARD.object_points.mean(axis=0) + t_cb)
        cells.add((int(c[0] * 3 // w), int(c[1] * 3 // h)))
    assert len(cells) >= 7, f"the board centres should spread over the 3x3 grid, got {sorted(cells)}"


@pytest.mark.parametrize("model", ["radtan", "fisheye"])
def test_detected_corners_match_the_rendered_truth(model):
    """Rendering is exact in the distortion: the refined corners land on the true projections.

    This is the renderer's and the detector's joint accuracy; a renderer that
    approximated the distortion (or shifted pixel centres) would be off by
    pixels at k1 = -0.3.
    """
    cam = sim.preset_camera(model, 800, 600)
    views = sim.simulate_board_views(cam, BOARD, 6, seed=2, blur_px=0.7, noise=0.0, **sim.PRESET_POSES[model])
    errs = []
    for v in views:
        det = detect_board(v.image, BOARD)
        if not det.ok:
            continue
        # the detector may number the grid from another corner of the (symmetric) board: match by position
        d = np.linalg.norm(det.uv_px[:, None, :] - v.uv_px[None, :, :], axis=-1)
        errs.append(d.min(axis=1))
    assert len(errs) >= 3
    e = np.concatenate(errs)
    assert np.sqrt(np.mean(e**2)) < CALIB_CORNER_RMS_PX
    assert e.max() < 5 * CALIB_CORNER_RMS_PX


def test_renderer_needs_image_size_and_noise_needs_rng():
    cam = Camera(K=[[400.0, 0, 160], [0, 400, 120], [0, 0, 1]], dist=[])
    with pytest.raises(ValueError, match="image size"):
        sim.BoardRenderer(cam)
    cam = sim.preset_camera("radtan", 160, 120)
    with pytest.raises(ValueError, match="rng"):
        sim.BoardRenderer(cam, 1).render(BOARD, np.eye(3), [0, 0, 1.0], noise=1.0)
