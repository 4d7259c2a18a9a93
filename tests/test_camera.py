"""Camera model: projection against OpenCV, exact undistortion, Jacobians."""

import cv2
import numpy as np
import pytest

from markercl.camera import Camera
from tests.tolerances import JACOBIAN_REL, ROUNDTRIP_PX


def full_image_grid(w, h, n=81):
    u, v = np.meshgrid(np.linspace(-0.5, w - 0.5, n), np.linspace(-0.5, h - 0.5, n))
    return np.stack([u.ravel(), v.ravel()], axis=1)


STRONG = [
    # k1 = -0.45 alone: the focal length keeps the corners inside the invertible radius
    Camera(K=[[1800.0, 0, 799.5], [0, 1800.0, 599.5], [0, 0, 1]], dist=[-0.45, 0, 0, 0, 0], width=1600, height=1200),
    # k1 = -0.45 with k2, tangential terms and a wide field of view
    Camera(
        K=[[1000.0, 0, 801.3], [0, 1002.0, 597.1], [0, 0, 1]],
        dist=[-0.45, 0.2, 0.001, -0.001, 0.0],
        width=1600,
        height=1200,
    ),
    # the rational model
    Camera(
        K=[[700.0, 0, 640], [0, 700, 360], [0, 0, 1]],
        dist=[-0.45, 0.1, 0.0005, 0.0002, 0.01, 0.02, 0.01, 0.002],
        width=1280,
        height=720,
    ),
]


@pytest.mark.parametrize("cam", STRONG, ids=["k1only", "k1k2pt", "rational"])
def test_round_trip_pixel_ray_pixel_whole_image_strong_distortion(cam):
    uv = full_image_grid(cam.width, cam.height)
    rays = cam.rays_from_pixels(uv)
    assert np.all(np.isfinite(rays)), "every pixel of these images is invertible"
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-14)
    back = cam.pixels_from_rays(rays)
    assert np.max(np.linalg.norm(back - uv, axis=1)) < ROUNDTRIP_PX


def test_opencv_default_undistortion_is_not_good_enough():
    """The reason for the criteria and the Newton steps: cv2's default is off by pixels."""
    cam = STRONG[1]
    uv = full_image_grid(cam.width, cam.height, 21)
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist).reshape(-1, 2)
    back = cam.pixels_from_rays(np.c_[xy, np.ones(len(xy))])
    assert np.nanmax(np.linalg.norm(back - uv, axis=1)) > 1.0


def test_fisheye_round_trip_and_wide_angles():
    cam = Camera(
        K=[[450.0, 0, 639.5], [0, 450, 479.5], [0, 0, 1]],
        dist=[0.05, -0.02, 0.004, -0.0008],
        model="fisheye",
        width=1280,
        height=960,
    )
    uv = full_image_grid(1280, 960)
    rays = cam.rays_from_pixels(uv)
    assert np.all(np.isfinite(rays))
    assert np.max(np.linalg.norm(cam.pixels_from_rays(rays) - uv, axis=1)) < ROUNDTRIP_PX
    # this lens sees beyond 90 degrees off axis at the corners: rays with z < 0
    assert rays[:, 2].min() < 0


def test_projection_matches_opencv(rng):
    X = rng.normal(size=(200, 3))
    X[:, 2] = np.abs(X[:, 2]) + 1.0
    for cam in STRONG:
        ours = cam.pixels_from_rays(X)
        ok = np.isfinite(ours[:, 0])
        cv, _ = cv2.projectPoints(X[ok], np.zeros(3), np.zeros(3), cam.K, cam.dist)
        np.testing.assert_allclose(ours[ok], cv.reshape(-1, 2), atol=1e-9)
    fe = Camera(K=[[400.0, 0, 320], [0, 400, 240], [0, 0, 1]], dist=[0.05, -0.01, 0.002, -0.0005], model="fisheye")
    cv, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), fe.K, fe.dist)
    np.testing.assert_allclose(fe.pixels_from_rays(X), cv.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("model", ["radtan", "radtan5", "fisheye"])
def test_projection_jacobian_matches_finite_differences(rng, model):
    if model == "radtan":  # rational and thin-prism terms
        cam = Camera(
            K=[[900, 0.3, 640], [0, 910, 480], [0, 0, 1]],
            dist=[-0.3, 0.1, 0.001, 0.002, -0.02, 0.01, 0.002, 0.001, 0.001, 0.0005, 0.0003, 0.0001],
        )
    elif model == "radtan5":  # plain Brown-Conrady (the code skips the absent terms)
        cam = Camera(K=[[900, 0, 640], [0, 910, 480], [0, 0, 1]], dist=[-0.3, 0.1, 0.001, 0.002, -0.02])
    else:
        cam = Camera(K=[[400.0, 0, 320], [0, 400, 240], [0, 0, 1]], dist=[0.05, -0.01, 0.002, -0.0005], model="fisheye")
    X = rng.normal(size=(100, 3))
    X[:, 2] = np.abs(X[:, 2]) + 1.0
    X = X[np.isfinite(cam.pixels_from_rays(X)[:, 0])]
    assert len(X) > 50
    _, J = cam.pixels_from_rays(X, jacobian=True)
    h = 1e-6
    Jn = np.stack(
        [(cam.pixels_from_rays(X + h * e) - cam.pixels_from_rays(X - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    np.testing.assert_allclose(J, Jn, rtol=JACOBIAN_REL, atol=1e-3 * JACOBIAN_REL * np.abs(J).max())


def test_invalid_inputs_give_nan_not_wrong_rays():
    cam = Camera(K=[[500.0, 0, 320], [0, 500, 240], [0, 0, 1]], dist=[-0.45, 0, 0, 0, 0], width=640, height=480)
    # the corner at r_d = 0.8 is beyond the fold-back of r (1 - 0.45 r^2) (max 0.574): no ray projects there
    rays = cam.rays_from_pixels([[-0.5, -0.5], [320, 240], [np.nan, 3.0]])
    assert np.all(np.isnan(rays[0])) and np.all(np.isfinite(rays[1])) and np.all(np.isnan(rays[2]))
    # behind the camera
    assert np.all(np.isnan(cam.pixels_from_rays([[0.0, 0.0, -1.0]])))
    assert cam.max_radius == pytest.approx(np.sqrt(1 / (3 * 0.45)), abs=1e-3)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(K=[[0, 0, 1], [0, 1, 1], [0, 0, 1]], dist=[]), "intrinsic"),
        (dict(K=np.eye(3), dist=[0.1, 0.2, 0.3]), "4, 5, 8"),
        (dict(K=np.eye(3), dist=[0.1], model="fisheye"), "4 distortion"),
        (dict(K=np.eye(3), dist=[], model="kb8"), "unknown camera model"),
        (dict(K=np.eye(3), dist=[np.nan, 0, 0, 0]), "finite"),
    ],
)
def test_bad_parameters_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Camera(**kwargs)


def test_fov_of_a_paper_like_camera():
    # C905-like: 1600x1200, about 75 degrees diagonal
    f = 1000.0 / np.tan(np.radians(37.5))
    cam = Camera(K=[[f, 0, 799.5], [0, f, 599.5], [0, 0, 1]], dist=[], width=1600, height=1200)
    assert np.degrees(cam.diagonal_fov()) == pytest.approx(75.0, abs=0.1)


def test_strong_pincushion_far_off_axis_is_inverted_where_opencv_diverges():
    """A wide lens with k1 = 0.34: OpenCV's fixed-point undistortion diverges beyond about 55 degrees,
    inside the image; the inverse of the radial part then starts Newton (found by tests/test_properties.py)."""
    cam = Camera(
        K=[[380.0, 0, 799.5], [0, 380.0, 599.5], [0, 0, 1]],
        dist=[0.3425, -0.0099, 0.0004, 0.001, -0.0138],
        width=1600,
        height=1200,
    )
    th = np.radians(np.arange(40.0, 58.5, 1.0))  # towards the image corner, out to 58 degrees
    rays = np.stack([np.sin(th) * np.cos(0.64), np.sin(th) * np.sin(0.64), np.cos(th)], axis=1)
    uv = cam.pixels_from_rays(rays)
    assert np.all((uv > 0) & (uv < [1599, 1199])), "every pixel inside the image"
    from markercl.camera import _cv_undistort

    first = _cv_undistort(uv.reshape(-1, 1, 2), cam.K, cam.dist).reshape(-1, 2)
    assert np.max(np.linalg.norm(first - rays[:, :2] / rays[:, 2:], axis=1)) > 0.1
    np.testing.assert_allclose(cam.rays_from_pixels(uv), rays, rtol=0, atol=1e-12)
    # the few-pixel path hands such pixels to the array path
    np.testing.assert_array_equal(cam.rays_from_few_pixels(uv[-2:]), cam.rays_from_pixels(uv[-2:]))


@pytest.mark.parametrize(
    "cam",
    [
        STRONG[1],
        STRONG[2],
        Camera(K=[[700.0, 0, 640], [0, 700, 360], [0, 0, 1]], dist=[0, 0, 0, 0, 0], width=1280, height=720),
        Camera(
            K=[[450.0, 0, 639.5], [0, 450, 479.5], [0, 0, 1]],
            dist=[0.05, -0.02, 0.004, -0.0008],
            model="fisheye",
            width=1280,
            height=960,
        ),
    ],
    ids=["k1k2pt", "rational", "pinhole", "fisheye"],
)
def test_rays_from_few_pixels_are_rays_from_pixels(cam, rng):
    """The Python-float undistortion for a frame's few LEDs: the same rays (radtan: to the last bit),
    NaN where rays_from_pixels gives NaN, any shape."""
    for k in range(200):
        uv = rng.uniform([-0.5, -0.5], [cam.width - 0.5, cam.height - 0.5], size=(1 + k % 4, 2))
        if k % 25 == 0:
            uv[0, 1] = np.nan
        ref, got = cam.rays_from_pixels(uv), cam.rays_from_few_pixels(uv)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
        if cam.model == "radtan":
            np.testing.assert_array_equal(got, ref)
        else:
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    grid = full_image_grid(cam.width, cam.height, 9).reshape(-1, 3, 2)
    np.testing.assert_allclose(cam.rays_from_few_pixels(grid), cam.rays_from_pixels(grid), rtol=0, atol=1e-15)
    assert cam.rays_from_few_pixels(np.zeros(2)).shape == (3,)


def test_a_pixel_beyond_the_fold_gives_nan_not_an_error():
    """A pixel past where the radial map folds: the inverse of the radial part lands on the fold, where
    the Jacobian is singular; the ray is NaN and the other pixels of the call keep theirs (found by
    tests/test_properties.py with MARKERCL_PROPERTY_EXAMPLES=600: np.linalg.solve raised)."""
    dist = [-0.25, 0, -6.1e-04, -6.9e-04, 0, -0.0625, 0.015625, 0, 0, 1e-12, 0, 1.7e-03]
    cam = Camera(K=[[300.0, 0, 300], [0, 304.6875, 400], [0, 0, 1]], dist=dist, width=1600, height=1200)
    rays = cam.rays_from_pixels([[799.5, 599.5], [300.0, 400.0], [310.0, 420.0]])
    assert np.all(np.isnan(rays[0])) and np.all(np.isfinite(rays[1:]))
    np.testing.assert_array_equal(cam.rays_from_few_pixels([[799.5, 599.5], [300.0, 400.0]]), rays[:2])


@pytest.mark.parametrize("deg", [89.0, 95.0, 110.0])
def test_fisheye_pixels_far_off_axis_near_the_fold_get_their_rays(deg):
    """Where the fisheye map flattens (its derivative vanishes at max_radius, here 124 degrees), a plain
    Newton step from ``theta = r_d`` overshot to 0 and back for ever: pixels of rays at 89-110 degrees
    got NaN for 4 % of random fisheye cameras (found by tests/test_properties.py). Bracketed, they are
    exact; the one-pixel path agrees."""
    f = 266.3431960005529
    cam = Camera(
        K=[[f, 0, 640.0], [0, f, 480.0], [0, 0, 1]],
        dist=[0.06534638459113518, 0.03009011709823957, -0.0033451294274968405, -0.0006388720036387832],
        model="fisheye",
        width=1280,
        height=960,
    )
    assert np.degrees(cam.max_radius) > deg + 10
    th = np.radians(deg)
    rays = np.array([[np.sin(th), 0.0, np.cos(th)], [0.0, -np.sin(th), np.cos(th)]])
    back = cam.rays_from_pixels(cam.pixels_from_rays(rays))
    np.testing.assert_allclose(back, rays, rtol=0, atol=1e-12)
    few = cam.rays_from_few_pixels(cam.pixels_from_rays(rays))
    np.testing.assert_allclose(few, rays, rtol=0, atol=1e-12)
