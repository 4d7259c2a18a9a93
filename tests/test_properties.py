"""Property tests (hypothesis) of the geometry and the camera model.

Hypothesis draws the inputs the seeded tests do not think of: angles a hair below 180 degrees,
quaternions of any sign and scale, poses far from the identity, lens coefficients of every
supported model. Each property is an identity that must hold to rounding (the tolerances are a
few hundred ulps of the quantities involved, ``tests/tolerances.py``), checked against an
independent reference where there is one (scipy's rotations, OpenCV's projection).

Reproducible by default: derandomised (the examples are a function of the test) and without an
example database, so CI runs the same examples every time; about a second per test.
``MARKERCL_PROPERTY_EXAMPLES=5000 pytest tests/test_properties.py`` explores further with fresh
random examples.
"""

import math
import os

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from markercl import geometry as g
from markercl.camera import Camera
from tests.tolerances import ROT_EXACT, ROUNDTRIP_PX

_EXPLORE = int(os.environ.get("MARKERCL_PROPERTY_EXAMPLES", "0"))
PROPERTY = settings(derandomize=not _EXPLORE, database=None, deadline=None, max_examples=_EXPLORE or 80)
CAMERA_PROPERTY = settings(PROPERTY, max_examples=_EXPLORE or 30)  # a radtan Camera takes ~30 ms to build

# ----------------------------------------------------------------- strategies
unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def directions(draw) -> np.ndarray:
    v = np.array([draw(unit), draw(unit), draw(unit)])
    assume(np.linalg.norm(v) > 0.1)
    return v / np.linalg.norm(v)


@st.composite
def angles(draw) -> float:
    """Angles in [0, pi]: uniform, tiny (Taylor branch of so3_exp), or a hair below pi."""
    kind = draw(st.sampled_from(["uniform", "tiny", "near_pi"]))
    if kind == "uniform":
        return draw(st.floats(0.0, math.pi))
    if kind == "tiny":
        return 10.0 ** -draw(st.floats(4.0, 15.0))
    return math.pi - 10.0 ** -draw(st.floats(1.0, 15.0))


@st.composite
def rotvecs(draw) -> np.ndarray:
    return draw(directions()) * draw(angles())


@st.composite
def quaternions(draw) -> np.ndarray:
    """Quaternions of any sign and norm (0.1 to 10)."""
    q = np.array([draw(unit) for _ in range(4)])
    assume(np.linalg.norm(q) > 0.1)
    return q * draw(st.floats(0.1, 10.0))


@st.composite
def poses(draw) -> tuple[np.ndarray, np.ndarray]:
    R = g.so3_exp(draw(rotvecs()))
    t = np.array([draw(st.floats(-100.0, 100.0)) for _ in range(3)])
    return R, t


def _same_rotation(A, B, atol=ROT_EXACT):
    np.testing.assert_allclose(A, B, rtol=0, atol=atol)


# ------------------------------------------------------------------ rotations
@PROPERTY
@given(rotvecs())
def test_exp_is_a_rotation_and_matches_scipy(w):
    R = g.so3_exp(w)
    _same_rotation(R @ R.T, np.eye(3))
    assert abs(np.linalg.det(R) - 1.0) < ROT_EXACT
    _same_rotation(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-13)
    # the axis is fixed and the angle is the norm
    np.testing.assert_allclose(R @ w, w, rtol=0, atol=ROT_EXACT)
    assert abs(g.rotation_angle(R) - np.linalg.norm(w)) < ROT_EXACT


@PROPERTY
@given(rotvecs())
def test_log_inverts_exp(w):
    R = g.so3_exp(w)
    angle = np.linalg.norm(w)
    v = g.so3_log(R)
    # exp(log(R)) = R for every rotation, at pi included
    _same_rotation(g.so3_exp(v), R)
    if angle < math.pi - 1e-6:
        # below pi the rotation vector is unique; relative accuracy for tiny angles
        np.testing.assert_allclose(v, w, rtol=1e-9, atol=ROT_EXACT)
    else:
        # at pi, w and -w are the same rotation; the log returns one of them
        assert min(np.linalg.norm(v - w), np.linalg.norm(v + w)) < 1e-7


@PROPERTY
@given(quaternions())
def test_quaternion_round_trip_and_sign(q):
    R = g.matrix_from_quat_xyzw(q)
    # any sign and any scale are the same rotation, and scipy agrees (scalar last)
    _same_rotation(g.matrix_from_quat_xyzw(-q), R)
    _same_rotation(g.matrix_from_quat_xyzw(3.7 * q), R)
    _same_rotation(Rotation.from_quat(q).as_matrix(), R)
    qb = g.quat_xyzw_from_matrix(R)
    assert abs(np.linalg.norm(qb) - 1.0) < 1e-15 * 4
    assert qb[3] >= 0.0
    qn = q / np.linalg.norm(q)
    if abs(qn[3]) > 1e-6:
        # the one with qw >= 0
        np.testing.assert_allclose(qb, qn * np.sign(qn[3]), rtol=0, atol=1e-12)
    else:
        # a rotation of (nearly) 180 degrees: qw ~ 0 and either sign of the vector part
        assert min(np.linalg.norm(qb - qn), np.linalg.norm(qb + qn)) < 1e-12
    _same_rotation(g.matrix_from_quat_xyzw(qb), R)


@PROPERTY
@given(directions(), st.floats(1.0, 15.0), st.booleans())
def test_quaternions_of_rotations_near_180_degrees(axis, k, exact_pi):
    """Shepperd's method near pi: qw -> 0, the axis is the vector part, the round trip holds."""
    angle = math.pi if exact_pi else math.pi - 10.0**-k
    R = g.rotation_about_axis(axis, angle)
    q = g.quat_xyzw_from_matrix(R)
    assert 0.0 <= q[3] <= math.cos(angle / 2) + 1e-15
    # the vector part is the axis times sin(angle / 2), of either sign at exactly pi
    v = axis * math.sin(angle / 2)
    assert min(np.linalg.norm(q[:3] - v), np.linalg.norm(q[:3] + v)) < 1e-12
    _same_rotation(g.matrix_from_quat_xyzw(q), R)
    assert abs(g.rotation_angle(R) - angle) < 1e-7  # the angle itself is ill-conditioned at pi


@PROPERTY
@given(rotvecs(), rotvecs())
def test_rotation_distance_is_the_angle_between(w, dw):
    R = g.so3_exp(w)
    R2 = g.so3_exp(dw) @ R
    d = g.rotation_distance(R2, R)
    assert abs(d - g.rotation_distance(R, R2)) < ROT_EXACT
    assume(np.linalg.norm(dw) < math.pi - 1e-6)
    assert abs(d - np.linalg.norm(dw)) < 1e-9


@PROPERTY
@given(directions(), directions(), st.floats(0.01, 100.0), st.sampled_from(["any", "parallel", "antiparallel"]))
def test_rotation_aligning_takes_a_onto_b(a, b, scale, kind):
    if kind == "parallel":
        b = a
    elif kind == "antiparallel":
        b = -a
    R = g.rotation_aligning(scale * a, b)
    _same_rotation(R @ R.T, np.eye(3))
    np.testing.assert_allclose(R @ a, b, rtol=0, atol=1e-12)
    # the smallest such rotation: its angle is the angle between a and b
    assert abs(g.rotation_angle(R) - math.atan2(np.linalg.norm(np.cross(a, b)), a @ b)) < 1e-7


@PROPERTY
@given(st.lists(st.floats(-2.0, 2.0), min_size=9, max_size=9))
def test_project_to_so3_is_a_rotation_and_fixes_rotations(m):
    M = np.array(m).reshape(3, 3)
    assume(abs(np.linalg.det(M)) > 1e-3)
    R = g.project_to_so3(M)
    _same_rotation(R @ R.T, np.eye(3))
    assert abs(np.linalg.det(R) - 1.0) < ROT_EXACT
    _same_rotation(g.project_to_so3(R), R)


# ---------------------------------------------------------------------- poses
def _close_pose(P, Q, scale):
    _same_rotation(P[0], Q[0], atol=1e-12)
    np.testing.assert_allclose(P[1], Q[1], rtol=0, atol=1e-12 * scale)


@PROPERTY
@given(poses(), poses(), poses(), st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3))
def test_pose_composition_inverse_and_points(ab, bc, cd, x):
    x = np.array(x)
    scale = 1.0 + sum(np.abs(p[1]).sum() for p in (ab, bc, cd)) + np.abs(x).sum()
    # the inverse undoes the pose, on either side
    ba = g.invert_pose(*ab)
    _close_pose(g.compose_poses(*ab, *ba), (np.eye(3), np.zeros(3)), scale)
    _close_pose(g.compose_poses(*ba, *ab), (np.eye(3), np.zeros(3)), scale)
    _close_pose(g.invert_pose(*ba), ab, scale)
    # X_a = R_ab X_b + t_ab: composing poses is applying them one after the other
    ac = g.compose_poses(*ab, *bc)
    np.testing.assert_allclose(
        g.transform_points(*ac, x), g.transform_points(*ab, g.transform_points(*bc, x)), rtol=0, atol=1e-12 * scale
    )
    np.testing.assert_allclose(g.transform_points(*ba, g.transform_points(*ab, x)), x, rtol=0, atol=1e-12 * scale)
    # associative, and the same as the product of the 4x4 matrices
    _close_pose(g.compose_poses(*ac, *cd), g.compose_poses(*ab, *g.compose_poses(*bc, *cd)), scale)
    T = g.matrix4_from_pose(*ab) @ g.matrix4_from_pose(*bc)
    _close_pose(g.pose_from_matrix4(T), ac, scale)
    # (R_ba, t_ba) = (R_ab^T, -R_ab^T t_ab): t_ab is B's origin in A
    np.testing.assert_allclose(g.transform_points(*ab, np.zeros(3)), ab[1], rtol=0, atol=0)


@PROPERTY
@given(st.lists(rotvecs(), min_size=1, max_size=4))
def test_batched_functions_equal_one_by_one(ws):
    """Batch axes are independent: a batch gives what each element gives alone."""
    w = np.array(ws)
    R = g.so3_exp(w)
    q = g.quat_xyzw_from_matrix(R)
    for i in range(len(ws)):
        np.testing.assert_array_equal(R[i], g.so3_exp(w[i]))
        np.testing.assert_array_equal(q[i], g.quat_xyzw_from_matrix(R[i]))
        np.testing.assert_array_equal(g.so3_log(R)[i], g.so3_log(R[i]))


# --------------------------------------------------------------------- camera
@st.composite
def radtan_cameras(draw) -> Camera:
    """Pinhole cameras with every distortion model OpenCV's radtan takes: 4, 5, 8 (rational),
    12 (thin prism) and 14 coefficients (the tilted sensor with tau = 0, the only one supported)."""
    n = draw(st.sampled_from([4, 5, 8, 12, 14]))
    k1 = draw(st.floats(-0.4, 0.4))
    k2 = draw(st.floats(-0.1, 0.1))
    p1, p2 = draw(st.floats(-2e-3, 2e-3)), draw(st.floats(-2e-3, 2e-3))
    d = [k1, k2, p1, p2]
    if n >= 5:
        d.append(draw(st.floats(-0.02, 0.02)))
    if n >= 8:
        d += [draw(st.floats(-0.1, 0.1)), draw(st.floats(-0.02, 0.02)), draw(st.floats(-0.005, 0.005))]
    if n >= 12:
        d += [draw(st.floats(-2e-3, 2e-3)) for _ in range(4)]
    if n == 14:
        d += [0.0, 0.0]
    f = draw(st.floats(300.0, 2500.0))
    skew = draw(st.sampled_from([0.0, 0.0, 0.7]))  # cv2.projectPoints ignores a skew; the model keeps it
    K = [[f, skew, draw(st.floats(300.0, 1000.0))], [0, f * draw(st.floats(0.98, 1.02)), 400.0], [0, 0, 1]]
    return Camera(K=K, dist=d, width=1600, height=1200)


@st.composite
def fisheye_cameras(draw) -> Camera:
    d = [draw(st.floats(-0.1, 0.1)), draw(st.floats(-0.05, 0.05)), draw(st.floats(-0.01, 0.01))]
    d.append(draw(st.floats(-0.002, 0.002)))
    f = draw(st.floats(200.0, 800.0))
    return Camera(K=[[f, 0, 640.0], [0, f, 480.0], [0, 0, 1]], dist=d, model="fisheye", width=1280, height=960)


def _rays_within(cam, draw_fracs, max_angle):
    """Rays at angles off the axis up to 0.9 of where the model stops being invertible (and ``max_angle``)."""
    if cam.model == "radtan":
        limit = math.atan(min(cam.max_radius, 1e6))
    else:
        limit = cam.max_radius
    limit = min(0.9 * limit, max_angle)
    out = []
    for frac, phi in draw_fracs:
        th = frac * limit
        out.append([math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi), math.cos(th)])
    return np.array(out)


fractions = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 2 * math.pi)), min_size=1, max_size=20)


@CAMERA_PROPERTY
@given(st.one_of(radtan_cameras(), fisheye_cameras()), fractions, st.floats(0.01, 100.0))
def test_rays_pixels_rays_round_trip_within_the_valid_field_of_view(cam, fr, depth):
    rays = _rays_within(cam, fr, math.radians(60) if cam.model == "radtan" else math.radians(95))
    uv = cam.pixels_from_rays(rays)
    assert np.all(np.isfinite(uv))
    back = cam.rays_from_pixels(uv)
    assert np.all(np.isfinite(back)), "a pixel of a ray inside the invertible field of view"
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(back, rays, rtol=0, atol=1e-9)
    assert np.max(np.linalg.norm(cam.pixels_from_rays(back) - uv, axis=1)) < ROUNDTRIP_PX
    # a point projects where its direction does, and where OpenCV projects it
    pts = depth * rays
    np.testing.assert_allclose(cam.pixels_from_rays(pts), uv, rtol=0, atol=1e-9)
    if cam.model == "radtan":
        if cam.K[0, 1] != 0.0:
            return  # cv2.projectPoints has no skew term
        ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    else:
        # cv::fisheye computes the angle as atan(r / z): only in front of the camera (the model goes on)
        front = pts[:, 2] > 0
        pts, uv = pts[front], uv[front]
        if not front.any():
            return
        ref, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), rtol=0, atol=1e-8)


@CAMERA_PROPERTY
@given(st.one_of(radtan_cameras(), fisheye_cameras()), st.lists(st.tuples(unit, unit), min_size=1, max_size=30))
def test_every_pixel_gives_an_exact_ray_or_none(cam, pts):
    """Anywhere in the image: a finite ray re-projects onto its pixel, else the ray is NaN (never wrong)."""
    uv = (np.array(pts) * 0.5 + 0.5) * [cam.width, cam.height] - 0.5
    rays = cam.rays_from_pixels(uv)
    ok = np.all(np.isfinite(rays), axis=1)
    assert np.all(np.isnan(rays[~ok]))
    if np.any(ok):
        back = cam.pixels_from_rays(rays[ok])
        assert np.max(np.linalg.norm(back - uv[ok], axis=1)) < ROUNDTRIP_PX
        if cam.model == "radtan":
            assert np.all(rays[ok, 2] > 0)


@CAMERA_PROPERTY
@given(st.floats(-0.01, 0.01), st.floats(-0.01, 0.01))
def test_a_tilted_sensor_is_refused(tau_x, tau_y):
    assume(tau_x != 0.0 or tau_y != 0.0)
    dist = [-0.1, 0.01, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, tau_x, tau_y]
    with pytest.raises(ValueError, match="tilted"):
        Camera(K=[[800.0, 0, 640], [0, 800.0, 480], [0, 0, 1]], dist=dist)
