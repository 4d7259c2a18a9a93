"""Rotations, quaternions and rigid transforms, batched, in pure numpy.

Convention: see ``docs/conventions.md``. In short:

* Arrays are float64, batch dimensions first: points ``(..., 3)``, rotation
  matrices ``(..., 3, 3)``, quaternions ``(..., 4)``.
* A pose ``(R_ab, t_ab)`` maps frame-B coordinates into frame A,
  ``X_a = R_ab @ X_b + t_ab``; ``t_ab`` is B's origin expressed in A.
* Quaternions are Hamilton, stored scalar last ``(qx, qy, qz, qw)`` as in
  scipy and TUM files. Functions returning quaternions return the one with
  ``qw >= 0``.
* Rotation vectors (axis * angle, radians) follow the right-hand rule.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "as_points",
    "normalize",
    "skew",
    "so3_exp",
    "so3_log",
    "rotation_about_axis",
    "rotation_angle",
    "rotation_distance",
    "quat_xyzw_from_matrix",
    "matrix_from_quat_xyzw",
    "project_to_so3",
    "invert_pose",
    "compose_poses",
    "transform_points",
    "matrix4_from_pose",
    "pose_from_matrix4",
    "rotation_aligning",
]

_EPS = np.finfo(np.float64).eps


def as_points(x: ArrayLike, name: str = "points", dim: int = 3) -> np.ndarray:
    """``x`` as a float64 array whose last axis has length ``dim``: the shape check of every function here.

    Args:
        x: array-like of shape (..., dim).
        name: what ``x`` is, for the error message.
        dim: required length of the last axis.

    Returns:
        ``x`` as float64, shape (..., dim) (no copy if it already is).

    Raises:
        ValueError: ``x`` is a scalar or its last axis is not ``dim`` long.
    """
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != dim:
        raise ValueError(f"{name}: expected shape (..., {dim}), got {a.shape}")
    return a


def normalize(v: ArrayLike, axis: int = -1) -> np.ndarray:
    """Unit vectors along ``axis``; zero vectors come back as NaN, never as a silent wrong direction.

    Args:
        v: vectors, e.g. (..., 3).
        axis: the axis that holds the components.

    Returns:
        Array of the shape of ``v``, each vector divided by its Euclidean norm.
    """
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / np.where(n > 0, n, 1.0), np.nan)


def skew(v: ArrayLike) -> np.ndarray:
    """Cross-product matrices: ``skew(v) @ w == cross(v, w)``.

    Args:
        v: (..., 3) vectors.

    Returns:
        (..., 3, 3) skew-symmetric matrices ``[v]x``.

    Raises:
        ValueError: the last axis of ``v`` is not 3 long.
    """
    v = as_points(v, "v")
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1] = -z
    out[..., 0, 2] = y
    out[..., 1, 0] = z
    out[..., 1, 2] = -x
    out[..., 2, 0] = -y
    out[..., 2, 1] = x
    return out


def so3_exp(rotvec: ArrayLike) -> np.ndarray:
    """Rotation matrices from rotation vectors (Rodrigues' formula).

    Accurate to machine precision for small angles (Taylor series below
    1e-4 rad).

    Args:
        rotvec: (..., 3) rotation vectors, axis times angle (radians).

    Returns:
        (..., 3, 3) rotation matrices.

    Raises:
        ValueError: the last axis of ``rotvec`` is not 3 long.

    Convention:
        Right-hand rule: ``so3_exp(theta * e) @ x`` turns ``x`` by ``theta``
        counter-clockwise about ``e`` seen from its tip (``docs/conventions.md``).
    """
    w = as_points(rotvec, "rotvec")
    theta2 = np.einsum("...i,...i->...", w, w)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    ts = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0, (1.0 - np.cos(ts)) / (ts * ts))
    K = skew(w)
    K2 = K @ K
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * K2


def so3_log(R: ArrayLike) -> np.ndarray:
    """Rotation vectors of rotation matrices, the inverse of :func:`so3_exp`.

    Uses the quaternion route, which is accurate everywhere including near
    0 and pi.

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) rotation vectors with angle (norm) in [0, pi]; at exactly pi
        either of the two opposite vectors.

    Raises:
        ValueError: ``R`` is not (..., 3, 3).
    """
    q = quat_xyzw_from_matrix(R)
    v = q[..., :3]
    w = q[..., 3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    # angle / s -> 2 / w as s -> 0 (w ~ 1 there)
    factor = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    return v * factor[..., None]


def rotation_about_axis(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    """Rotation by ``angle`` about ``axis``.

    Args:
        axis: (..., 3) axes (need not be unit; a zero axis gives NaN).
        angle: (...) angles in radians, right-hand rule about ``axis``.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    u = normalize(axis)
    return so3_exp(u * np.asarray(angle, dtype=np.float64)[..., None])


def rotation_angle(R: ArrayLike) -> np.ndarray:
    """Rotation angles of rotation matrices.

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (...) angles in [0, pi], radians.
    """
    return np.linalg.norm(so3_log(R), axis=-1)


def rotation_distance(R1: ArrayLike, R2: ArrayLike) -> np.ndarray:
    """Angle of ``R1 @ R2^T``: the orientation error used in evaluation.

    Args:
        R1, R2: (..., 3, 3) rotation matrices (broadcasting).

    Returns:
        (...) angles in [0, pi], radians; symmetric in ``R1``, ``R2``.
    """
    R1 = np.asarray(R1, dtype=np.float64)
    R2 = np.asarray(R2, dtype=np.float64)
    return rotation_angle(R1 @ np.swapaxes(R2, -1, -2))


def quat_xyzw_from_matrix(R: ArrayLike) -> np.ndarray:
    """Unit quaternions of rotation matrices.

    Shepperd's method: picks the largest of the four squared components, so
    it is stable for every rotation (near 180 degrees included).

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 4) unit quaternions ``(qx, qy, qz, qw)`` with ``qw >= 0``.

    Raises:
        ValueError: ``R`` is not (..., 3, 3).

    Convention:
        Hamilton quaternions, scalar last, as scipy and TUM files
        (``docs/conventions.md``, "Quaternions").
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected shape (..., 3, 3), got {R.shape}")
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=-1)
    k = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # case w largest
    s = np.sqrt(np.maximum(1.0 + tr, 0.0)) * 2.0
    s = np.where(s > 0, s, 1.0)
    qw = np.stack(
        [
            (R[..., 2, 1] - R[..., 1, 2]) / s,
            (R[..., 0, 2] - R[..., 2, 0]) / s,
            (R[..., 1, 0] - R[..., 0, 1]) / s,
            0.25 * s,
        ],
        axis=-1,
    )
    # case x largest
    s = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 0.0)) * 2.0
    s = np.where(s > 0, s, 1.0)
    qx = np.stack(
        [
            0.25 * s,
            (R[..., 0, 1] + R[..., 1, 0]) / s,
            (R[..., 0, 2] + R[..., 2, 0]) / s,
            (R[..., 2, 1] - R[..., 1, 2]) / s,
        ],
        axis=-1,
    )
    s = np.sqrt(np.maximum(1.0 + m11 - m00 - m22, 0.0)) * 2.0
    s = np.where(s > 0, s, 1.0)
    qy = np.stack(
        [
            (R[..., 0, 1] + R[..., 1, 0]) / s,
            0.25 * s,
            (R[..., 1, 2] + R[..., 2, 1]) / s,
            (R[..., 0, 2] - R[..., 2, 0]) / s,
        ],
        axis=-1,
    )
    s = np.sqrt(np.maximum(1.0 + m22 - m00 - m11, 0.0)) * 2.0
    s = np.where(s > 0, s, 1.0)
    qz = np.stack(
        [
            (R[..., 0, 2] + R[..., 2, 0]) / s,
            (R[..., 1, 2] + R[..., 2, 1]) / s,
            0.25 * s,
            (R[..., 1, 0] - R[..., 0, 1]) / s,
        ],
        axis=-1,
    )
    kk = k[..., None]
    q = np.where(kk == 0, qw, np.where(kk == 1, qx, np.where(kk == 2, qy, qz)))
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def matrix_from_quat_xyzw(q: ArrayLike) -> np.ndarray:
    """Rotation matrices from quaternions.

    Args:
        q: (..., 4) quaternions ``(qx, qy, qz, qw)``, any sign and any norm > 0
            (normalised here); a zero quaternion gives NaN.

    Returns:
        (..., 3, 3) rotation matrices; ``q`` and ``-q`` give the same matrix.

    Raises:
        ValueError: the last axis of ``q`` is not 4 long.

    Convention:
        Hamilton quaternions, scalar last (``docs/conventions.md``, "Quaternions").
    """
    q = as_points(q, "quat_xyzw", dim=4)
    q = normalize(q)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def project_to_so3(M: ArrayLike) -> np.ndarray:
    """Nearest rotation matrices in the Frobenius norm, by SVD.

    Args:
        M: (..., 3, 3) matrices.

    Returns:
        (..., 3, 3) rotation matrices (determinant +1).
    """
    M = np.asarray(M, dtype=np.float64)
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(M.shape[:-2] + (3,))
    D[..., 2] = d
    return (U * D[..., None, :]) @ Vt


def invert_pose(R_ab: ArrayLike, t_ab: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The inverse pose: ``(R_ab, t_ab) -> (R_ba, t_ba) = (R_ab^T, -R_ab^T t_ab)``.

    Args:
        R_ab: (..., 3, 3) rotations.
        t_ab: (..., 3) translations (metres).

    Returns:
        ``(R_ba, t_ba)``, shapes (..., 3, 3) and (..., 3).

    Raises:
        ValueError: the last axis of ``t_ab`` is not 3 long.

    Convention:
        ``X_a = R_ab X_b + t_ab`` (``docs/conventions.md``, "Poses").
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = as_points(t_ab, "t_ab")
    R_ba = np.swapaxes(R_ab, -1, -2)
    t_ba = -np.einsum("...ij,...j->...i", R_ba, t_ab)
    return R_ba, t_ba


def compose_poses(R_ab: ArrayLike, t_ab: ArrayLike, R_bc: ArrayLike, t_bc: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Pose composition ``T_ac = T_ab T_bc``: maps C coordinates into A.

    Args:
        R_ab, t_ab: (..., 3, 3), (..., 3) pose of B in A.
        R_bc, t_bc: (..., 3, 3), (..., 3) pose of C in B (batch axes broadcast).

    Returns:
        ``(R_ac, t_ac) = (R_ab R_bc, R_ab t_bc + t_ab)``.

    Raises:
        ValueError: a translation's last axis is not 3 long.

    Convention:
        ``X_a = R_ab X_b + t_ab`` (``docs/conventions.md``, "Poses").
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    R_bc = np.asarray(R_bc, dtype=np.float64)
    R_ac = R_ab @ R_bc
    t_ac = np.einsum("...ij,...j->...i", R_ab, as_points(t_bc, "t_bc")) + as_points(t_ab, "t_ab")
    return R_ac, t_ac


def transform_points(R_ab: ArrayLike, t_ab: ArrayLike, X_b: ArrayLike) -> np.ndarray:
    """Points of frame B in frame A: ``X_a = R_ab @ X_b + t_ab``.

    Args:
        R_ab: (..., 3, 3) rotations.
        t_ab: (..., 3) translations (metres).
        X_b: (..., 3) points in B (batch axes broadcast against the pose's).

    Returns:
        (..., 3) the points in A.

    Raises:
        ValueError: the last axis of ``t_ab`` or ``X_b`` is not 3 long.

    Convention:
        ``docs/conventions.md``, "Poses".
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    X_b = as_points(X_b, "X_b")
    return np.einsum("...ij,...j->...i", R_ab, X_b) + as_points(t_ab, "t_ab")


def matrix4_from_pose(R_ab: ArrayLike, t_ab: ArrayLike) -> np.ndarray:
    """Homogeneous 4x4 matrices ``[[R_ab, t_ab], [0, 1]]``.

    Args:
        R_ab: (..., 3, 3) rotations.
        t_ab: (..., 3) translations (batch axes broadcast).

    Returns:
        (..., 4, 4) matrices ``T_ab`` with ``[X_a, 1] = T_ab [X_b, 1]``.

    Raises:
        ValueError: the last axis of ``t_ab`` is not 3 long.
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = as_points(t_ab, "t_ab")
    shape = np.broadcast_shapes(R_ab.shape[:-2], t_ab.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R_ab
    T[..., :3, 3] = t_ab
    T[..., 3, 3] = 1.0
    return T


def pose_from_matrix4(T: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The rotation and translation blocks of homogeneous matrices (inverse of :func:`matrix4_from_pose`).

    Args:
        T: (..., 4, 4) homogeneous matrices (the last row is not checked).

    Returns:
        ``(R_ab, t_ab)``, (..., 3, 3) and (..., 3), copies.
    """
    T = np.asarray(T, dtype=np.float64)
    return T[..., :3, :3].copy(), T[..., :3, 3].copy()


def rotation_aligning(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """The smallest rotation taking direction ``a`` onto direction ``b``.

    Args:
        a, b: (..., 3) directions (need not be unit).

    Returns:
        (..., 3, 3) rotations ``R`` with ``R a / |a| = b / |b|``, about
        ``a x b``; for antiparallel inputs by pi about an axis perpendicular
        to ``a``.

    Raises:
        ValueError: the last axis of ``a`` or ``b`` is not 3 long.
    """
    a = normalize(as_points(a, "a"))
    b = normalize(as_points(b, "b"))
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.einsum("...i,...i->...", a, b)
    angle = np.arctan2(s, c)
    # antiparallel: pick a perpendicular axis
    anti = s < 1e-12
    if np.any(anti):
        ex = np.broadcast_to(np.array([1.0, 0.0, 0.0]), a.shape)
        ey = np.broadcast_to(np.array([0.0, 1.0, 0.0]), a.shape)
        perp = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, ex, ey))
        axis = np.where(anti[..., None], perp, axis)
    return rotation_about_axis(axis, angle)
