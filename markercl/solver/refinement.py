"""Levenberg-Marquardt refinement of the mutual pose on all four LED observations.

Measurement model (exact rig geometry, camera offsets included):

* in A's image, B's LED ``X_b`` (``L_B``, ``R_B``, B's frame) appears at
  ``pi_A(R_ab X_b + t_ab)``;
* in B's image, A's LED ``X_a`` appears at ``pi_B(R_ab^T (X_a - t_ab))``;

``pi`` is the camera's projection to raw pixels
(:meth:`markercl.camera.Camera.pixels_from_rays`, distortion included) or,
for ideal bearings, the gnomonic projection about each measured ray
(:class:`BearingModel`, residual in radians). The cost is the sum over the
8 measured coordinates of ``((predicted - measured) / sigma)^2``.

Parameterisation (also of the covariance): a left perturbation in A's
frame, ``R_ab <- exp([dtheta]x) R_ab``, ``t_ab <- t_ab + dt``, with the
6-vector ``(dtheta, dt)`` (radians, metres). The covariance returned is
``(J^T J)^-1`` of the sigma-weighted Jacobian, the Cramer-Rao bound of this
model at the estimate (:mod:`markercl.solver.crlb`).

Jacobian (rows per observed point, ``G = d pi / d X`` the 2x3 projection
Jacobian): A's image ``[p x g, g]`` for each row ``g`` of ``G``, with
``p = R_ab X_b``; B's image ``[h x q, -h]`` with ``q = X_a - t_ab`` and
``h = R_ab g``. Tested against central finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import ArrayLike

from markercl.geometry import so3_exp
from markercl.solver import _vec as V
from markercl.solver.rigs import RigGeometry, as_geometry

if TYPE_CHECKING:
    from markercl.camera import Camera
    from markercl.rig import Rig

__all__ = [
    "refine",
    "RefineResult",
    "ProjectionModel",
    "CameraModel",
    "BearingModel",
    "residuals",
    "MAX_ITER",
    "TOL",
]

MAX_ITER = 20
# A step whose squared Mahalanobis length d^T (J^T J) d is below TOL (shorter than 1% of the
# standard deviation) is taken without re-evaluating and ends the iteration: Gauss-Newton's
# next step would be of the order of 1e-6 standard deviations (scripts/study_accuracy.py).
TOL = 1e-4
LAMBDA0 = 1e-6  # initial Marquardt damping (relative to diag(J^T J)): Gauss-Newton in practice


class ProjectionModel(Protocol):
    """What the refinement needs of a projection: points in a camera frame to measurement coordinates.

    :class:`CameraModel` (raw pixels) and :class:`BearingModel` (ray angles)
    implement it.
    """

    def __call__(self, X: np.ndarray, jacobian: bool) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """(N, 2, 3) points to (N, 2, 2) coordinates, with ``jacobian`` also (N, 2, 2, 3) derivatives."""
        ...

    def take(self, idx: np.ndarray) -> ProjectionModel:
        """The model of some batch rows (itself where the model is shared)."""
        ...


class CameraModel:
    """Raw-pixel projection through a :class:`markercl.camera.Camera` (shared by the whole batch).

    Args:
        camera: the camera whose image the observations are in.
    """

    def __init__(self, camera: Camera) -> None:
        self.camera = camera

    def __call__(self, X: np.ndarray, jacobian: bool) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """:meth:`markercl.camera.Camera.pixels_from_rays` of (..., 3) points (NaN outside the model's domain)."""
        return self.camera.pixels_from_rays(X, jacobian=jacobian)

    def take(self, idx: np.ndarray) -> CameraModel:
        """Itself: one camera serves every row."""
        return self


class BearingModel:
    """Ideal bearing measurements: gnomonic coordinates about the measured rays.

    ``rays`` (N, 2, 3) measured unit rays; the "observation" is (0, 0) for
    every ray and the residual of a predicted point ``X`` is
    ``(e1.X, e2.X) / (m.X)`` (radians to first order), ``e1, e2`` an
    orthonormal basis perpendicular to the measured ray ``m``.

    Args:
        rays: (N, 2, 3) the measured rays (need not be unit).
    """

    def __init__(self, rays: ArrayLike) -> None:
        m = np.asarray(rays, dtype=np.float64)
        m = m / np.linalg.norm(m, axis=-1, keepdims=True)
        helper = np.where(np.abs(m[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        e1 = np.cross(m, helper)
        e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
        e2 = np.cross(m, e1)
        self.m, self.e1, self.e2 = m, e1, e2

    def __call__(self, X: np.ndarray, jacobian: bool) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Gnomonic coordinates (N, 2, 2) of points (N, 2, 3) about the measured rays; NaN behind them."""
        z = np.sum(self.m * X, axis=-1)
        zs = np.where(z > 0, z, np.nan)
        x = np.sum(self.e1 * X, axis=-1) / zs
        y = np.sum(self.e2 * X, axis=-1) / zs
        uv = np.stack([x, y], axis=-1)
        if not jacobian:
            return uv
        J = np.stack(
            [(self.e1 - x[..., None] * self.m) / zs[..., None], (self.e2 - y[..., None] * self.m) / zs[..., None]],
            axis=-2,
        )
        return uv, J

    def take(self, idx: np.ndarray) -> BearingModel:
        """The model of batch rows ``idx``."""
        out = BearingModel.__new__(BearingModel)
        out.m, out.e1, out.e2 = self.m[idx], self.e1[idx], self.e2[idx]
        return out

    @property
    def observation(self) -> np.ndarray:
        """(N, 2, 2) zeros: what every measured ray observes in its own gnomonic coordinates."""
        return np.zeros(self.m.shape[:-1] + (2,))


@dataclass(frozen=True, eq=False)
class RefineResult:
    """Refined poses of a batch (see :func:`refine`).

    Attributes:
        R_ab: (N, 3, 3) refined rotations.
        t_ab: (N, 3) refined translations (metres).
        cost: (N,) the sigma-weighted sum of squares at the returned pose.
        residual: (N,) RMS residual over the 8 coordinates (pixels; radians
            for :class:`BearingModel`).
        covariance: (N, 6, 6) of ``(dtheta, dt)`` (module docstring).
        iterations: (N,) steps taken.
        converged: (N,) bool, the last step was below the tolerance.
        finite: (N,) bool; False: the start could not be evaluated (e.g. an
            LED behind a camera), the pose is then NaN.
    """

    R_ab: np.ndarray
    t_ab: np.ndarray
    cost: np.ndarray
    residual: np.ndarray
    covariance: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    finite: np.ndarray


def _cross_last(a, b):
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def residuals(
    R_ab: np.ndarray,
    t_ab: np.ndarray,
    XB: np.ndarray,
    XA: np.ndarray,
    model_a: ProjectionModel,
    model_b: ProjectionModel,
    obs_a: np.ndarray,
    obs_b: np.ndarray,
    w_a: np.ndarray,
    w_b: np.ndarray,
    jacobian: bool = True,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Weighted reprojection residuals of the four LED observations and their Jacobian.

    Args:
        R_ab, t_ab: (N, 3, 3), (N, 3) poses of B in A.
        XB: (N|1, 2, 3) B's LEDs [L, R] in B's frame (metres).
        XA: (N|1, 2, 3) A's LEDs in A's frame.
        model_a, model_b: the projections of A's and B's images.
        obs_a: (N, 2, 2) measured in A's image (of B's LEDs).
        obs_b: (N, 2, 2) measured in B's image (of A's LEDs).
        w_a, w_b: (N|1, 2) weights ``1 / sigma`` per LED.
        jacobian: also return the Jacobian.

    Returns:
        (N, 8) residuals ``(predicted - measured) * w``, rows A's image
        L(u, v), R(u, v), then B's image; with ``jacobian`` also their
        (N, 8, 6) derivative with respect to ``(dtheta, dt)`` (module docstring).
    """
    RT = np.swapaxes(R_ab, 1, 2)
    p = XB @ RT  # (N, 2, 3): rows R_ab X_b
    P = p + t_ab[:, None, :]
    q = XA - t_ab[:, None, :]
    Q = q @ R_ab  # rows R_ab^T (X_a - t_ab)
    n = R_ab.shape[0]
    if jacobian:
        uva, Ga = model_a(P, True)
        uvb, Gb = model_b(Q, True)
    else:
        uva = model_a(P, False)
        uvb = model_b(Q, False)
    r = np.empty((n, 8))
    r[:, :4] = ((uva - obs_a) * w_a[..., None]).reshape(n, 4)
    r[:, 4:] = ((uvb - obs_b) * w_b[..., None]).reshape(n, 4)
    if not jacobian:
        return r
    J = np.empty((n, 8, 6))
    Ga = Ga * w_a[..., None, None]
    Gb = Gb * w_b[..., None, None]
    J[:, :4, :3] = _cross_last(p[:, :, None, :], Ga).reshape(n, 4, 3)
    J[:, :4, 3:] = Ga.reshape(n, 4, 3)
    h = Gb.reshape(n, 4, 3) @ RT  # rows h^T = g^T R^T
    J[:, 4:, :3] = _cross_last(h, np.repeat(q, 2, axis=1))
    J[:, 4:, 3:] = -h
    return r, J


def _eval(R, t, D, jacobian):
    out = residuals(
        R,
        t,
        D["XB"],
        D["XA"],
        D["model_a"],
        D["model_b"],
        D["obs_a"],
        D["obs_b"],
        D["w_a"],
        D["w_b"],
        jacobian=jacobian,
    )
    r = out[0] if jacobian else out
    with np.errstate(invalid="ignore", over="ignore"):
        cost = np.einsum("ni,ni->n", r, r)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    return (r, out[1], cost) if jacobian else (r, cost)


def _take(D, idx):
    out = {}
    for k, v in D.items():
        if k.startswith("model"):
            out[k] = v.take(idx)
        elif v.shape[0] == 1:
            out[k] = v
        else:
            out[k] = v[idx]
    return out


CHUNK = 8192  # rows per block (see markercl.solver.closedform.CHUNK)


def refine(
    R_ab: ArrayLike,
    t_ab: ArrayLike,
    obs_a: ArrayLike,
    obs_b: ArrayLike,
    rig_a: Rig | RigGeometry,
    rig_b: Rig | RigGeometry,
    model_a: ProjectionModel,
    model_b: ProjectionModel,
    w_a: ArrayLike,
    w_b: ArrayLike,
    *,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
) -> RefineResult:
    """Levenberg-Marquardt on the four observations, from given starting poses.

    Rows that converge leave the batch, so the cost follows the slowest rows
    only where they are. Batches are processed in blocks of CHUNK rows.

    Args:
        R_ab, t_ab: (N, 3, 3), (N, 3) starting poses of B in A.
        obs_a, obs_b: (N, 2, 2) measured pixels (or the models' observations).
        rig_a, rig_b: :class:`markercl.rig.Rig` or :class:`RigGeometry` (shared or one per problem).
        model_a, model_b: projections (:class:`CameraModel`, :class:`BearingModel`).
        w_a, w_b: (N|1, 2) ``1 / sigma`` per LED observation.
        max_iter: at most this many steps per pose.
        tol: a step whose squared Mahalanobis length is below ``tol`` is taken and
            ends the row (default 1e-4: a step under 1% of the standard deviation;
            the step after it would be ~1e-6 of it). Pass e.g. 1e-24 to iterate to
            machine precision.

    Returns:
        :class:`RefineResult`; poses that cannot be evaluated at the start
        come back NaN with ``finite = False``.

    Raises:
        ValueError: a rig geometry of another batch size.

    Convention:
        Covariance of the left perturbation ``(dtheta, dt)`` in A's frame
        (module docstring; ``docs/conventions.md``, "Poses").
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    n = R_ab.shape[0]
    rig_a, rig_b = as_geometry(rig_a, n, "rig_a"), as_geometry(rig_b, n, "rig_b")
    if n <= CHUNK:
        return _refine_block(R_ab, t_ab, obs_a, obs_b, rig_a, rig_b, model_a, model_b, w_a, w_b, max_iter, tol)
    obs_a, obs_b = np.asarray(obs_a, dtype=np.float64), np.asarray(obs_b, dtype=np.float64)
    w_a = np.broadcast_to(np.asarray(w_a, dtype=np.float64), (n, 2))
    w_b = np.broadcast_to(np.asarray(w_b, dtype=np.float64), (n, 2))
    parts = []
    for start in range(0, n, CHUNK):
        blk = slice(start, min(start + CHUNK, n))
        idx = np.arange(blk.start, blk.stop)
        parts.append(
            _refine_block(
                R_ab[blk],
                t_ab[blk],
                obs_a[blk],
                obs_b[blk],
                rig_a.take(blk),
                rig_b.take(blk),
                model_a.take(idx),
                model_b.take(idx),
                w_a[blk],
                w_b[blk],
                max_iter,
                tol,
            )
        )
    return RefineResult(
        **{
            f: np.concatenate([getattr(p, f) for p in parts])
            for f in ("R_ab", "t_ab", "cost", "residual", "covariance", "iterations", "converged", "finite")
        }
    )


def _refine_block(R_ab, t_ab, obs_a, obs_b, rig_a, rig_b, model_a, model_b, w_a, w_b, max_iter, tol):
    R_ab = np.array(R_ab, dtype=np.float64)
    t_ab = np.array(t_ab, dtype=np.float64)
    n = R_ab.shape[0]
    XB = np.stack([rig_b.L_m, rig_b.R_m], axis=1)
    XA = np.stack([rig_a.L_m, rig_a.R_m], axis=1)
    D = dict(
        XB=XB,
        XA=XA,
        model_a=model_a,
        model_b=model_b,
        obs_a=np.asarray(obs_a, dtype=np.float64),
        obs_b=np.asarray(obs_b, dtype=np.float64),
        w_a=np.broadcast_to(np.asarray(w_a, dtype=np.float64), (n, 2)) if np.ndim(w_a) < 2 else np.asarray(w_a),
        w_b=np.broadcast_to(np.asarray(w_b, dtype=np.float64), (n, 2)) if np.ndim(w_b) < 2 else np.asarray(w_b),
    )
    out_R = np.full((n, 3, 3), np.nan)
    out_t = np.full((n, 3), np.nan)
    out_JTJ = np.full((n, 6, 6), np.nan)
    out_it = np.zeros(n, dtype=np.int64)
    out_conv = np.zeros(n, dtype=bool)
    good0 = np.all(np.isfinite(R_ab), axis=(1, 2)) & np.all(np.isfinite(t_ab), axis=1)
    idx = np.flatnonzero(good0)
    if idx.size:
        Ds = _take(D, idx) if idx.size < n else D
        R, t = R_ab[idx], t_ab[idx]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            r, J, cost = _eval(R, t, Ds, True)
        ok = np.isfinite(cost)
        idx, R, t, r, J, cost = idx[ok], R[ok], t[ok], r[ok], J[ok], cost[ok]
        Ds = _take(Ds, np.flatnonzero(ok)) if not np.all(ok) else Ds
        lam = np.full(idx.size, LAMBDA0)
        it = 0
        while idx.size:
            it += 1
            JT = np.swapaxes(J, 1, 2)
            JTJ = JT @ J
            g = (JT @ r[..., None])[..., 0]
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                # (J^T J + lam diag(J^T J)) delta = -J^T r by a batched Cholesky (component layout)
                # a copy (for one row the transpose is already contiguous and would be a view of JTJ:
                # the damping would leak into the covariance of a row left alone in its block)
                As = JTJ.transpose(1, 2, 0).copy()
                gs = np.ascontiguousarray(g.T)
                damp = lam * np.maximum(np.stack([As[i, i] for i in range(6)]), 1e-300)
                for i in range(6):
                    As[i, i] += damp[i]
                ds = -V.cholesky_solve_soa(V.cholesky_soa(As), gs)
                # delta^T J^T J delta = -delta^T g - lam delta^T diag delta
                m2 = -np.sum(ds * gs, axis=0) - np.sum(damp * ds * ds, axis=0)
                delta = ds.T
                R_new = so3_exp(delta[:, :3]) @ R
                t_new = t + delta[:, 3:]
            # a step below tolerance is taken and ends the row (its residual is evaluated at the end)
            tiny = np.isfinite(m2) & (m2 < tol)
            if np.any(tiny):
                rows = idx[tiny]
                out_R[rows], out_t[rows], out_JTJ[rows] = R_new[tiny], t_new[tiny], JTJ[tiny]
                out_it[rows] = it
                out_conv[rows] = True
            sub = np.flatnonzero(~tiny)
            if sub.size == 0:
                break
            Dr = _take(Ds, sub) if sub.size < idx.size else Ds
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                r2, J2, cost2 = _eval(R_new[sub], t_new[sub], Dr, True)
            acc = cost2 <= cost[sub] * (1.0 + 1e-12)
            # accepted steps move on; rejected ones raise the damping and retry from the old point
            Rk, tk, rk, Jk, ck, lk = R[sub], t[sub], r[sub], J[sub], cost[sub], lam[sub]
            Rk[acc], tk[acc], rk[acc], Jk[acc], ck[acc] = R_new[sub][acc], t_new[sub][acc], r2[acc], J2[acc], cost2[acc]
            lk = np.where(acc, np.maximum(lk * 0.1, 1e-12), lk * 10.0)
            fin = (lk > 1e12) | (it >= max_iter)
            if np.any(fin):
                rows = idx[sub][fin]
                out_R[rows], out_t[rows] = Rk[fin], tk[fin]
                out_JTJ[rows] = np.swapaxes(Jk[fin], 1, 2) @ Jk[fin]
                out_it[rows] = it
            keep = ~fin
            idx = idx[sub][keep]
            Ds = _take(Dr, np.flatnonzero(keep)) if not np.all(keep) else Dr
            R, t, r, J, cost, lam = Rk[keep], tk[keep], rk[keep], Jk[keep], ck[keep], lk[keep]
    # final cost and unweighted RMS residual at the returned poses
    out_cost = np.full(n, np.inf)
    resid = np.full(n, np.nan)
    rows = np.flatnonzero(np.all(np.isfinite(out_t), axis=1))
    if rows.size:
        Df = _take(D, rows) if rows.size < n else D
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            rf, cf = _eval(out_R[rows], out_t[rows], Df, False)
            w = np.concatenate([np.repeat(Df["w_a"], 2, axis=1), np.repeat(Df["w_b"], 2, axis=1)], axis=1)
            resid[rows] = np.sqrt(np.mean((rf / w) ** 2, axis=1))
        out_cost[rows] = cf
    finite = np.isfinite(out_cost)
    out_R[~finite] = np.nan
    out_t[~finite] = np.nan
    resid[~finite] = np.nan
    cov = _spd_inverse(out_JTJ)
    cov[~finite] = np.nan
    return RefineResult(
        R_ab=out_R,
        t_ab=out_t,
        cost=out_cost,
        residual=resid,
        covariance=cov,
        iterations=out_it,
        converged=out_conv & finite,
        finite=finite,
    )


def _spd_inverse(A):
    """Inverse of symmetric positive definite (N, 6, 6) matrices (batched Cholesky); NaN where singular."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        As = np.ascontiguousarray(np.asarray(A, dtype=np.float64).transpose(1, 2, 0))
        C = V.cholesky_inverse_soa(V.cholesky_soa(As))
        return np.ascontiguousarray(C.transpose(2, 0, 1))
