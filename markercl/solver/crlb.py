"""Cramer-Rao bound of the mutual pose, from the same measurement model as the refinement.

With independent Gaussian noise of std ``sigma`` on each of the 8 measured
coordinates (raw pixels, or ray angles with :class:`BearingModel`), the
Fisher information of the pose is ``F = J^T J`` of the sigma-weighted
Jacobian of :func:`markercl.solver.refinement.residuals` at the true pose, and
any unbiased estimator has covariance at least ``F^-1``. The parameterisation
is the refinement's: left rotation vector in A, then translation in A
(radians, metres). The bound on the RMS position error over a set of
configurations is ``sqrt(mean(trace(C_tt)))``, on the RMS orientation angle
``sqrt(mean(trace(C_thth)))`` (``scripts/study_accuracy.py``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from markercl.solver.refinement import ProjectionModel, _spd_inverse, residuals
from markercl.solver.rigs import RigGeometry, as_geometry

if TYPE_CHECKING:
    from markercl.rig import Rig

__all__ = ["fisher_information", "pose_covariance", "rms_bounds", "closed_form_covariance"]


def fisher_information(
    R_ab: ArrayLike,
    t_ab: ArrayLike,
    rig_a: Rig | RigGeometry,
    rig_b: Rig | RigGeometry,
    model_a: ProjectionModel,
    model_b: ProjectionModel,
    sigma: ArrayLike,
) -> np.ndarray:
    """Fisher information ``J^T J`` of the sigma-weighted reprojection Jacobian at given poses.

    Args:
        R_ab: (N, 3, 3) poses of B in A (rotation).
        t_ab: (N, 3) translations (metres).
        rig_a, rig_b: the rigs (or their geometries, shared or one per pose).
        model_a, model_b: the projections of A's and B's images
            (:class:`~markercl.solver.refinement.CameraModel`, ``BearingModel``).
        sigma: noise std in the models' units (pixels for ``CameraModel``):
            scalar, (N, 2, 2) ``[image A/B, LED L/R]`` or broadcastable to it.

    Returns:
        (N, 6, 6) information matrices of ``(dtheta, dt)``.

    Convention:
        Left rotation vector in A, then translation in A (radians, metres;
        module docstring).
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    n = R_ab.shape[0]
    rig_a, rig_b = as_geometry(rig_a, n, "rig_a"), as_geometry(rig_b, n, "rig_b")
    s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n, 2, 2))
    XB = np.stack([rig_b.L_m, rig_b.R_m], axis=1)
    XA = np.stack([rig_a.L_m, rig_a.R_m], axis=1)
    zeros = np.zeros((n, 2, 2))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        _, J = residuals(
            R_ab, t_ab, XB, XA, model_a, model_b, zeros, zeros, 1.0 / s[:, 0], 1.0 / s[:, 1], jacobian=True
        )
    return np.swapaxes(J, 1, 2) @ J


def pose_covariance(
    R_ab: ArrayLike,
    t_ab: ArrayLike,
    rig_a: Rig | RigGeometry,
    rig_b: Rig | RigGeometry,
    model_a: ProjectionModel,
    model_b: ProjectionModel,
    sigma: ArrayLike,
) -> np.ndarray:
    """The Cramer-Rao bound ``F^-1`` at given poses.

    Args:
        R_ab, t_ab, rig_a, rig_b, model_a, model_b, sigma: as for :func:`fisher_information`.

    Returns:
        (N, 6, 6) covariances of ``(dtheta, dt)`` (radians, metres); NaN where
        the information is singular.
    """
    return _spd_inverse(fisher_information(R_ab, t_ab, rig_a, rig_b, model_a, model_b, sigma))


def rms_bounds(cov: ArrayLike) -> tuple[float, float]:
    """RMS error bounds over a set of configurations.

    Args:
        cov: (N, 6, 6) covariances of ``(dtheta, dt)``.

    Returns:
        ``(position, orientation)``: ``sqrt(mean(trace(C_tt)))`` in metres and
        ``sqrt(mean(trace(C_thth)))`` in radians.
    """
    cov = np.asarray(cov, dtype=np.float64)
    pos = float(np.sqrt(np.mean(np.einsum("nii->n", cov[:, 3:, 3:]))))
    rot = float(np.sqrt(np.mean(np.einsum("nii->n", cov[:, :3, :3]))))
    return pos, rot


def closed_form_covariance(
    uv_a: ArrayLike,
    uv_b: ArrayLike,
    rig_a: Rig,
    rig_b: Rig,
    R_ab: ArrayLike,
    t_ab: ArrayLike,
    sigma: ArrayLike,
    method: str = "exact",
    h_px: float = 1e-3,
) -> np.ndarray:
    """First-order covariance of a closed-form pose from pixel noise.

    The closed form is differentiated numerically with respect to the 8
    measured pixel coordinates (central differences of ``h_px`` pixels, all
    16 perturbations in one batched call) and ``J diag(sigma^2) J^T`` is
    returned in the refinement's parameterisation (left rotation vector in A,
    then translation). Unlike the Cramer-Rao bound this is the closed form's
    own spread: it uses 6 of the 8 coordinates (``scripts/study_accuracy.py``
    compares both with the Monte Carlo errors).

    Args:
        uv_a: (N, 2, 2) raw pixels in A's image of [B's L, B's R].
        uv_b: (N, 2, 2) raw pixels in B's image of [A's L, A's R].
        rig_a, rig_b: the rigs (their cameras turn the pixels into rays).
        R_ab, t_ab: (N, 3, 3), (N, 3) the closed-form pose at these pixels.
        sigma: pixel noise std, broadcastable to (N, 2, 2) ``[image A/B, LED L/R]``.
        method: the closed form (:data:`markercl.solver.closedform.METHODS`).
        h_px: the finite-difference step (pixels).

    Returns:
        (N, 6, 6) covariances of ``(dtheta, dt)`` (radians, metres).
    """
    from markercl.geometry import so3_log
    from markercl.solver.closedform import closed_form

    uv_a = np.asarray(uv_a, dtype=np.float64)
    uv_b = np.asarray(uv_b, dtype=np.float64)
    n = uv_a.shape[0]
    s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n, 2, 2))
    # 16 perturbed copies: coordinate k = (image, LED, axis), sign +-
    ka = np.zeros((16, n, 2, 2))
    kb = np.zeros((16, n, 2, 2))
    for k in range(8):
        img, led, ax = k // 4, (k // 2) % 2, k % 2
        for j, sgn in enumerate((1.0, -1.0)):
            (ka if img == 0 else kb)[2 * k + j, :, led, ax] = sgn * h_px
    pa = (uv_a[None] + ka).reshape(-1, 2, 2)
    pb = (uv_b[None] + kb).reshape(-1, 2, 2)
    res = closed_form(rig_a.camera.rays_from_pixels(pa), rig_b.camera.rays_from_pixels(pb), rig_a, rig_b, method)
    H = res.hypotheses
    t_ref = np.tile(np.asarray(t_ab, dtype=np.float64), (16, 1))
    R_ref = np.tile(np.asarray(R_ab, dtype=np.float64), (16, 1, 1))
    with np.errstate(invalid="ignore"):
        d = np.linalg.norm(H.t_ab - t_ref[:, None], axis=-1)
    d = np.where(H.valid, d, np.inf)
    pick = np.argmin(d, axis=1)
    rows = np.arange(pick.size)
    Rp, tp = H.R_ab[rows, pick], H.t_ab[rows, pick]
    delta = np.concatenate([so3_log(Rp @ np.swapaxes(R_ref, 1, 2)), tp - t_ref], axis=1).reshape(16, n, 6)
    J = (delta[0::2] - delta[1::2]) / (2.0 * h_px)  # (8, N, 6): d pose / d coordinate k
    w = np.stack([s[:, k // 4, (k // 2) % 2] for k in range(8)])  # (8, N) sigma per coordinate
    Jw = J * w[..., None]
    return np.einsum("kni,knj->nij", Jw, Jw)
