"""From raw LED pixels to the refined pose of rig B in rig A, with status and covariance.

``solve`` = pixels -> calibrated rays (``Camera.rays_from_pixels``, exact
undistortion) -> every closed-form candidate (:func:`closed_form`) ->
Levenberg-Marquardt on the reprojection error of the four LED observations
in raw pixels for every candidate (:mod:`markercl.solver.refinement`) -> the
candidate with the smallest refined residual, its 6x6 covariance and a
status per pose.

Convention (``docs/conventions.md``): ``uv_a`` (N, 2, 2) raw pixels in A's
image of [B's L, B's R], ``uv_b`` (N, 2, 2) in B's image of [A's L, A's R];
the result is ``X_a = R_ab X_b + t_ab``. The covariance is that of the
6-vector ``(dtheta, dt)``: a left rotation-vector perturbation in A's frame,
``R_true = exp([dtheta]x) R_ab``, then the translation error ``t_true - t_ab``
in A's frame (radians, metres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from markercl.geometry import quat_xyzw_from_matrix
from markercl.solver.closedform import MAX_BETA_RAD, ClosedFormResult, Hypotheses, closed_form
from markercl.solver.refinement import CameraModel
from markercl.solver.refinement import refine as _refine
from markercl.solver.rigs import RigGeometry

if TYPE_CHECKING:
    from markercl.rig import Rig

__all__ = ["solve", "MutualPoseResult", "PoseResult", "as_pixel_pairs", "as_sigma"]

MIN_SEPARATION_PX = 2.0  # LED images closer than this (pixels) are one blob: degenerate
MAX_RESIDUAL_PX = 3.0  # RMS reprojection residual above this: the observations do not fit one pose
MAX_REL_SIGMA = 0.1  # predicted position std above this fraction of the range: ill-conditioned


@dataclass(frozen=True, eq=False)
class MutualPoseResult:
    """The pose of B in A for a batch of observation pairs (see :func:`solve`).

    Shapes (N = batch size):

    * ``R_ab`` (N, 3, 3), ``t_ab`` (N, 3): the pose, ``X_a = R_ab X_b + t_ab``;
      NaN exactly where ``status`` is not in
      :data:`markercl.solver.status.FINITE_POSE`.
    * ``status`` (N,) str, ``detail`` (N,) str (human-readable reason, "" for ok).
    * ``residual_px`` (N,): RMS reprojection residual over the 8 coordinates (pixels).
    * ``covariance`` (N, 6, 6): of ``(dtheta, dt)`` (module docstring), from ``sigma_px``.
    * ``iterations`` (N,): refinement steps of the chosen candidate.
    * ``hypotheses``: every candidate after refinement (``score`` = residual_px), best first.
    * ``closed_form``: the closed-form result (candidates before refinement).
    * ``R_ab_init``, ``t_ab_init``: the closed-form pose the chosen candidate started from.
    * ``rays_a``, ``rays_b`` (N, 2, 3): the calibrated rays; ``sigma_px`` (N, 2, 2)
      ``[image A/B, LED L/R]``.
    """

    R_ab: np.ndarray
    t_ab: np.ndarray
    status: np.ndarray
    detail: np.ndarray
    residual_px: np.ndarray
    covariance: np.ndarray
    iterations: np.ndarray
    hypotheses: Hypotheses
    closed_form: ClosedFormResult
    R_ab_init: np.ndarray
    t_ab_init: np.ndarray
    rays_a: np.ndarray
    rays_b: np.ndarray
    sigma_px: np.ndarray

    @property
    def n(self) -> int:
        """The batch size N."""
        return int(self.status.shape[0])

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool: status ``"ok"``."""
        return self.status == "ok"

    @property
    def quat_xyzw(self) -> np.ndarray:
        """(N, 4) ``qx, qy, qz, qw`` of ``R_ab`` (``qw >= 0``; NaN rows stay NaN)."""
        q = np.full((self.n, 4), np.nan)
        f = np.all(np.isfinite(self.R_ab), axis=(1, 2))
        if np.any(f):
            q[f] = quat_xyzw_from_matrix(self.R_ab[f])
        return q

    @property
    def sigma_position(self) -> np.ndarray:
        """(N,) ``sqrt(trace)`` of the translation block (metres)."""
        return np.sqrt(np.einsum("nii->n", self.covariance[:, 3:, 3:]))

    @property
    def sigma_rotation(self) -> np.ndarray:
        """(N,) ``sqrt(trace)`` of the rotation block (radians)."""
        return np.sqrt(np.einsum("nii->n", self.covariance[:, :3, :3]))

    def row(self, i: int) -> PoseResult:
        """Batch row ``i`` as a :class:`PoseResult` (views of this result's arrays, no batch axis)."""
        i = range(self.n)[i]  # a negative index counts from the end; out of range raises IndexError
        rows = slice(i, i + 1)
        return PoseResult(
            R_ab=self.R_ab[i],
            t_ab=self.t_ab[i],
            status=str(self.status[i]),
            detail=str(self.detail[i]),
            residual_px=float(self.residual_px[i]),
            covariance=self.covariance[i],
            iterations=int(self.iterations[i]),
            hypotheses=self.hypotheses.take(rows),
            closed_form=self.closed_form.take(rows),
            R_ab_init=self.R_ab_init[i],
            t_ab_init=self.t_ab_init[i],
            rays_a=self.rays_a[i],
            rays_b=self.rays_b[i],
            sigma_px=self.sigma_px[i],
        )


@dataclass(frozen=True, eq=False)
class PoseResult:
    """The pose of B in A from one observation pair: a row of :class:`MutualPoseResult` without the
    batch axis (:func:`markercl.solver.solve_one`, :meth:`MutualPoseResult.row`).

    Attributes:
        R_ab: (3, 3) the pose's rotation, ``X_a = R_ab X_b + t_ab``; NaN exactly where ``status``
            is not in :data:`markercl.solver.status.FINITE_POSE` (and so is ``t_ab``).
        t_ab: (3,) the position of B's camera in A's frame (metres).
        status: one of :data:`markercl.solver.status.STATUSES`.
        detail: human-readable reason ("" for ok).
        residual_px: RMS reprojection residual over the 8 coordinates (pixels; NaN without a pose).
        covariance: (6, 6) of ``(dtheta, dt)`` (module docstring), from ``sigma_px``.
        iterations: refinement steps of the chosen candidate.
        hypotheses: every candidate after refinement, best first, batch size 1.
        closed_form: the closed-form result (candidates before refinement), batch size 1.
        R_ab_init: (3, 3) the closed-form rotation the chosen candidate started from.
        t_ab_init: (3,) the closed-form translation it started from.
        rays_a: (2, 3) A's calibrated rays to [B's L, B's R].
        rays_b: (2, 3) B's rays to [A's L, A's R].
        sigma_px: (2, 2) pixel noise ``[image A/B, LED L/R]``.
    """

    R_ab: np.ndarray
    t_ab: np.ndarray
    status: str
    detail: str
    residual_px: float
    covariance: np.ndarray
    iterations: int
    hypotheses: Hypotheses
    closed_form: ClosedFormResult
    R_ab_init: np.ndarray
    t_ab_init: np.ndarray
    rays_a: np.ndarray
    rays_b: np.ndarray
    sigma_px: np.ndarray

    @property
    def ok(self) -> bool:
        """Status ``"ok"``."""
        return self.status == "ok"

    @property
    def n_hypotheses(self) -> int:
        """The number of distinct candidates left after refinement."""
        return int(np.count_nonzero(self.hypotheses.valid[0]))

    @property
    def quat_xyzw(self) -> np.ndarray:
        """(4,) ``qx, qy, qz, qw`` of ``R_ab`` (``qw >= 0``; NaN without a pose)."""
        if not np.all(np.isfinite(self.R_ab)):
            return np.full(4, np.nan)
        return quat_xyzw_from_matrix(self.R_ab)

    @property
    def sigma_position(self) -> float:
        """``sqrt(trace)`` of the translation block (metres)."""
        return float(np.sqrt(np.trace(self.covariance[3:, 3:])))

    @property
    def sigma_rotation(self) -> float:
        """``sqrt(trace)`` of the rotation block (radians)."""
        return float(np.sqrt(np.trace(self.covariance[:3, :3])))


def as_pixel_pairs(uv: ArrayLike, name: str) -> np.ndarray:
    """LED pixels of one image as a batch.

    Args:
        uv: (N, 2, 2) or (2, 2) pixels ``[LED L/R, u/v]``.
        name: the argument's name, for the error message.

    Returns:
        (N, 2, 2) float64 (N = 1 for (2, 2) input).

    Raises:
        ValueError: any other shape.
    """
    a = np.asarray(uv, dtype=np.float64)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != (2, 2):
        raise ValueError(f"{name}: expected shape (N, 2, 2) or (2, 2) [LED L/R, u/v], got {np.shape(uv)}")
    return a


def as_sigma(sigma_px: ArrayLike, n: int) -> np.ndarray:
    """Pixel noise of every observation of a batch.

    Args:
        sigma_px: std in pixels, a scalar, (N,), (2, 2) or (N, 2, 2) ``[image A/B, LED L/R]``.
        n: the batch size N.

    Returns:
        (N, 2, 2) float64 (a read-only broadcast view where the input broadcasts).

    Raises:
        ValueError: another shape, shape (2,) when N is 2 (ambiguous), or a
            value that is not finite and positive.
    """
    s = np.asarray(sigma_px, dtype=np.float64)
    if s.ndim == 1 and s.shape[0] == n and n != 2:
        s = s[:, None, None]
    elif s.ndim == 1 and s.shape[0] == n:
        raise ValueError("sigma_px of shape (2,) is ambiguous; pass a scalar, (N, 1, 1), (2, 2) or (N, 2, 2)")
    try:
        s = np.broadcast_to(s, (n, 2, 2))
    except ValueError:
        raise ValueError(
            f"sigma_px: expected a scalar, (N,), (2, 2) or (N, 2, 2) [image A/B, LED L/R]; "
            f"got shape {np.shape(sigma_px)} for N = {n}"
        ) from None
    if not (np.all(np.isfinite(s)) and np.all(s > 0)):
        raise ValueError("sigma_px must be finite and positive")
    return s


# --------------------------------------------------------------- status details
# (one wording for the batched and the one-pose paths)
def _detail_separation(sep_a: float, sep_b: float, limit_px: float) -> str:
    """Why a pose is ``degenerate``: the closer pair of LED images and the limit."""
    which = "A" if sep_a <= sep_b else "B"
    return f"LED images {min(sep_a, sep_b):.2f} px apart in {which}'s image (limit {limit_px:g} px)"


_DETAIL_LOST = "the closed-form pose puts an LED outside a camera's model domain"


def _detail_ill_conditioned(sigma_pos: float, range_m: float, max_rel_sigma: float) -> str:
    """Why a refined pose is ``ill_conditioned``."""
    return f"predicted position std {sigma_pos:.3g} m at range {range_m:.3g} m (limit {max_rel_sigma:g} of the range)"


def _detail_not_converged(iterations: int) -> str:
    """Why a refined pose is ``not_converged``."""
    return f"refinement stopped after {iterations} steps"


def _detail_inconsistent(residual_px: float, max_residual_px: float) -> str:
    """Why a refined pose is ``inconsistent``."""
    return f"RMS residual {residual_px:.3g} px (limit {max_residual_px:g} px)"


# ------------------------------------------------------------------------- solve
def _pixel_residual(R, t, uv_a, uv_b, rig_a, rig_b, ga, gb):
    """RMS reprojection residual (N,) of given poses; NaN where a point does not project."""
    from markercl.solver.refinement import residuals

    n = R.shape[0]
    XB = np.stack([gb.L_m, gb.R_m], axis=1)
    XA = np.stack([ga.L_m, ga.R_m], axis=1)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        r = residuals(
            R,
            t,
            XB,
            XA,
            CameraModel(rig_a.camera),
            CameraModel(rig_b.camera),
            uv_a,
            uv_b,
            np.ones((n, 2)),
            np.ones((n, 2)),
            jacobian=False,
        )
        return np.sqrt(np.mean(r * r, axis=1))


def solve(
    uv_a: ArrayLike,
    uv_b: ArrayLike,
    rig_a: Rig,
    rig_b: Rig,
    sigma_px: ArrayLike = 0.3,
    refine: bool = True,
    *,
    method: str = "exact",
    min_separation_px: float = MIN_SEPARATION_PX,
    max_residual_px: float = MAX_RESIDUAL_PX,
    max_rel_sigma: float = MAX_REL_SIGMA,
    max_beta: float = MAX_BETA_RAD,
    max_iter: int = 20,
    tol: float = 1e-4,
    closed_form_init: ClosedFormResult | None = None,
    rays: tuple[np.ndarray, np.ndarray] | None = None,
) -> MutualPoseResult:
    """The pose of rig B in rig A from the LED pixels of one or N image pairs.

    Args:
        uv_a: (N, 2, 2) or (2, 2) raw (distorted) pixels in A's image of [B's L, B's R].
        uv_b: (N, 2, 2) or (2, 2) raw pixels in B's image of [A's L, A's R].
        rig_a, rig_b: :class:`markercl.rig.Rig` (camera and LED positions).
        sigma_px: pixel noise std: scalar, (N,), (2, 2) or (N, 2, 2) ``[image A/B, LED L/R]``
            (isotropic per observation); weights the refinement and scales the covariance.
        refine: False returns the closed form, with its residual and its own first-order
            covariance (:func:`markercl.solver.crlb.closed_form_covariance`).
        method: closed form used to start (``"exact"``, ``"paper"``, ``"paper_eq26"``).
        min_separation_px: LED images of one camera closer than this: ``"degenerate"``.
        max_residual_px: refined RMS residual above this: ``"inconsistent"``.
        max_rel_sigma: predicted position std above this fraction of the range: ``"ill_conditioned"``.
        max_beta: the closed form's sharp-beta limit (used when ``refine`` is False).
        max_iter, tol: refinement limits (:func:`markercl.solver.refinement.refine`).
        closed_form_init: the closed form of these very observations, already computed
            (e.g. by the LED selection, :meth:`ClosedFormResult.take` of the chosen rows);
            skips the closed form. Must have been computed with ``method``.
        rays: ``(rays_a, rays_b)`` (N, 2, 3) of these pixels, already computed; skips
            the undistortion.

    Returns:
        :class:`MutualPoseResult` (always with the batch axis; N = 1 for (2, 2) inputs).
        Statuses (:data:`markercl.solver.status.STATUSES`): ``ok``, ``ill_conditioned``,
        ``not_converged``, ``inconsistent`` (finite pose), ``invalid_input``, ``degenerate``,
        ``behind_camera``, ``no_solution`` (NaN pose).

    Raises:
        ValueError: pixels, sigmas, rays or ``closed_form_init`` of the wrong shape,
            batch size or method.

    Convention:
        ``X_a = R_ab X_b + t_ab``; the covariance is that of ``(dtheta, dt)``,
        a left rotation vector in A then the translation error in A (module
        docstring; ``docs/conventions.md``, "Poses").
    """
    uv_a, uv_b, sig, rays_a, rays_b = _inputs(uv_a, uv_b, rig_a, rig_b, sigma_px, rays)
    n = uv_a.shape[0]
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    if closed_form_init is not None:
        if closed_form_init.n != n or closed_form_init.method != method:
            raise ValueError(
                f"closed_form_init has {closed_form_init.n} rows of method "
                f"{closed_form_init.method!r}; expected {n} of {method!r}"
            )
        cf = closed_form_init
    else:
        cf = closed_form(rays_a, rays_b, ga, gb, method, min_separation=0.0, max_beta=max_beta)
    status = cf.status.copy()
    detail = cf.detail.copy()
    _mark_close_leds(status, detail, uv_a, uv_b, min_separation_px)
    # every candidate of the poses that have one, refined (or scored) on its own
    H = cf.hypotheses
    had = (status == "ok") | (status == "ill_conditioned")
    rows, hs = np.nonzero(H.valid & had[:, None])
    R_k, t_k = H.R_ab[rows, hs], H.t_ab[rows, hs]
    kw = dict(max_iter=max_iter, tol=tol, method=method)
    Rf, tf, res_k, cov_k, it_k, conv_k = _fit_candidates(R_k, t_k, rows, uv_a, uv_b, rig_a, rig_b, sig, refine, **kw)
    hyp, flat = _rank_candidates(rows, hs, n, H.valid.shape[1], Rf, tf, res_k)
    # the best candidate of each pose
    got = had & hyp.valid[:, 0]
    lost = had & ~hyp.valid[:, 0]
    status[lost] = "no_solution"
    detail[lost] = _DETAIL_LOST
    g = np.flatnonzero(got)
    bg = flat[g, 0]
    cov = np.full((n, 6, 6), np.nan)
    cov[g] = cov_k[bg]
    iters = np.zeros(n, dtype=np.int64)
    iters[g] = it_k[bg]
    R0 = np.full((n, 3, 3), np.nan)
    t0 = np.full((n, 3), np.nan)
    R0[g], t0[g] = R_k[bg], t_k[bg]
    if refine and g.size:
        limits = dict(max_rel_sigma=max_rel_sigma, max_residual_px=max_residual_px)
        status[g], detail[g] = _refined_statuses(
            hyp.t_ab[g, 0], cov[g], conv_k[bg], it_k[bg], hyp.score[g, 0], status.dtype, **limits
        )
    finite = (status == "ok") | (status == "ill_conditioned") | (status == "not_converged") | (status == "inconsistent")
    R_best = hyp.R_ab[:, 0].copy()
    t_best = hyp.t_ab[:, 0].copy()
    nf = ~finite
    R_best[nf], t_best[nf], cov[nf], R0[nf], t0[nf], iters[nf] = np.nan, np.nan, np.nan, np.nan, np.nan, 0
    return MutualPoseResult(
        R_ab=R_best,
        t_ab=t_best,
        status=status,
        detail=detail,
        residual_px=np.where(finite, hyp.score[:, 0], np.nan),
        covariance=cov,
        iterations=iters,
        hypotheses=hyp,
        closed_form=cf,
        R_ab_init=R0,
        t_ab_init=t0,
        rays_a=rays_a,
        rays_b=rays_b,
        sigma_px=np.array(sig),
    )


def _inputs(uv_a, uv_b, rig_a, rig_b, sigma_px, rays):
    """Checked pixels (N, 2, 2), sigmas (N, 2, 2) and rays (N, 2, 3) (computed unless given)."""
    uv_a = as_pixel_pairs(uv_a, "uv_a")
    uv_b = as_pixel_pairs(uv_b, "uv_b")
    if uv_a.shape[0] != uv_b.shape[0]:
        raise ValueError(f"uv_a has {uv_a.shape[0]} rows, uv_b {uv_b.shape[0]}")
    n = uv_a.shape[0]
    sig = as_sigma(sigma_px, n)
    if rays is not None:
        rays_a, rays_b = (np.asarray(r, dtype=np.float64).reshape(n, 2, 3) for r in rays)
    else:
        rays_a = rig_a.camera.rays_from_pixels(uv_a)
        rays_b = rig_b.camera.rays_from_pixels(uv_b)
    return uv_a, uv_b, sig, rays_a, rays_b


def _mark_close_leds(status, detail, uv_a, uv_b, min_separation_px):
    """``degenerate`` (in place) where the two LED images of a camera are closer than ``min_separation_px``.

    Applies to the poses the closed form solved or failed on for lack of a solution; a pose
    already ``invalid_input`` or ``degenerate`` keeps its reason.
    """
    with np.errstate(invalid="ignore"):
        sep_a = np.linalg.norm(uv_a[:, 0] - uv_a[:, 1], axis=1)
        sep_b = np.linalg.norm(uv_b[:, 0] - uv_b[:, 1], axis=1)
    close = (
        (status == "ok") | (status == "ill_conditioned") | (status == "no_solution") | (status == "behind_camera")
    ) & ~((sep_a >= min_separation_px) & (sep_b >= min_separation_px))
    if np.any(close):
        status[close] = "degenerate"
        detail[close] = [_detail_separation(x, y, min_separation_px) for x, y in zip(sep_a[close], sep_b[close])]


def _fit_candidates(R_k, t_k, rows, uv_a, uv_b, rig_a, rig_b, sig, refine, *, max_iter, tol, method):
    """Every live candidate (k flat rows, of poses ``rows``) refined, or with ``refine`` False scored as it is.

    Returns ``(R, t, residual_px, covariance, iterations, converged)`` per candidate; the residual
    is ``inf`` where the candidate cannot be evaluated (an LED outside a camera's model domain).
    """
    k = rows.size
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    if k and refine:
        rr = _refine(
            R_k,
            t_k,
            uv_a[rows],
            uv_b[rows],
            ga,
            gb,
            CameraModel(rig_a.camera),
            CameraModel(rig_b.camera),
            1.0 / sig[rows, 0],
            1.0 / sig[rows, 1],
            max_iter=max_iter,
            tol=tol,
        )
        res = np.where(rr.finite, rr.residual, np.inf)
        return rr.R_ab, rr.t_ab, res, rr.covariance, rr.iterations, rr.converged
    if k:
        from markercl.solver.crlb import closed_form_covariance

        res = _pixel_residual(R_k, t_k, uv_a[rows], uv_b[rows], rig_a, rig_b, ga, gb)
        res = np.where(np.isfinite(res), res, np.inf)
        cov = closed_form_covariance(uv_a[rows], uv_b[rows], rig_a, rig_b, R_k, t_k, sig[rows], method)
        return R_k, t_k, res, cov, np.zeros(k, dtype=np.int64), np.ones(k, dtype=bool)
    return (
        np.zeros((0, 3, 3)),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros((0, 6, 6)),
        np.zeros(0, dtype=np.int64),
        np.zeros(0, dtype=bool),
    )


def _rank_candidates(rows, hs, n, nh, Rf, tf, res_k):
    """The fitted candidates back in (n, nh) slots, duplicates dropped, best (smallest residual) first.

    Returns the :class:`Hypotheses` (``score`` = residual in pixels, ``inf`` in empty slots) and
    the (n, nh) index of each slot's candidate in the flat arrays (-1 where empty).
    """
    k = rows.size
    flat = np.full((n, nh), -1, dtype=np.int64)
    flat[rows, hs] = np.arange(k)
    res_h = np.full((n, nh), np.inf)
    res_h[rows, hs] = res_k
    # candidates that refined to the same pose are one
    for h in range(1, nh):
        for j in range(h):
            both = np.flatnonzero(np.isfinite(res_h[:, h]) & np.isfinite(res_h[:, j]))
            if both.size:
                ih, ij = flat[both, h], flat[both, j]
                same = (np.linalg.norm(tf[ih] - tf[ij], axis=1) <= 1e-6 * np.linalg.norm(tf[ij], axis=1)) & (
                    np.linalg.norm(Rf[ih] - Rf[ij], axis=(1, 2)) <= 1e-6
                )
                res_h[both[same], h] = np.inf
    # candidates best first (only rows whose order changes are touched)
    swap = np.flatnonzero(np.any(res_h[:, 1:] < res_h[:, :-1], axis=1))
    if swap.size:
        order = np.argsort(res_h[swap], axis=1, kind="stable")
        res_h[swap] = np.take_along_axis(res_h[swap], order, axis=1)
        flat[swap] = np.take_along_axis(flat[swap], order, axis=1)
    valid_h = np.isfinite(res_h)
    R_h = np.full((n, nh, 3, 3), np.nan)
    t_h = np.full((n, nh, 3), np.nan)
    vr, vh = np.nonzero(valid_h)
    R_h[vr, vh] = Rf[flat[vr, vh]]
    t_h[vr, vh] = tf[flat[vr, vh]]
    return Hypotheses(R_ab=R_h, t_ab=t_h, score=res_h, valid=valid_h), flat


def _refined_statuses(t, cov, converged, iterations, residual, dtype, *, max_rel_sigma, max_residual_px):
    """Statuses and details of refined poses (m rows): ``ok``, ``ill_conditioned``, ``not_converged``,
    ``inconsistent``, each later check overriding the earlier ones."""
    rng_m = np.linalg.norm(t, axis=1)
    with np.errstate(invalid="ignore"):
        sig_pos = np.sqrt(np.einsum("nii->n", cov[:, 3:, 3:]))
    st = np.full(t.shape[0], "ok", dtype=dtype)
    dt = np.full(t.shape[0], "", dtype=object)
    bad_cond = ~(sig_pos <= max_rel_sigma * rng_m)
    st[bad_cond] = "ill_conditioned"
    dt[bad_cond] = [_detail_ill_conditioned(s, r, max_rel_sigma) for s, r in zip(sig_pos[bad_cond], rng_m[bad_cond])]
    nc = ~converged
    st[nc] = "not_converged"
    dt[nc] = [_detail_not_converged(j) for j in iterations[nc]]
    # a residual above the limit says more than a missed tolerance: it wins
    incons = residual > max_residual_px
    st[incons] = "inconsistent"
    dt[incons] = [_detail_inconsistent(x, max_residual_px) for x in residual[incons]]
    return st, dt
