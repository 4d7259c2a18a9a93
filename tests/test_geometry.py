import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from markercl import geometry as g
from tests.tolerances import ROT_EXACT


def random_rotations(rng, n):
    return Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()


def test_quaternion_matches_scipy_and_round_trips(rng):
    R = random_rotations(rng, 500)
    q = g.quat_xyzw_from_matrix(R)
    qs = Rotation.from_matrix(R).as_quat()
    qs = np.where(qs[:, 3:] < 0, -qs, qs)
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(q, qs, atol=1e-12)
    np.testing.assert_allclose(g.matrix_from_quat_xyzw(q), R, atol=1e-12)
    # either sign is the same rotation
    np.testing.assert_allclose(g.matrix_from_quat_xyzw(-q), R, atol=1e-12)


def test_quaternion_near_pi_is_stable():
    for axis in np.eye(3):
        R = g.rotation_about_axis(axis, np.pi - 1e-9)
        np.testing.assert_allclose(g.matrix_from_quat_xyzw(g.quat_xyzw_from_matrix(R)), R, atol=1e-12)


def test_exp_log_round_trip_including_small_and_large_angles(rng):
    axes = g.normalize(rng.normal(size=(300, 3)))
    angles = np.concatenate([rng.uniform(0, np.pi - 1e-6, 280), 10.0 ** -rng.uniform(5, 12, 20)])
    w = axes * angles[:, None]
    R = g.so3_exp(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-13)
    np.testing.assert_allclose(g.so3_log(R), w, atol=ROT_EXACT, rtol=1e-9)
    np.testing.assert_allclose(g.rotation_angle(R), angles, atol=ROT_EXACT, rtol=1e-9)


def test_pose_compose_invert_transform(rng):
    R_ab, R_bc = random_rotations(rng, 50), random_rotations(rng, 50)
    t_ab, t_bc = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    X_c = rng.normal(size=(50, 3))
    R_ac, t_ac = g.compose_poses(R_ab, t_ab, R_bc, t_bc)
    X_a = g.transform_points(R_ab, t_ab, g.transform_points(R_bc, t_bc, X_c))
    np.testing.assert_allclose(g.transform_points(R_ac, t_ac, X_c), X_a, atol=1e-12)
    R_ba, t_ba = g.invert_pose(R_ab, t_ab)
    np.testing.assert_allclose(g.transform_points(R_ba, t_ba, g.transform_points(R_ab, t_ab, X_c)), X_c, atol=1e-12)
    # t_ab is B's origin in A
    np.testing.assert_allclose(g.transform_points(R_ab, t_ab, np.zeros(3)), t_ab)
    T = g.matrix4_from_pose(R_ab, t_ab)
    R2, t2 = g.pose_from_matrix4(T)
    np.testing.assert_array_equal(R2, R_ab)
    np.testing.assert_array_equal(t2, t_ab)


def test_rotation_aligning_and_skew(rng):
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    R = g.rotation_aligning(a, b)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, g.normalize(a)), g.normalize(b), atol=1e-12)
    R = g.rotation_aligning(a, -a)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, g.normalize(a)), -g.normalize(a), atol=1e-12)
    np.testing.assert_allclose(g.skew(a) @ b[..., None], np.cross(a, b)[..., None], atol=1e-12)


def test_project_to_so3_gives_a_rotation(rng):
    M = random_rotations(rng, 20) + 1e-3 * rng.normal(size=(20, 3, 3))
    R = g.project_to_so3(M)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    assert np.all(np.linalg.det(R) > 0)


def test_shape_checks():
    with pytest.raises(ValueError, match="expected shape"):
        g.so3_exp(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="expected shape"):
        g.matrix_from_quat_xyzw(np.zeros(3))
