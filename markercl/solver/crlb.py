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

import numpy as np

from markercl.solver.refinement import _spd_inverse, residuals
from markercl.solver.rigs import RigGeometry

__all__ = ["fisher_information", "pose_covariance", "rms_bounds"]


def fisher_information(R_ab, t_ab, rig_a: RigGeometry, rig_b: RigGeometry, model_a, model_b, sigma) -> np.ndarray:
    """(N, 6, 6) Fisher information at the poses ``R_ab`` (N, 3, 3), ``t_ab`` (N, 3).

    ``sigma`` scalar, (N, 2, 2) ``[image A/B, LED L/R]`` or broadcastable to it:
    noise std in the models' units (pixels for :class:`CameraModel`).
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    n = R_ab.shape[0]
    s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n, 2, 2))
    XB = np.stack([rig_b.L_m, rig_b.R_m], axis=1)
    XA = np.stack([rig_a.L_m, rig_a.R_m], axis=1)
    zeros = np.zeros((n, 2, 2))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        _, J = residuals(R_ab, t_ab, XB, XA, model_a, model_b, zeros, zeros, 1.0 / s[:, 0], 1.0 / s[:, 1],
                         jacobian=True)
    return np.swapaxes(J, 1, 2) @ J


def pose_covariance(R_ab, t_ab, rig_a, rig_b, model_a, model_b, sigma) -> np.ndarray:
    """(N, 6, 6) the Cramer-Rao bound ``F^-1`` at the given poses (NaN where singular)."""
    return _spd_inverse(fisher_information(R_ab, t_ab, rig_a, rig_b, model_a, model_b, sigma))


def rms_bounds(cov) -> tuple[float, float]:
    """``(position, orientation)`` RMS bounds over a batch of (N, 6, 6) covariances."""
    cov = np.asarray(cov, dtype=np.float64)
    pos = float(np.sqrt(np.mean(np.einsum("nii->n", cov[:, 3:, 3:]))))
    rot = float(np.sqrt(np.mean(np.einsum("nii->n", cov[:, :3, :3]))))
    return pos, rot
