"""Aligning motion-capture ground truth with rig A's camera frame.

The ground truth of what markercl estimates is (``docs/conventions.md``,
"Motion capture")::

    T_ab(t) = X · M(t) · Y,     X = T_a_ref,  Y = T_bodyb_b

with ``M(t) = T_w_bodyb(t)`` (reference ``world``: rig A static in the mocap
world) or ``M(t) = T_w_bodya(t)^-1 T_w_bodyb(t)`` (reference ``body_a``: rig A's
body tracked too). ``X`` and ``Y`` are fixed and unknown. The methods:

``handeye``
    Both ``X`` and ``Y`` from ``T_ab(t_i) Y^-1 = X M(t_i)``, the robot-world /
    hand-eye form ``A_i Z' = Z B_i`` that :func:`cv2.calibrateRobotWorldHandEye`
    solves (Shah 2013): its "world to camera" is ``T_ab`` (rig B's camera to rig
    A's camera), "base to gripper" is ``M`` (rig B's body to the reference), and it
    returns "base to world" ``= Y^-1`` and "gripper to camera" ``= X``. Then a joint
    nonlinear refinement of ``X`` and ``Y``: Levenberg-Marquardt on the 12 x 12
    normal equations (:func:`_refine`; it reaches the optimum
    ``scipy.optimize.least_squares(loss="huber")`` reaches, which a test checks,
    several times faster), Huber loss on residuals scaled by their robust spread,
    two passes and a restart from the inliers, so that outlier frames do not pull the fit.
    Needs rotation about two different axes: with one axis (or none) part of
    ``X``/``Y`` is unobservable and the fit is refused.
``umeyama``
    Position-only, with correspondences: ``X`` minimising
    ``sum |t_ab(t_i) - X p(t_i)|^2`` over rigid motions (Umeyama 1991, no scale),
    ``Y = I``; what ``evo_ape ... -a`` does. Right only when the body origin is
    the camera centre; orientation errors then include the body-to-camera
    rotation.
``icp``
    Position-only, without correspondences (for unsynchronised data, as Dugas
    et al. did): trimmed point-to-point ICP between the estimated positions and
    the whole mocap path, from many starts (the 24 axis-aligned rotations of the
    principal axes of the two clouds, each centred on several stretches of the
    path), the best fit kept and checked: refused when another start fits about
    as well with another rotation (a symmetric path: a circle, an arc the
    estimates can slide along), or when even the best fit leaves residuals that
    are not small against the path (no alignment found).
``none``
    ``X = Y = I``: the ground truth is already ``T_ab`` (e.g. the simulator's
    ``groundtruth.csv``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.errors import GeometryError, InputFileError
from markercl.geometry import (
    invert_pose,
    matrix_from_quat_xyzw,
    project_to_so3,
    quat_xyzw_from_matrix,
    rotation_distance,
    skew,
    so3_exp,
    so3_log,
)

__all__ = [
    "Alignment",
    "METHODS",
    "REFERENCES",
    "fit_handeye",
    "fit_umeyama",
    "fit_icp",
    "identity_alignment",
    "umeyama",
    "rotation_spread",
    "position_extent",
    "check_rotation_excitation",
    "check_position_excitation",
    "save_alignment",
    "load_alignment",
    "MIN_ROTATION_SPREAD_RAD",
    "MIN_EXTENT_M",
    "MIN_LINE_RATIO",
]

METHODS = ("handeye", "umeyama", "icp", "none")
REFERENCES = ("world", "body_a")

#: handeye needs at least this RMS rotation (radians) about two different axes.
MIN_ROTATION_SPREAD_RAD = math.radians(2.0)
#: position-only alignment needs at least this RMS extent of the positions (metres) ...
MIN_EXTENT_M = 0.01
#: ... and a second principal extent at least this fraction of the first (not a straight line).
MIN_LINE_RATIO = 0.02
_HUBER_K = 1.345  # Huber threshold in units of the robust residual spread (95 % efficiency)
_CHI2_6_999 = 22.4577  # chi-square, 6 dof, 99.9 %: per-frame outlier threshold
_FORMAT = "markercl-alignment/1"


@dataclass(frozen=True, eq=False)
class Alignment:
    """The fixed transforms that map mocap poses onto ``T_ab``: ``T_ab = X M Y``.

    Attributes:
        method: ``handeye``, ``umeyama``, ``icp`` or ``none``.
        reference: ``world`` (``M = T_w_bodyb``) or ``body_a`` (``M = T_bodya_bodyb``).
        R_a_ref, t_a_ref: ``X``, the reference frame in rig A's camera frame, ``(3, 3)``, ``(3,)`` m.
        R_bodyb_b, t_bodyb_b: ``Y``, rig B's camera in rig B's body frame (identity
            for the position-only methods).
        source: ``estimated``, ``identity`` or ``file <path>``.
        n_frames: frames (or, for ``icp``, estimated positions) the fit used.
        n_inliers: frames within the 99.9 % residual bound (handeye) or kept by
            the trimming (icp); ``n_frames`` otherwise.
        inlier: ``(n_frames,)`` mask, or None.
        sigma_position_m, sigma_rotation_rad: robust spread of the fit's residuals.
        std_rot_a_ref_rad, std_t_a_ref_m, std_rot_bodyb_b_rad, std_t_bodyb_b_m: ``(3,)``
            standard deviations of ``X`` and ``Y`` (rotation as a small rotation
            vector on the left) from the fit's Gauss-Newton covariance; NaN when
            not estimated.
        rotation_spread_rad: ``(3,)`` RMS rotation of ``M`` about its principal axes.
        position_extent_m: ``(3,)`` RMS extent of the positions used, principal axes.
        body_b, body_a: the mocap bodies it was estimated with.
        time_offset_s: the clock offset in use when it was estimated (informative).
        warnings: what to be careful about.
    """

    method: str
    reference: str
    R_a_ref: np.ndarray
    t_a_ref: np.ndarray
    R_bodyb_b: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_bodyb_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    source: str = "estimated"
    n_frames: int = 0
    n_inliers: int = 0
    inlier: np.ndarray | None = None
    sigma_position_m: float = math.nan
    sigma_rotation_rad: float = math.nan
    std_rot_a_ref_rad: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    std_t_a_ref_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    std_rot_bodyb_b_rad: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    std_t_bodyb_b_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    rotation_spread_rad: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    position_extent_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    body_b: str | None = None
    body_a: str | None = None
    time_offset_s: float = 0.0
    warnings: tuple = ()

    @property
    def estimates_body_to_camera(self) -> bool:
        """True when ``Y`` was estimated (handeye) rather than assumed to be the identity."""
        return self.method == "handeye" or (
            self.source.startswith("file")
            and not (np.allclose(self.R_bodyb_b, np.eye(3)) and np.allclose(self.t_bodyb_b, 0.0))
        )

    def apply(self, R_ref_bodyb: np.ndarray, t_ref_bodyb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``T_ab = X M Y``.

        Args:
            R_ref_bodyb, t_ref_bodyb: ``(N, 3, 3), (N, 3)`` the mocap poses ``M`` (metres).

        Returns:
            ``(R_ab (N, 3, 3), t_ab (N, 3))``; ``R_ab`` NaN where ``M`` has no rotation.
        """
        R_m = np.asarray(R_ref_bodyb, dtype=np.float64)
        t_m = np.asarray(t_ref_bodyb, dtype=np.float64)
        R_ab = self.R_a_ref @ R_m @ self.R_bodyb_b
        if np.any(self.t_bodyb_b != 0):
            t_body = np.einsum("...ij,j->...i", R_m, self.t_bodyb_b) + t_m
        else:
            t_body = t_m
        t_ab = np.einsum("ij,...j->...i", self.R_a_ref, t_body) + self.t_a_ref
        return R_ab, t_ab

    def to_dict(self) -> dict:
        """For ``metrics.json`` and the alignment file: the transforms in metres and quaternions,
        the fit's residual spreads and standard deviations in mm and degrees (the units of the errors)."""

        def pose(R, t):
            return {"quat_xyzw": _floats(quat_xyzw_from_matrix(R)), "t_m": _floats(t)}

        mm, deg = 1e3, math.degrees(1.0)
        return {
            "method": self.method,
            "reference": self.reference,
            "source": self.source,
            "T_a_ref": pose(self.R_a_ref, self.t_a_ref),
            "T_bodyb_b": pose(self.R_bodyb_b, self.t_bodyb_b),
            "body_b_to_camera_estimated": self.estimates_body_to_camera,
            "n_frames": self.n_frames,
            "n_inliers": self.n_inliers,
            "sigma_position_mm": _float(self.sigma_position_m * mm),
            "sigma_rotation_deg": _float(self.sigma_rotation_rad * deg),
            "std": {
                "rot_a_ref_deg": _floats(self.std_rot_a_ref_rad * deg),
                "t_a_ref_mm": _floats(self.std_t_a_ref_m * mm),
                "rot_bodyb_b_deg": _floats(self.std_rot_bodyb_b_rad * deg),
                "t_bodyb_b_mm": _floats(self.std_t_bodyb_b_m * mm),
            },
            "rotation_spread_deg": _floats(self.rotation_spread_rad * deg),
            "position_extent_m": _floats(self.position_extent_m),
            "body_b": self.body_b,
            "body_a": self.body_a,
            "time_offset_s": self.time_offset_s,
            "warnings": list(self.warnings),
        }


def _float(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def _floats(a) -> list:
    return [_float(v) for v in np.asarray(a, dtype=np.float64).reshape(-1)]


def identity_alignment(reference: str = "world") -> Alignment:
    """``X = Y = I`` (``--align none``).

    Args:
        reference: ``world`` or ``body_a``.

    Returns:
        The identity :class:`Alignment`.
    """
    return Alignment(method="none", reference=reference, R_a_ref=np.eye(3), t_a_ref=np.zeros(3), source="identity")


# --- excitation ----------------------------------------------------------------------------------


def rotation_spread(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RMS rotation about the principal axes of a set of rotations.

    The singular values of the rotation vectors of ``R_i R_mean^T`` divided by ``sqrt(N)``.

    Args:
        R: ``(N, 3, 3)`` rotations.

    Returns:
        ``(3,)`` radians, decreasing, and ``(3, 3)`` the axes (rows) in the rotations' outer frame.
    """
    R = np.asarray(R, dtype=np.float64)
    R_mean = project_to_so3(R.sum(axis=0))
    w = so3_log(R @ R_mean.T)
    _, s, vt = np.linalg.svd(w / math.sqrt(max(len(w), 1)), full_matrices=False)
    s = np.concatenate([s, np.zeros(3 - s.size)])
    return s, vt


def position_extent(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RMS extent of points along their principal axes.

    Args:
        t: ``(N, 3)`` points, metres.

    Returns:
        ``(3,)`` metres, decreasing, and ``(3, 3)`` the axes (rows).
    """
    t = np.asarray(t, dtype=np.float64)
    c = t - t.mean(axis=0)
    _, s, vt = np.linalg.svd(c / math.sqrt(max(len(c), 1)), full_matrices=False)
    s = np.concatenate([s, np.zeros(3 - s.size)])
    return s, vt


def _axis_text(v) -> str:
    return "[" + ", ".join(f"{x:+.2f}" for x in v) + "]"


def check_rotation_excitation(
    R_ref_bodyb: np.ndarray, reference: str = "world", min_spread_rad: float = MIN_ROTATION_SPREAD_RAD
) -> np.ndarray:
    """Refuse ``M`` rotations that cannot fix ``X`` and ``Y``.

    ``X M Y = X' M Y'`` for every ``M`` in the data exactly when ``X^-1 X'`` commutes
    with all relative motions ``M_j M_i^-1``: with rotation about two different
    axes only the identity does; with rotation about one axis a screw about that
    axis remains (and a translation along it for parallel axes, a planar robot);
    without rotation any translation does.

    Args:
        R_ref_bodyb: ``(N, 3, 3)`` the mocap rotations of ``M``.
        reference: ``world`` or ``body_a`` (for the message).
        min_spread_rad: the least RMS rotation about the first two principal axes.

    Returns:
        The spread ``(3,)``, radians (:func:`rotation_spread`).

    Raises:
        GeometryError: the RMS rotation about the first or second principal axis
            is below ``min_spread_rad``.
    """
    s, vt = rotation_spread(R_ref_bodyb)
    rel = "the mocap world" if reference == "world" else "rig A's body"
    fix = (
        "record rig B turning about two different axes (e.g. pan and tilt) for the alignment, or use "
        "--align umeyama (position only), or --alignment FILE from such a run"
    )
    if s[0] < min_spread_rad:
        raise GeometryError(
            f"degenerate data for --align handeye: rig B's body hardly rotates relative to {rel} "
            f"(RMS {math.degrees(s[0]):.2f} deg), so the body-to-camera offset and the mocap-to-camera "
            f"transform cannot be told apart; {fix}"
        )
    if s[1] < min_spread_rad:
        raise GeometryError(
            f"degenerate data for --align handeye: rig B's body rotates about one axis only "
            f"(RMS {math.degrees(s[0]):.1f} deg about {_axis_text(vt[0])} in {rel}, "
            f"{math.degrees(s[1]):.2f} deg about any other axis), which leaves a rotation about and a "
            f"shift along that axis unobservable; {fix}"
        )
    return s


def check_position_excitation(
    t: np.ndarray,
    what: str = "the mocap positions",
    min_extent_m: float = MIN_EXTENT_M,
    min_line_ratio: float = MIN_LINE_RATIO,
) -> np.ndarray:
    """Refuse static or straight-line positions for a position-only alignment.

    Args:
        t: ``(N, 3)`` positions, metres.
        what: how the message names them.
        min_extent_m: the least RMS extent along the first principal axis.
        min_line_ratio: the least ratio of the second principal extent to the first.

    Returns:
        The extents ``(3,)``, metres (:func:`position_extent`).

    Raises:
        GeometryError: RMS extent below ``min_extent_m`` (static), or second
            principal extent below ``min_line_ratio`` of the first (a line: the
            rotation about it is free).
    """
    e, vt = position_extent(t)
    if e[0] < min_extent_m:
        raise GeometryError(
            f"degenerate data for a position-only alignment: {what} are static "
            f"(RMS extent {e[0] * 100:.2f} cm); move rig B around, or use --align handeye"
        )
    if e[1] < max(min_line_ratio * e[0], 0.2 * min_extent_m):
        raise GeometryError(
            f"degenerate data for a position-only alignment: {what} lie on a straight line "
            f"(RMS extent {e[0]:.3f} m along {_axis_text(vt[0])}, {e[1] * 100:.2f} cm across), so the "
            "rotation about that line is free; move rig B off the line"
        )
    return e


# --- handeye -------------------------------------------------------------------------------------


def _opencv_handeye(R_m, t_m, R_ab, t_ab, cv_method: str):
    import cv2

    meth = {"shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}[cv_method]
    # OpenCV: cTw(i) wTb = cTg gTb(i). Ours: T_ab(i) T_b_bodyb = T_a_ref M(i), so
    # world2cam = T_ab (B's camera -> A's camera), base2gripper = M (body B -> reference),
    # base2world = T_b_bodyb = Y^-1, gripper2cam = T_a_ref = X. Translations as (3, 1).
    try:
        R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
            [np.ascontiguousarray(R) for R in R_ab],
            [np.asarray(t, np.float64).reshape(3, 1) for t in t_ab],
            [np.ascontiguousarray(R) for R in R_m],
            [np.asarray(t, np.float64).reshape(3, 1) for t in t_m],
            method=meth,
        )
    except cv2.error as exc:
        raise GeometryError(f"cv2.calibrateRobotWorldHandEye failed: {str(exc).strip().splitlines()[-1]}") from None
    R_X = project_to_so3(np.asarray(R_gc, np.float64))
    t_X = np.asarray(t_gc, np.float64).reshape(3)
    R_Y, t_Y = invert_pose(project_to_so3(np.asarray(R_bw, np.float64)), np.asarray(t_bw, np.float64).reshape(3))
    if not (
        np.all(np.isfinite(R_X)) and np.all(np.isfinite(t_X)) and np.all(np.isfinite(R_Y)) and np.all(np.isfinite(t_Y))
    ):
        raise GeometryError("cv2.calibrateRobotWorldHandEye returned a non-finite solution")
    return R_X, t_X, R_Y, t_Y


def _predict(R_X, t_X, R_Y, t_Y, R_m, t_m):
    R = R_X @ R_m @ R_Y
    t = np.einsum("ij,nj->ni", R_X, np.einsum("nij,j->ni", R_m, t_Y) + t_m) + t_X
    return R, t


def _residuals(R_X, t_X, R_Y, t_Y, R_m, t_m, R_ab, t_ab):
    R, t = _predict(R_X, t_X, R_Y, t_Y, R_m, t_m)
    return t - t_ab, so3_log(R_ab @ np.swapaxes(R, -1, -2))


def _robust_sigma(r, floor: float) -> float:
    return max(1.4826 * float(np.median(np.abs(r))), floor)


def _unpack(p, X0, Y0):
    R_X = so3_exp(p[0:3]) @ X0[0]
    t_X = X0[1] + p[3:6]
    R_Y = so3_exp(p[6:9]) @ Y0[0]
    t_Y = Y0[1] + p[9:12]
    return R_X, t_X, R_Y, t_Y


def _refine(R_m, t_m, R_ab, t_ab, X0, Y0, sp, sr, robust, max_iter: int = 60):
    """Levenberg-Marquardt on ``(X, Y)`` (left increments), Huber-weighted (IRLS) when ``robust``.

    Residuals are scaled to unit spread (``sp`` metres, ``sr`` radians) and the
    Huber threshold is :data:`_HUBER_K` in those units. Solving the 12x12 normal
    equations keeps it fast (no SVD of the tall Jacobian).

    Returns:
        ``(X, Y)``, each an ``(R, t)`` pair.
    """

    def scaled(X, Y):
        r_t, r_R = _residuals(*X, *Y, R_m, t_m, R_ab, t_ab)
        return np.concatenate([r_t / sp, r_R / sr], axis=1).ravel()

    def cost(r):
        return _huber_cost(r * r) if robust else 0.5 * float(r @ r)

    X, Y = X0, Y0
    r = scaled(X, Y)
    c = cost(r)
    lam = 1e-3
    for _ in range(max_iter):
        J = _jacobian(R_m, t_m, R_ab, t_ab, X, Y, sp, sr)
        w = np.minimum(1.0, _HUBER_K / np.maximum(np.abs(r), 1e-300)) if robust else np.ones_like(r)
        A = J.T @ (w[:, None] * J)
        g = J.T @ (w * r)
        D = np.diag(np.maximum(np.diag(A), 1e-12))
        accepted = False
        for _ in range(12):
            try:
                step = np.linalg.solve(A + lam * D, -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            Xn, Yn = (lambda u: ((u[0], u[1]), (u[2], u[3])))(_unpack(step, X, Y))
            rn = scaled(Xn, Yn)
            cn = cost(rn)
            if cn <= c:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            break
        done = (c - cn) <= 1e-15 * max(c, 1e-300) or float(np.max(np.abs(step))) < 1e-13
        X, Y, r, c = Xn, Yn, rn, cn
        lam = max(lam / 10.0, 1e-12)
        if done:
            break
    return X, Y


def _jacobian(R_m, t_m, R_ab, t_ab, X, Y, sp, sr) -> np.ndarray:
    """Analytic Jacobian ``(6N, 12)`` of the scaled residuals at ``(X, Y)`` (left increments).

    With ``v = R_X (R_m t_Y + t_m)`` and ``r_R = log(R_ab R_pred^T)``: ``dr_t = -[v]x dx + dt_X +
    R_X R_m dt_Y`` and ``dr_R = -Jr^-1(r_R) (dx + R_X R_m dy)``, ``Jr^-1`` the inverse right Jacobian
    of SO(3) (``_jacobian_numeric`` is the central-difference check the tests compare it with).
    """
    R_X, t_X = X
    R_Y, t_Y = Y
    n = R_m.shape[0]
    A = R_X @ R_m  # (N, 3, 3)
    v = np.einsum("ij,nj->ni", R_X, np.einsum("nij,j->ni", R_m, t_Y) + t_m)
    _, r_R = _residuals(R_X, t_X, R_Y, t_Y, R_m, t_m, R_ab, t_ab)
    Jinv = _right_jacobian_inverse(r_R)
    J = np.zeros((n, 6, 12))
    J[:, 0:3, 0:3] = -skew(v) / sp
    J[:, 0:3, 3:6] = np.eye(3) / sp
    J[:, 0:3, 9:12] = A / sp
    J[:, 3:6, 0:3] = -Jinv / sr
    J[:, 3:6, 6:9] = -(Jinv @ A) / sr
    return J.reshape(6 * n, 12)


def _right_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """``Jr^-1(phi) = I + [phi]/2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [phi]^2`` of SO(3), ``t = |phi|``.

    Shapes: ``(N, 3) -> (N, 3, 3)``.
    """
    th = np.linalg.norm(phi, axis=1)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0 + th**2 / 720.0, 1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    K = skew(phi)
    return np.eye(3) + 0.5 * K + c[:, None, None] * (K @ K)


def _jacobian_numeric(R_m, t_m, R_ab, t_ab, X, Y, sp, sr, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian ``(6N, 12)`` of the scaled residuals at ``(X, Y)`` (a check of :func:`_jacobian`)."""
    cols = []
    for k in range(12):
        e = np.zeros(12)
        e[k] = h
        f = []
        for p in (e, -e):
            r_t, r_R = _residuals(*_unpack(p, X, Y), R_m, t_m, R_ab, t_ab)
            f.append(np.concatenate([r_t / sp, r_R / sr], axis=1).ravel())
        cols.append((f[0] - f[1]) / (2 * h))
    return np.stack(cols, axis=1)


def _huber_cost(z2: np.ndarray) -> float:
    z = np.sqrt(z2)
    k = _HUBER_K
    return float(np.sum(np.where(z <= k, 0.5 * z2, k * z - 0.5 * k * k)))


def fit_handeye(
    R_ref_bodyb: np.ndarray,
    t_ref_bodyb: np.ndarray,
    R_ab: np.ndarray,
    t_ab: np.ndarray,
    *,
    reference: str = "world",
    robust: bool = True,
    cv_method: str = "shah",
    min_rotation_spread_rad: float = MIN_ROTATION_SPREAD_RAD,
) -> Alignment:
    """Estimate ``X = T_a_ref`` and ``Y = T_bodyb_b`` from ``T_ab(t_i) = X M(t_i) Y``.

    Args:
        R_ref_bodyb, t_ref_bodyb: ``(N, 3, 3), (N, 3)`` the mocap poses ``M(t_i)``.
        R_ab, t_ab: ``(N, 3, 3), (N, 3)`` the estimates at the same times.
        robust: Huber loss and outlier restart (else plain least squares).
        cv_method: ``shah`` or ``li`` for the OpenCV initialisation.

    Returns:
        An :class:`Alignment` with the inlier mask, the residual spread and the
        standard deviations of ``X`` and ``Y``.

    Raises:
        GeometryError: fewer than 5 frames, rotation about fewer than two axes
            (:func:`check_rotation_excitation`), or a singular fit.
    """
    R_m = np.asarray(R_ref_bodyb, dtype=np.float64)
    t_m = np.asarray(t_ref_bodyb, dtype=np.float64)
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    n = R_m.shape[0]
    if R_m.shape != (n, 3, 3) or t_m.shape != (n, 3) or R_ab.shape != (n, 3, 3) or t_ab.shape != (n, 3):
        raise ValueError("fit_handeye: expected (N, 3, 3), (N, 3), (N, 3, 3), (N, 3)")
    if n < 5:
        raise GeometryError(f"--align handeye needs at least 5 associated frames, got {n}")
    spread = check_rotation_excitation(R_m, reference, min_rotation_spread_rad)
    extent, _ = position_extent(t_m)

    X, Y = (lambda r: ((r[0], r[1]), (r[2], r[3])))(_opencv_handeye(R_m, t_m, R_ab, t_ab, cv_method))
    r_t, r_R = _residuals(*X, *Y, R_m, t_m, R_ab, t_ab)
    sp, sr = _robust_sigma(r_t, 1e-9), _robust_sigma(r_R, 1e-9)
    for _ in range(2):
        X, Y = _refine(R_m, t_m, R_ab, t_ab, X, Y, sp, sr, robust)
        r_t, r_R = _residuals(*X, *Y, R_m, t_m, R_ab, t_ab)
        sp, sr = _robust_sigma(r_t, 1e-9), _robust_sigma(r_R, 1e-9)

    def score(X_, Y_):
        a, b = _residuals(*X_, *Y_, R_m, t_m, R_ab, t_ab)
        z2 = np.sum((a / sp) ** 2, axis=1) + np.sum((b / sr) ** 2, axis=1)
        return z2

    z2 = score(X, Y)
    inlier = z2 <= _CHI2_6_999
    if robust and not np.all(inlier) and inlier.sum() >= 5:
        try:
            X2, Y2 = (lambda r: ((r[0], r[1]), (r[2], r[3])))(
                _opencv_handeye(R_m[inlier], t_m[inlier], R_ab[inlier], t_ab[inlier], cv_method)
            )
            X2, Y2 = _refine(R_m, t_m, R_ab, t_ab, X2, Y2, sp, sr, robust)
            if _huber_cost(score(X2, Y2)) < _huber_cost(z2):
                X, Y = X2, Y2
                r_t, r_R = _residuals(*X, *Y, R_m, t_m, R_ab, t_ab)
                sp, sr = _robust_sigma(r_t, 1e-9), _robust_sigma(r_R, 1e-9)
                z2 = score(X, Y)
                inlier = z2 <= _CHI2_6_999
        except GeometryError:
            pass
    # Gauss-Newton covariance of the 12 parameters from the inlier frames, residuals scaled to unit variance
    J = _jacobian(R_m[inlier], t_m[inlier], R_ab[inlier], t_ab[inlier], X, Y, sp, sr)
    JTJ = J.T @ J
    w = np.linalg.eigvalsh(JTJ)
    if not (w[0] > 1e-12 * w[-1]):
        raise GeometryError(
            "degenerate data for --align handeye: the refinement's normal equations are singular "
            "(part of the alignment is not fixed by these frames)"
        )
    sd = np.sqrt(np.clip(np.diag(np.linalg.inv(JTJ)), 0.0, None))
    warnings = []
    n_in = int(inlier.sum())
    if n_in < 0.5 * n:
        warnings.append(f"only {n_in} of {n} frames are inliers of the hand-eye fit: check the time association")
    return Alignment(
        method="handeye",
        reference=reference,
        R_a_ref=X[0],
        t_a_ref=X[1],
        R_bodyb_b=Y[0],
        t_bodyb_b=Y[1],
        source="estimated",
        n_frames=n,
        n_inliers=n_in,
        inlier=inlier,
        sigma_position_m=sp,
        sigma_rotation_rad=sr,
        std_rot_a_ref_rad=sd[0:3],
        std_t_a_ref_m=sd[3:6],
        std_rot_bodyb_b_rad=sd[6:9],
        std_t_bodyb_b_m=sd[9:12],
        rotation_spread_rad=spread,
        position_extent_m=extent,
        warnings=tuple(warnings),
    )


# --- position only -------------------------------------------------------------------------------


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid ``(R, t)`` minimising ``sum |dst_i - (R src_i + t)|^2`` (Umeyama 1991, eqs. 38-41, no scale).

    Args:
        src, dst: ``(N, 3)`` corresponding points, ``N >= 3``; points first, unlike evo's ``(3, N)``.

    Returns:
        ``(R (3, 3), t (3,))``, a proper rotation (never a reflection).

    Raises:
        ValueError: shapes that do not match or fewer than 3 points.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or src.shape[0] < 3:
        raise ValueError(f"umeyama: expected two (N, 3) arrays with N >= 3, got {src.shape} and {dst.shape}")
    mu_s = src.mean(axis=0)
    mu_d = dst.mean(axis=0)
    S = (dst - mu_d).T @ (src - mu_s) / src.shape[0]
    U, _, Vt = np.linalg.svd(S)
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1.0
    R = U @ D @ Vt
    return R, mu_d - R @ mu_s


def fit_umeyama(t_ref_bodyb: np.ndarray, t_ab: np.ndarray, *, reference: str = "world") -> Alignment:
    """``X`` from positions with correspondences, ``Y = I`` (evo's ``-a``).

    Args:
        t_ref_bodyb: ``(N, 3)`` the mocap body positions.
        t_ab: ``(N, 3)`` the estimated positions at the same times.
        reference: ``world`` or ``body_a``.

    Returns:
        An :class:`Alignment` (``method="umeyama"``).

    Raises:
        GeometryError: fewer than 3 frames, static or straight-line positions.
    """
    t_m = np.asarray(t_ref_bodyb, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    if t_m.shape[0] < 3:
        raise GeometryError(f"--align umeyama needs at least 3 associated frames, got {t_m.shape[0]}")
    ext = check_position_excitation(t_m, "rig B's mocap positions")
    R, t = umeyama(t_m, t_ab)
    r = np.linalg.norm(t_m @ R.T + t - t_ab, axis=1)
    return Alignment(
        method="umeyama",
        reference=reference,
        R_a_ref=R,
        t_a_ref=t,
        source="estimated",
        n_frames=int(t_m.shape[0]),
        n_inliers=int(t_m.shape[0]),
        sigma_position_m=float(np.sqrt(np.mean(r * r) / 3.0)),
        position_extent_m=ext,
        warnings=("position-only alignment: rig B's body frame is taken as its camera frame",),
    )


def _icp_from(R, t, tree, ref, est, trim, max_iter):
    """Trimmed point-to-point ICP from ``(R, t)``: ``(R, t, trimmed RMS distance, kept mask)``.

    It runs until the alignment stops moving (not until the cost first rises: with trimming the
    kept pairs change and the cost may rise for an iteration on the way to a better fit).
    """
    scale = max(float(np.linalg.norm(est - est.mean(axis=0), axis=1).max()), 1e-9)
    n_keep = max(3, int(math.ceil(trim * est.shape[0])))
    for _ in range(max_iter):
        d, j = tree.query((est - t) @ R)  # estimates in the reference frame: R^T (p - t)
        keep = np.argpartition(d, n_keep - 1)[:n_keep]
        R_new, t_new = umeyama(ref[j[keep]], est[keep])
        cos = np.clip((np.trace(R_new @ R.T) - 1.0) / 2.0, -1.0, 1.0)
        moved = math.acos(cos) * scale + float(np.linalg.norm(t_new - t))
        R, t = R_new, t_new
        if moved < 1e-9 * scale:
            break
    d, _ = tree.query((est - t) @ R)
    keep = d <= np.partition(d, n_keep - 1)[n_keep - 1]
    return R, t, float(np.sqrt(np.mean(d[keep] ** 2))), keep


def _proper_axes(pts: np.ndarray) -> np.ndarray:
    """Principal axes of a cloud as the columns of a rotation matrix (det +1)."""
    _, vt = position_extent(pts)
    U = vt.T.copy()
    if np.linalg.det(U) < 0:
        U[:, 2] *= -1
    return U


_FLIPS = (np.diag([1.0, 1, 1]), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]))


def _icp_starts(ref: np.ndarray, est: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Starting alignments: the estimates' principal axes onto those of the whole path and of every
    stretch of it (the estimates may cover part of the take) as long as theirs (first principal extent
    within -15 %, +18 %), with the four proper sign choices each."""
    Ue = _proper_axes(est)
    mu_e = est.mean(axis=0)
    e_est = position_extent(est)[0][0]
    ref = ref[:: max(1, ref.shape[0] // 400)]  # the stretches' axes need no more than a few hundred points
    m = ref.shape[0]
    stride = max(1, m // 16)
    windows = [(0, m)]
    for frac in np.arange(0.1, 0.96, 0.05):
        n = max(6, int(round(frac * m)))
        for lo in range(0, m - n + 1, stride):
            e = position_extent(ref[lo : lo + n])[0]
            if 0.85 * e_est <= e[0] <= 1.18 * e_est and e[1] > 1e-9:
                windows.append((lo, lo + n))
    if len(windows) > 41:  # at most 40 stretches, spread over lengths and positions
        windows = [windows[0]] + [windows[k] for k in np.linspace(1, len(windows) - 1, 40).astype(int)]
    starts = []
    for lo, hi in windows:
        w = ref[lo:hi]
        Uw = _proper_axes(w)
        for F in _FLIPS:
            R0 = Ue @ F @ Uw.T
            starts.append((R0, mu_e - R0 @ w.mean(axis=0)))
    return starts


def _displacement(fit_a, fit_b, est: np.ndarray) -> float:
    """RMS distance between where two alignments put the estimates in the reference frame."""
    a = (est - fit_a[1]) @ fit_a[0]
    b = (est - fit_b[1]) @ fit_b[0]
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def fit_icp(
    t_ref_path: np.ndarray,
    t_ab: np.ndarray,
    *,
    reference: str = "world",
    trim: float = 0.9,
    max_iter: int = 100,
    max_ref_points: int = 50_000,
    max_residual_fraction: float = 0.25,
) -> Alignment:
    """``X`` without correspondences: trimmed ICP of the estimated positions onto the mocap path; ``Y = I``.

    Many starts (:func:`_icp_starts`) run ten iterations; the best eight distinct ones run to
    convergence; the best of all is kept and checked: its residual must be small against the
    estimates' extent, and no other converged start may fit within 10 % while putting the
    estimates elsewhere (by more than five times the residual and 2 % of their extent).

    Args:
        t_ref_path: ``(M, 3)`` the mocap positions of rig B's body (the whole path, in time order).
        t_ab: ``(N, 3)`` the estimated positions (any order, no timestamps needed).
        reference: ``world`` or ``body_a``.
        trim: fraction of nearest pairs kept each iteration.
        max_iter: iterations of the final runs.
        max_ref_points: the path is subsampled to at most this many points.
        max_residual_fraction: the best fit is refused when its trimmed RMS residual exceeds
            this fraction of the estimates' second principal extent (no alignment found).

    Returns:
        An :class:`Alignment` (``method="icp"``).

    Raises:
        GeometryError: too few points, static or straight-line clouds, no fit
            close enough, or an ambiguous fit (a symmetric path, or one the
            estimates can slide along).
    """
    from scipy.spatial import cKDTree

    ref = np.asarray(t_ref_path, dtype=np.float64)
    est = np.asarray(t_ab, dtype=np.float64)
    if est.shape[0] < 6 or ref.shape[0] < 6:
        raise GeometryError(
            f"--align icp needs at least 6 estimated and 6 mocap positions, got {est.shape[0]} and {ref.shape[0]}"
        )
    ext = check_position_excitation(ref, "rig B's mocap positions")
    ext_est = check_position_excitation(est, "the estimated positions")
    if ref.shape[0] > max_ref_points:
        ref = ref[np.linspace(0, ref.shape[0] - 1, max_ref_points).astype(int)]
    tree = cKDTree(ref)
    quick = sorted(
        (_icp_from(R0, t0, tree, ref, est, trim, 15) for R0, t0 in _icp_starts(ref, est)), key=lambda f: f[2]
    )
    finalists = []
    for R, t, _, _ in quick:  # the best start of each distinct rotation, at most eight
        if all(float(rotation_distance(R, F[0])) > math.radians(5.0) for F in finalists):
            finalists.append((R, t))
        if len(finalists) == 8:
            break
    fits = sorted((_icp_from(R, t, tree, ref, est, trim, max_iter) for R, t in finalists), key=lambda f: f[2])
    R, t, cost, keep = fits[0]
    if cost > max_residual_fraction * ext_est[1]:
        raise GeometryError(
            f"--align icp found no alignment that fits: the best leaves {cost * 1e3:.0f} mm RMS between the "
            f"estimates and the mocap path, against an extent of {ext_est[1] * 1e3:.0f} mm across the estimates; "
            "do they cover the same stretch of the take? Use time correspondences (--align umeyama or handeye)"
        )
    for R2, t2, c2, _ in fits[1:]:  # another alignment that fits as well and puts the estimates elsewhere
        moved = _displacement((R, t), (R2, t2), est)
        if c2 <= 1.1 * cost + 1e-9 and moved > max(5.0 * cost, 0.02 * ext_est[0]):
            raise GeometryError(
                f"ambiguous --align icp: two alignments {math.degrees(float(rotation_distance(R, R2))):.0f} deg "
                f"apart, placing the estimates {moved * 1e3:.0f} mm apart, fit the path equally well ({cost:.3f} m "
                f"vs {c2:.3f} m RMS): the path is too symmetric, or the estimates can slide along it; use time "
                "correspondences (--align umeyama or handeye)"
            )
    return Alignment(
        method="icp",
        reference=reference,
        R_a_ref=R,
        t_a_ref=t,
        source="estimated",
        n_frames=int(est.shape[0]),
        n_inliers=int(keep.sum()),
        inlier=keep,
        sigma_position_m=cost / math.sqrt(3.0),
        position_extent_m=ext,
        warnings=("position-only alignment without correspondences: rig B's body frame is taken as its camera frame",),
    )


# --- files ---------------------------------------------------------------------------------------


def save_alignment(path: str | os.PathLike, alignment: Alignment, **provenance: object) -> Path:
    """Write an alignment as YAML (atomically), to be applied to another run with :func:`load_alignment`.

    Args:
        path: the file.
        alignment: the alignment.
        **provenance: what it was estimated from (written as text under ``estimated_from``).

    Returns:
        ``path``.
    """
    import yaml

    from markercl.io.files import atomic_write_text

    d = alignment.to_dict()
    doc = {
        "format": _FORMAT,
        "method": d["method"],
        "reference": d["reference"],
        "body_b": alignment.body_b,
        "body_a": alignment.body_a,
        "T_a_ref": d["T_a_ref"],
        "T_bodyb_b": d["T_bodyb_b"],
        "time_offset_s": alignment.time_offset_s,
        "fit": {
            k: d[k]
            for k in (
                "n_frames",
                "n_inliers",
                "sigma_position_mm",
                "sigma_rotation_deg",
                "std",
                "rotation_spread_deg",
                "position_extent_m",
                "warnings",
            )
        },
    }
    if provenance:
        doc["estimated_from"] = {k: str(v) for k, v in provenance.items()}
    head = (
        "# markercl alignment (docs/evaluation.md): T_ab(t) = T_a_ref * M(t) * T_bodyb_b,\n"
        "# M(t) = T_w_bodyb(t) (reference: world) or T_w_bodya(t)^-1 T_w_bodyb(t) (reference: body_a).\n"
    )
    return atomic_write_text(path, head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def _read_pose(p, doc, key):
    node = doc.get(key)
    if not isinstance(node, dict):
        raise InputFileError(p, "missing or not a mapping", key=key)
    try:
        if "matrix" in node:
            T = np.asarray(node["matrix"], dtype=np.float64)
            if T.shape != (4, 4):
                raise ValueError("matrix must be 4x4")
            R, t = T[:3, :3], T[:3, 3]
        else:
            q = np.asarray(node["quat_xyzw"], dtype=np.float64)
            t = np.asarray(node.get("t_m", node.get("t")), dtype=np.float64)
            if q.shape != (4,) or t.shape != (3,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0:
                raise ValueError("quat_xyzw must be 4 numbers, t_m 3 numbers")
            R = matrix_from_quat_xyzw(q)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(
            p, f"expected quat_xyzw: [qx, qy, qz, qw] and t_m: [x, y, z] (or matrix: 4x4): {exc}", key=key
        ) from None
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
        raise InputFileError(p, "not a rotation", key=key)
    return project_to_so3(R), t.astype(np.float64)


def load_alignment(path: str | os.PathLike, reference: str | None = None) -> Alignment:
    """Read an alignment written by :func:`save_alignment`, or a simulator's ``mocap_truth.yaml``.

    A ``mocap_truth.yaml`` (``markercl simulate``) holds the true ``T_a_w``,
    ``T_a_bodya`` and ``T_bodyb_b``: it gives the ``world`` alignment (or, with
    ``reference="body_a"`` or when rig A moves, the ``body_a`` one), to evaluate
    with the true transforms.

    Args:
        path: the file.
        reference: the reference the evaluation needs (``world`` or ``body_a``), or None.

    Returns:
        The :class:`Alignment` (``source`` ``file <path>``).

    Raises:
        InputFileError: missing file, not YAML, missing or malformed keys, or a
            reference the file cannot give.
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputFileError(p, "file not found")
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise InputFileError(p, f"not a YAML alignment file: {str(exc).splitlines()[0]}") from None
    if isinstance(doc, dict) and doc.get("format") != _FORMAT and "T_bodyb_b" in doc and "convention" in doc:
        return _from_mocap_truth(p, doc, reference)
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        raise InputFileError(p, f"not a markercl alignment file (expected 'format: {_FORMAT}')")
    ref = doc.get("reference", "world")
    if ref not in REFERENCES:
        raise InputFileError(p, f"expected one of {', '.join(REFERENCES)}, got {ref!r}", key="reference")
    R_X, t_X = _read_pose(p, doc, "T_a_ref")
    R_Y, t_Y = _read_pose(p, doc, "T_bodyb_b")
    method = str(doc.get("method", "handeye"))
    off = doc.get("time_offset_s", 0.0)
    return Alignment(
        method=method,
        reference=ref,
        R_a_ref=R_X,
        t_a_ref=t_X,
        R_bodyb_b=R_Y,
        t_bodyb_b=t_Y,
        source=f"file {p}",
        body_b=doc.get("body_b"),
        body_a=doc.get("body_a"),
        time_offset_s=float(off) if isinstance(off, (int, float)) else 0.0,
    )


def _from_mocap_truth(p: Path, doc: dict, reference: str | None) -> Alignment:
    if reference not in (None,) + REFERENCES:
        raise ValueError(f"reference must be one of {REFERENCES}")
    if reference is None:
        reference = "world" if doc.get("T_a_w") else "body_a"
    if reference == "world":
        if not doc.get("T_a_w"):
            raise InputFileError(
                p, "rig A moves in this simulation, so there is no fixed T_a_w: evaluate with --body-a", key="T_a_w"
            )
        R_X, t_X = _read_pose(p, doc, "T_a_w")
    else:
        R_X, t_X = _read_pose(p, doc, "T_a_bodya")
    R_Y, t_Y = _read_pose(p, doc, "T_bodyb_b")
    bodies = doc.get("bodies") if isinstance(doc.get("bodies"), dict) else {}
    off = doc.get("time_offset_s", 0.0)  # t_mocap = t_camera + time_offset_s, as --time-offset
    return Alignment(
        method="truth",
        reference=reference,
        R_a_ref=R_X,
        t_a_ref=t_X,
        R_bodyb_b=R_Y,
        t_bodyb_b=t_Y,
        source=f"file {p}",
        body_b=bodies.get("B"),
        body_a=bodies.get("A") if reference == "body_a" else None,
        time_offset_s=float(off) if isinstance(off, (int, float)) else 0.0,
    )
