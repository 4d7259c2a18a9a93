"""One pose at a time: :func:`solve_one` and :func:`closed_form_one`, the per-frame fast path.

The pipeline solves one image pair per call. :func:`markercl.solver.solve` handles it as a batch of
one, and for N = 1 nearly all of its time is numpy's fixed cost per call (hundreds of calls of a
microsecond or more on arrays of a few elements). These functions compute the same result, row 0
of the batched call, with the arithmetic on Python floats (:mod:`markercl.solver._scalar`): the
exact closed form, the Levenberg-Marquardt refinement of every candidate, the covariance and the
statuses. Where the batched path is the only sensible one (the paper's closed forms, no
refinement, and degenerate input on which the scalar code would divide by zero) they call it, so
every input gets exactly the batched answer's meaning.

Agreement with the batched path (``tests/test_solver_one.py``, thousands of seeded problems,
noise-free, noisy and damaged): same statuses and iterations, pose to about 1e-15 relative,
covariance to about 1e-12 of its scale; the order of a few floating-point sums differs (numpy's
pairwise and BLAS sums), nothing else. Speed: ``docs/solver.md`` ("Speed"),
``scripts/bench_solver.py``.

Convention (``docs/conventions.md``): as :func:`markercl.solver.solve`; ``uv_a`` (2, 2) raw pixels
in A's image of [B's L, B's R], ``uv_b`` (2, 2) in B's image of [A's L, A's R]; the pose maps B
into A, ``X_a = R_ab X_b + t_ab``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from markercl.solver import _scalar as S
from markercl.solver.closedform import (
    MAX_BETA_RAD,
    MAX_ITER,
    MIN_SEPARATION_RAD,
    STATUS_DTYPE,
    TOL,
    ClosedFormResult,
    Hypotheses,
    closed_form,
)
from markercl.solver.from_pixels import (
    _DETAIL_LOST,
    MAX_REL_SIGMA,
    MAX_RESIDUAL_PX,
    MIN_SEPARATION_PX,
    PoseResult,
    _detail_ill_conditioned,
    _detail_inconsistent,
    _detail_not_converged,
    _detail_separation,
    as_sigma,
    solve,
)
from markercl.solver.rigs import RigGeometry
from markercl.solver.status import FINITE_POSE

if TYPE_CHECKING:
    from markercl.rig import Rig

__all__ = ["solve_one", "closed_form_one"]

_NAN9 = (math.nan,) * 9
_NAN3 = (math.nan,) * 3
_FALLBACK = (ArithmeticError, ValueError)  # degenerate input the scalar code cannot divide through


def _one(x: ArrayLike, shape: tuple[int, ...], name: str, what: str) -> np.ndarray:
    if type(x) is np.ndarray and x.shape == shape and x.dtype == np.float64:
        return x
    a = np.asarray(x, dtype=np.float64)
    if a.shape == (1,) + shape:
        a = a[0]
    if a.shape != shape:
        raise ValueError(
            f"{name}: expected shape {shape} or {(1,) + shape} {what} for one pose, got {np.shape(x)} "
            "(markercl.solver.solve takes batches)"
        )
    return a


def closed_form_one(
    rays_a: ArrayLike,
    rays_b: ArrayLike,
    rig_a: Rig | RigGeometry,
    rig_b: Rig | RigGeometry,
    method: str = "exact",
    *,
    min_separation: float = MIN_SEPARATION_RAD,
    max_beta: float = MAX_BETA_RAD,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
) -> ClosedFormResult:
    """:func:`markercl.solver.closed_form` of one pose, without the batch machinery.

    Args:
        rays_a: (2, 3) or (1, 2, 3) rig A's rays to [B's L, B's R] (A's frame; need not be unit).
        rays_b: (2, 3) or (1, 2, 3) rig B's rays to [A's L, A's R] (B's frame).
        rig_a, rig_b: :class:`markercl.rig.Rig` or a :class:`RigGeometry` of batch size 1.
        method: ``"exact"`` is computed here; the paper's methods are the batched ones.
        min_separation, max_beta, max_iter, tol: as for :func:`markercl.solver.closed_form`.

    Returns:
        The :class:`ClosedFormResult` (batch size 1) that ``closed_form`` returns for these rays:
        the same statuses and candidates, poses to rounding.

    Raises:
        ValueError: rays of another shape, or a rig geometry of more than one rig.
    """
    ra = _one(rays_a, (2, 3), "rays_a", "[rays to L, R]")
    rb = _one(rays_b, (2, 3), "rays_b", "[rays to L, R]")
    ga, gb = _geometry(rig_a, "rig_a"), _geometry(rig_b, "rig_b")
    if method == "exact":
        try:
            (out,) = S.closed_forms(
                [ra.tolist()],
                [rb.tolist()],
                S.rig_floats(ga),
                S.rig_floats(gb),
                min_separation,
                max_beta,
                max_iter,
                tol,
            )
            return _closed_form_result(*out)
        except _FALLBACK:
            pass
    return closed_form(
        ra, rb, ga, gb, method, min_separation=min_separation, max_beta=max_beta, max_iter=max_iter, tol=tol
    )


def _geometry(rig: Rig | RigGeometry, name: str) -> RigGeometry:
    g = rig if isinstance(rig, RigGeometry) else RigGeometry.from_rig(rig)
    if g.size != 1:
        raise ValueError(f"{name}: geometry of {g.size} rigs; one pose takes one rig")
    return g


def _closed_form_result(status, detail, sep_a, sep_b, cands) -> ClosedFormResult:
    """The batch-of-one :class:`ClosedFormResult` of :func:`markercl.solver._scalar.closed_form_one`."""
    R = [_NAN9 if c.R is None else c.R for c in cands]
    t = [_NAN3 if c.t is None else c.t for c in cands]
    hyp = Hypotheses(
        R_ab=np.array(R[0] + R[1]).reshape(1, 2, 3, 3),
        t_ab=np.array(t[0] + t[1]).reshape(1, 2, 3),
        score=np.array([[cands[0].score, cands[1].score]]),
        valid=np.array([[cands[0].valid, cands[1].valid]]),
        beta=np.array([[cands[0].beta, cands[1].beta]]),
        camera_point_a=np.array(
            (_NAN3 if cands[0].camera_point is None else cands[0].camera_point)
            + (_NAN3 if cands[1].camera_point is None else cands[1].camera_point)
        ).reshape(1, 2, 3),
        iterations=np.array([[cands[0].iterations, cands[1].iterations]], dtype=np.int64),
        in_front=np.array([[cands[0].in_front, cands[1].in_front]]),
    )
    finite = status in ("ok", "ill_conditioned")
    return ClosedFormResult(
        method="exact",
        R_ab=hyp.R_ab[:, 0].copy() if finite else np.full((1, 3, 3), math.nan),
        t_ab=hyp.t_ab[:, 0].copy() if finite else np.full((1, 3), math.nan),
        status=np.array([status], dtype=STATUS_DTYPE),
        detail=np.array([detail], dtype=object),
        score=np.array([cands[0].score if finite else math.inf]),
        alpha=np.array([sep_b]),
        separation_a=np.array([sep_a]),
        separation_b=np.array([sep_b]),
        hypotheses=hyp,
    )


def solve_one(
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
    rays: tuple[ArrayLike, ArrayLike] | None = None,
) -> PoseResult:
    """The pose of rig B in rig A from the LED pixels of one image pair: ``solve(...).row(0)``, faster.

    Args:
        uv_a: (2, 2) or (1, 2, 2) raw (distorted) pixels in A's image of [B's L, B's R].
        uv_b: (2, 2) or (1, 2, 2) raw pixels in B's image of [A's L, A's R].
        rig_a, rig_b: :class:`markercl.rig.Rig` (camera and LED positions).
        sigma_px: pixel noise std: scalar, (2, 2) or (1, 2, 2) ``[image A/B, LED L/R]``.
        refine, method, min_separation_px, max_residual_px, max_rel_sigma, max_beta, max_iter, tol:
            as for :func:`markercl.solver.solve` (``refine=False`` and the paper's methods are
            handed to it).
        closed_form_init: the closed form of these very observations (a batch of one, e.g.
            ``selection.closed_form``); skips the closed form. Must have been computed with ``method``.
        rays: ``(rays_a, rays_b)``, (2, 3) or (1, 2, 3) each, of these pixels; skips the undistortion
            (otherwise :meth:`markercl.camera.Camera.rays_from_few_pixels`).

    Returns:
        :class:`PoseResult`: the fields of row 0 of :func:`markercl.solver.solve` on the same input
        (same status and detail, pose and covariance to rounding).

    Raises:
        ValueError: inputs of the wrong shape, sigmas that are not finite and positive, or a
            ``closed_form_init`` of another size or method.

    Convention:
        ``X_a = R_ab X_b + t_ab``; the covariance is that of ``(dtheta, dt)``, a left rotation
        vector in A then the translation error in A (``docs/conventions.md``, "Poses").
    """
    ua = _one(uv_a, (2, 2), "uv_a", "[LED L/R, u/v]")
    ub = _one(uv_b, (2, 2), "uv_b", "[LED L/R, u/v]")
    sig = _sigma(sigma_px)
    if closed_form_init is not None and (closed_form_init.n != 1 or closed_form_init.method != method):
        raise ValueError(
            f"closed_form_init has {closed_form_init.n} rows of method {closed_form_init.method!r}; "
            f"expected 1 of {method!r}"
        )
    if rays is not None:
        ra = _one(rays[0], (2, 3), "rays[0]", "[rays to L, R]")
        rb = _one(rays[1], (2, 3), "rays[1]", "[rays to L, R]")
    else:
        ra = rig_a.camera.rays_from_few_pixels(ua)
        rb = rig_b.camera.rays_from_few_pixels(ub)
    kw = dict(
        method=method,
        min_separation_px=min_separation_px,
        max_residual_px=max_residual_px,
        max_rel_sigma=max_rel_sigma,
        max_beta=max_beta,
        max_iter=max_iter,
        tol=tol,
    )
    if not refine or (method != "exact" and closed_form_init is None):
        return _batched(ua, ub, rig_a, rig_b, sig, refine, closed_form_init, ra, rb, kw)
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    try:
        if closed_form_init is None:
            (out,) = S.closed_forms(
                [ra.tolist()], [rb.tolist()], S.rig_floats(ga), S.rig_floats(gb), 0.0, max_beta, MAX_ITER, TOL
            )
            cf = _closed_form_result(*out)
        else:
            cf = closed_form_init
        return _solve_scalar(ua, ub, rig_a, rig_b, ga, gb, sig, cf, ra, rb, kw)
    except _FALLBACK:
        return _batched(ua, ub, rig_a, rig_b, sig, refine, closed_form_init, ra, rb, kw)


def _sigma(sigma_px: ArrayLike) -> np.ndarray:
    """(2, 2) pixel noise from a scalar, (2, 2) or (1, 2, 2), checked as :func:`as_sigma` checks it."""
    if type(sigma_px) is float and 0.0 < sigma_px < math.inf:
        return np.full((2, 2), sigma_px)
    s = np.asarray(sigma_px, dtype=np.float64)
    if s.ndim == 3 or s.shape == (1,):
        s = s[0]
    if s.shape == (2, 2) and all(0.0 < v < math.inf for v in s.ravel().tolist()):
        return s.copy()
    if s.ndim == 1:
        raise ValueError(f"sigma_px: expected a scalar, (2, 2) or (1, 2, 2) for one pose, got {np.shape(sigma_px)}")
    return np.array(as_sigma(s, 1)[0])


def _batched(ua, ub, rig_a, rig_b, sig, refine, cf, ra, rb, kw) -> PoseResult:
    """The batched path, row 0 (the reference; also where the scalar path does not apply)."""
    r = solve(ua[None], ub[None], rig_a, rig_b, sig[None], refine, closed_form_init=cf, rays=(ra[None], rb[None]), **kw)
    return r.row(0)


def _solve_scalar(ua, ub, rig_a, rig_b, ga, gb, sig, cf, ra, rb, kw) -> PoseResult:
    """:func:`markercl.solver.from_pixels.solve` of one pose with the closed form ``cf`` given."""
    status = str(cf.status[0])
    detail = str(cf.detail[0])
    # the two LED images of a camera closer than min_separation_px: one blob
    (aL, aR), (bL, bR) = ua.tolist(), ub.tolist()
    du, dv = aL[0] - aR[0], aL[1] - aR[1]
    sep_a = math.sqrt(du * du + dv * dv)
    du, dv = bL[0] - bR[0], bL[1] - bR[1]
    sep_b = math.sqrt(du * du + dv * dv)
    min_sep = kw["min_separation_px"]
    if status in ("ok", "ill_conditioned", "no_solution", "behind_camera") and not (
        sep_a >= min_sep and sep_b >= min_sep
    ):
        status, detail = "degenerate", _detail_separation(sep_a, sep_b, min_sep)
    had = status in ("ok", "ill_conditioned")
    fits = [None, None]  # per candidate slot: (refined, R start, t start)
    H = cf.hypotheses
    if H.valid.shape[1] != 2:
        raise ValueError("the one-pose path ranks the two candidates of closed_form")  # -> batched path
    if had:
        (sa_L, sa_R), (sb_L, sb_R) = sig.tolist()
        P = S.Problem(
            XB=S.leds(rig_b),
            XA=S.leds(rig_a),
            cam_a=rig_a.camera,
            cam_b=rig_b.camera,
            obs=(*aL, *aR, *bL, *bR),
            w=(1.0 / sa_L, 1.0 / sa_L, 1.0 / sa_R, 1.0 / sa_R, 1.0 / sb_L, 1.0 / sb_L, 1.0 / sb_R, 1.0 / sb_R),
        )
        valid = H.valid[0].tolist()
        for h in range(len(valid)):
            if valid[h]:
                R0 = tuple(H.R_ab[0, h].ravel().tolist())
                t0 = tuple(H.t_ab[0, h].tolist())
                fits[h] = (S.refine_one(R0, t0, P, kw["max_iter"], kw["tol"]), R0, t0)
    # candidates back in their slots, duplicates dropped, best first (from_pixels._rank_candidates)
    res = [math.inf if f is None or not f[0].finite else f[0].residual for f in fits]
    if res[0] != math.inf and res[1] != math.inf and _same_pose(fits[1][0], fits[0][0]):
        res[1] = math.inf
    order = (1, 0) if res[1] < res[0] else (0, 1)
    res_h = [res[h] for h in order]
    got = [fits[h][0] if r != math.inf else None for h, r in zip(order, res_h)]
    best = got[0]
    if had and best is None:
        status, detail = "no_solution", _DETAIL_LOST
    elif had:
        status, detail = _refined_status(best, res_h[0], kw["max_rel_sigma"], kw["max_residual_px"])
    finite = status in FINITE_POSE
    hyp = Hypotheses(
        R_ab=np.array(sum((_NAN9 if f is None else f.R for f in got), ())).reshape(1, 2, 3, 3),
        t_ab=np.array(sum((_NAN3 if f is None else f.t for f in got), ())).reshape(1, 2, 3),
        score=np.array([res_h]),
        valid=np.array([[f is not None for f in got]]),
    )
    if not finite:
        nan33 = np.full((3, 3), math.nan)
        return PoseResult(
            R_ab=nan33,
            t_ab=np.full(3, math.nan),
            status=status,
            detail=detail,
            residual_px=math.nan,
            covariance=np.full((6, 6), math.nan),
            iterations=0,
            hypotheses=hyp,
            closed_form=cf,
            R_ab_init=nan33.copy(),
            t_ab_init=np.full(3, math.nan),
            rays_a=ra,
            rays_b=rb,
            sigma_px=sig,
        )
    _, R_init, t_init = fits[order[0]]
    return PoseResult(
        R_ab=np.array(best.R).reshape(3, 3),
        t_ab=np.array(best.t),
        status=status,
        detail=detail,
        residual_px=res_h[0],
        covariance=np.array(best.covariance),
        iterations=best.iterations,
        hypotheses=hyp,
        closed_form=cf,
        R_ab_init=np.array(R_init).reshape(3, 3),
        t_ab_init=np.array(t_init),
        rays_a=ra,
        rays_b=rb,
        sigma_px=sig,
    )


def _same_pose(f, g) -> bool:
    """Two refined candidates at the same pose (from_pixels._rank_candidates' test)."""
    dt = math.sqrt(sum((f.t[i] - g.t[i]) ** 2 for i in range(3)))
    dR = math.sqrt(sum((f.R[i] - g.R[i]) ** 2 for i in range(9)))
    return dt <= 1e-6 * math.sqrt(sum(x * x for x in g.t)) and dR <= 1e-6


def _refined_status(fit, residual, max_rel_sigma, max_residual_px) -> tuple[str, str]:
    """from_pixels._refined_statuses of one pose; each later check overrides the earlier ones."""
    status, detail = "ok", ""
    rng_m = math.sqrt(sum(x * x for x in fit.t))
    c = fit.covariance
    tr = c[3][3] + c[4][4] + c[5][5]
    sig_pos = math.sqrt(tr) if tr >= 0 else math.nan
    if not sig_pos <= max_rel_sigma * rng_m:
        status, detail = "ill_conditioned", _detail_ill_conditioned(sig_pos, rng_m, max_rel_sigma)
    if not fit.converged:
        status, detail = "not_converged", _detail_not_converged(fit.iterations)
    if residual > max_residual_px:
        status, detail = "inconsistent", _detail_inconsistent(residual, max_residual_px)
    return status, detail
