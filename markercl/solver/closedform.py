"""Closed-form mutual-bearing solvers: the exact method and the common driver.

Dugas, Giguere & Rekleitis, "6DoF Cooperative Localization for Mutually
Observing Robots", Section 3 (eqs. 1-18) and Section 6 (eqs. 19-26); the
derivations of what differs from the paper are in ``docs/solver.md``.

Convention (``docs/conventions.md``): every rig frame is its camera's OpenCV
frame. ``rays_a`` (N, 2, 3) are rig A's unit rays to [B's L, B's R],
``rays_b`` (N, 2, 3) rig B's rays to [A's L, A's R]. The result is the pose
of B in A, ``X_a = R_ab X_b + t_ab``.

Methods (:data:`METHODS`):

``"exact"``
    The paper's construction made exact for any rig (camera anywhere, also
    off the L-R line, ``d_L != d_R``): C_B lies on A's ray towards B's camera
    at the distance where A's rod subtends B's measured angle alpha (the
    inscribed-angle circle in the plane of A's rod and C_B: a quadratic for a
    collinear rig, which replaces eq. 8, polished by Newton's method for an
    offset rig); the rotation aligns B's two rays with the directions from
    C_B to A's LEDs (this is eqs. 9-18's plane alignment and opposite-bearing
    alignment with the exact camera point in B's image); and the camera point
    in A's image (eq. 1) is re-computed from the depths of the current
    estimate, and the offset of B's camera, until it stops moving (about 3
    iterations for collinear rigs at 3.5 m, 10 with offsets of 35% of the
    baseline). Noise-free input is solved to machine precision.
``"paper"``
    Eqs. 1-18 as printed (:mod:`markercl.solver.paper`), eq. 8 replaced by
    the general triangle (identical for a camera midway between its LEDs).
``"paper_eq26"``
    ``"paper"`` followed by the non-collinearity correction, eqs. 19-26.

Each method returns up to :data:`N_HYPOTHESES` candidates per pose, one per
root of the distance equation (the second exists only where A's camera is
not between its LEDs or is offset from the rod), scored by the RMS angle
between the four measured rays and the rays the candidate predicts. The
minimal construction uses 6 of the 8 measured ray coordinates (B's image
fully, A's image through the camera point), so for a correct labelling the
score is at the noise level, and a score well above it means the four
observations do not belong to one pose (:func:`consistency_score`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markercl.solver import _vec as V
from markercl.solver.rigs import RigGeometry, as_geometry
from markercl.solver.status import FINITE_POSE

__all__ = ["closed_form", "consistency_score", "ClosedFormResult", "Hypotheses", "METHODS", "N_HYPOTHESES",
           "as_ray_pairs"]

METHODS = ("exact", "paper", "paper_eq26")
N_HYPOTHESES = 2

#: default thresholds of :func:`closed_form`
MIN_SEPARATION_RAD = 1e-3   # about 1 px for f = 1000 px: two LED images closer than this are one blob
MAX_BETA_RAD = np.radians(85.0)
MAX_ITER = 60
TOL = 1e-14                 # on the change of the unit camera-point ray
FLOOR_TOL = 1e-12           # a camera point that stops shrinking below this has reached the rounding floor
ACCEPT_TOL = 1e-12          # a camera point still moving more than this after MAX_ITER: no solution
NEWTON_FIRST = 8            # Newton steps on the offset distance equation: first camera-point iteration
NEWTON_NEXT = 2             # ... and later ones (warm start from the previous distance)


@dataclass(frozen=True, eq=False)
class Hypotheses:
    """All candidate poses of a batch, best first.

    Shapes: ``R_ab`` (N, H, 3, 3), ``t_ab`` (N, H, 3), ``score`` (N, H),
    ``valid`` (N, H) bool. Invalid slots hold NaN poses and ``score = inf``.
    ``score`` is the RMS ray angle (radians) for the closed form and the RMS
    reprojection residual (pixels) after refinement. The optional arrays are
    the closed form's intermediate products: ``distance`` (N, H) = |t_ab|,
    ``beta`` (N, H) eq. 6's angle (radians), ``camera_point_a`` (N, H, 3)
    unit ray of A towards B's camera, ``camera_point_b`` (N, H, 3) unit ray
    of B towards A's camera, ``iterations`` (N, H) camera-point iterations,
    ``in_front`` (N, H) every LED in front of the camera that sees it.
    """

    R_ab: np.ndarray
    t_ab: np.ndarray
    score: np.ndarray
    valid: np.ndarray
    distance: np.ndarray | None = None
    beta: np.ndarray | None = None
    camera_point_a: np.ndarray | None = None
    camera_point_b: np.ndarray | None = None
    iterations: np.ndarray | None = None
    in_front: np.ndarray | None = None

    @property
    def count(self) -> np.ndarray:
        """(N,) number of valid candidates."""
        return self.valid.sum(axis=1)


@dataclass(frozen=True, eq=False)
class ClosedFormResult:
    """Closed-form solution of a batch (see :func:`closed_form`).

    Shapes: ``R_ab`` (N, 3, 3), ``t_ab`` (N, 3) the best candidate (NaN where
    the status is not in :data:`markercl.solver.status.FINITE_POSE`);
    ``status``, ``detail`` (N,) str; ``score`` (N,) the best candidate's RMS
    ray angle (radians, ``inf`` without a pose); ``alpha`` (N,) the angle
    between B's two rays (eq. 5); ``separation_a``, ``separation_b`` (N,)
    the angle between the two rays of each image; ``hypotheses`` every
    candidate.
    """

    method: str
    R_ab: np.ndarray
    t_ab: np.ndarray
    status: np.ndarray
    detail: np.ndarray
    score: np.ndarray
    alpha: np.ndarray
    separation_a: np.ndarray
    separation_b: np.ndarray
    hypotheses: Hypotheses

    @property
    def n(self) -> int:
        return int(self.status.shape[0])

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool: status ``"ok"``."""
        return self.status == "ok"


# ----------------------------------------------------------------- input
def as_ray_pairs(rays, name: str) -> np.ndarray:
    """``(N, 2, 3)`` or ``(2, 3)`` float64 rays -> ``(N, 2, 3)``, normalised (zero/NaN stay NaN)."""
    r = np.asarray(rays, dtype=np.float64)
    if r.ndim == 2:
        r = r[None]
    if r.ndim != 3 or r.shape[1:] != (2, 3):
        raise ValueError(f"{name}: expected shape (N, 2, 3) or (2, 3) [rays to L, R], got {np.shape(rays)}")
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.linalg.norm(r, axis=-1, keepdims=True)
        return np.where(n > 0, r / np.where(n > 0, n, 1.0), np.nan)


# ------------------------------------------------------- distance equation
def distance_roots(c, cot_alpha, ga: RigGeometry):
    """Roots ``(l_big, l_small)`` (N,) of the distance equation along the unit ray ``c`` (3, N).

    C_B = l c must see A's rod under the angle alpha: in the plane of A's rod
    and C_B, with ``s`` the coordinate along the rod from ``L_A`` and ``rho``
    the distance from the rod line, C_B lies on the inscribed-angle circle
    ``(s - d/2)^2 + rho^2 - d rho cot(alpha) - d^2/4 = 0``. With ``s = l c.u +
    d_L`` and, for a collinear rig, ``rho = l |c x u|``, this is the quadratic

        l^2 + l ((d_L - d_R) cos(phi) - d sin(phi) cot(alpha)) - d_L d_R = 0,

    ``phi`` the angle between ``c`` and the rod axis (``sin(phi) = cos(beta)``);
    for ``d_L = d_R = d/2`` its positive root is the paper's eq. 8. For an
    offset rig ``rho = |l c_perp + S|`` is replaced by ``l |c_perp| +
    (c.S)/|c_perp|`` (its large-``l`` expansion), and :func:`distance_newton`
    polishes the root. NaN where there is no real root.
    """
    cu = V.dot(c, ga.u)
    s = np.sqrt(np.maximum(1.0 - cu * cu, 0.0))
    e = 0.5 * (ga.d_L - ga.d_R)
    if ga.collinear:
        B = 2.0 * cu * e - ga.d * s * cot_alpha
        C = -ga.d_L * ga.d_R + 0.0 * cu
    else:
        sig = V.dot(c, ga.S)
        with np.errstate(invalid="ignore", divide="ignore"):
            sig_s = np.where(s > 0, sig / np.where(s > 0, s, 1.0), 0.0)
        B = 2.0 * (cu * e + sig) - ga.d * s * cot_alpha
        C = e * e + V.dot(ga.S, ga.S) - ga.d * cot_alpha * sig_s - 0.25 * ga.d * ga.d
    D = B * B - 4.0 * C
    with np.errstate(invalid="ignore", divide="ignore"):
        q = -0.5 * (B + np.copysign(np.sqrt(D), B))
        r1 = q
        r2 = C / q
    return np.maximum(r1, r2), np.minimum(r1, r2)


def distance_newton(l, c, cot_alpha, ga: RigGeometry, steps: int = 3):
    """Newton's method on the exact distance equation of an offset rig (see :func:`distance_roots`).

    Returns ``(l, err)``: the root and the size of the last step relative to
    ``l`` (0 for a collinear rig, whose quadratic is exact).
    """
    if ga.collinear:
        return l, np.zeros_like(l)
    cu = V.dot(c, ga.u)
    s2 = np.maximum(1.0 - cu * cu, 0.0)
    e = 0.5 * (ga.d_L - ga.d_R)
    sig = V.dot(c, ga.S)
    SS = V.dot(ga.S, ga.S)
    err = np.full(np.shape(l), np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(steps):
            rho = np.sqrt(np.maximum(l * l * s2 + 2.0 * l * sig + SS, 0.0))
            g = l * cu + e
            h = g * g + l * l * s2 + 2.0 * l * sig + SS - ga.d * cot_alpha * rho - 0.25 * ga.d * ga.d
            dh = 2.0 * cu * g + 2.0 * l * s2 + 2.0 * sig - ga.d * cot_alpha * (l * s2 + sig) / rho
            step = h / dh
            l = l - step
            err = np.abs(step) / np.abs(l)
    return l, err


# ------------------------------------------------------------ exact method
def _take(arrs: dict, idx) -> dict:
    return {k: (v[..., idx] if isinstance(v, np.ndarray) and v.ndim and v.shape[-1] != 1 else v)
            for k, v in arrs.items()}


def _exact_step(c, l_prev, D, ga, gb, root: int):
    """One camera-point iteration: c -> (l, t, R, c_new, l_err). All (..., m) component arrays.

    Offset rig A: the first iteration starts Newton from the quadratic's root,
    later ones from the previous distance (so each candidate keeps its root).
    """
    if ga.collinear:
        lb, ls = distance_roots(c, D["cot"], ga)
        l = lb if root == 0 else ls
        l_err = np.zeros_like(l)
    elif l_prev is None:
        lb, ls = distance_roots(c, D["cot"], ga)
        l, l_err = distance_newton(lb if root == 0 else ls, c, D["cot"], ga, steps=NEWTON_FIRST)
    else:
        l, l_err = distance_newton(l_prev, c, D["cot"], ga, steps=NEWTON_NEXT)
    t = l * c
    v1 = V.unit(ga.L - t)
    v2 = V.unit(ga.R - t)
    Ea = V.frame_from_pair(v1, v2)
    Eb = D["Eb"]
    # R = Ea Eb^T maps b1 -> v1, b2 -> v2 exactly (alpha is the same angle on both sides)
    R = np.empty((3, 3) + c.shape[1:])
    for i in range(3):
        for j in range(3):
            R[i, j] = Ea[i, 0] * Eb[j, 0] + Ea[i, 1] * Eb[j, 1] + Ea[i, 2] * Eb[j, 2]
    # exact camera point in A's image: B's foot point from the measured rays at the
    # estimated depths, plus B's offset (eq. 1 without the linear approximation)
    a1, a2 = D["a1"], D["a2"]
    lam1 = V.dot(a1, V.matvec(R, gb.L) + t)
    lam2 = V.dot(a2, V.matvec(R, gb.R) + t)
    Fb = (gb.d_R * lam1 * a1 + gb.d_L * lam2 * a2) / gb.d
    if not gb.collinear:
        Fb = Fb + V.matvec(R, gb.S)
    c_new = V.unit(Fb)
    return l, t, R, c_new, l_err


def exact_core(a1, a2, b1, b2, ga: RigGeometry, gb: RigGeometry, *, max_iter: int = MAX_ITER, tol: float = TOL):
    """The exact closed form on component arrays (3, N). Returns one dict per hypothesis.

    Each dict: ``R`` (3, 3, N), ``t`` (3, N), ``l`` (N,), ``c`` (3, N) the
    camera point in A's image, ``iters`` (N,), ``ok`` (N,) computed and
    converged.
    """
    n = a1.shape[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        cot = V.dot(b1, b2) / V.norm(V.cross(b1, b2))
        Eb = V.frame_from_pair(b1, b2)
        # start: equal ranges to B's two LEDs (the rod seen square-on)
        c0 = V.unit(gb.d_R * a1 + gb.d_L * a2)
        lb0, ls0 = distance_roots(c0, cot, ga)
    full = dict(a1=a1, a2=a2, cot=cot, Eb=Eb)
    out = []
    for root, l0 in ((0, lb0), (1, ls0)):
        res = dict(R=np.full((3, 3, n), np.nan), t=np.full((3, n), np.nan), l=np.full(n, np.nan),
                   c=np.full((3, n), np.nan), iters=np.zeros(n, dtype=np.int64), ok=np.zeros(n, dtype=bool))
        idx = np.flatnonzero(np.isfinite(l0) & (l0 > 0))
        if idx.size:
            D = _take(full, idx) if idx.size < n else full
            ga_s, gb_s = ga.take(idx), gb.take(idx)
            c = c0[:, idx] if idx.size < n else c0
            l = None
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                prev = np.full(idx.size, np.inf)
                for it in range(1, max_iter + 1):
                    l, t, R, c_new, l_err = _exact_step(c, l, D, ga_s, gb_s, root)
                    delta = V.norm(c_new - c)
                    # converged: below tol, or stalled at the rounding floor
                    conv = (delta <= tol) | ((delta >= prev) & (delta <= FLOOR_TOL))
                    # failed: no distance root here, or the camera point is not contracting
                    fail = ~np.isfinite(delta) | ~(l > 0) | ((it == 1) & (l_err > 1e-10)) | \
                        ((it >= 4) & (delta >= prev) & (delta > FLOOR_TOL))
                    done = conv | fail | (it == max_iter)
                    if np.any(done):
                        rows = idx[done]
                        res["R"][:, :, rows] = R[:, :, done]
                        res["t"][:, rows] = t[:, done]
                        res["l"][rows] = l[done]
                        res["c"][:, rows] = c[:, done]
                        res["iters"][rows] = it
                        res["ok"][rows] = ((conv[done] | (delta[done] <= ACCEPT_TOL)) & ~fail[done]
                                           & (l_err[done] <= 1e-12))
                        keep = ~done
                        if not np.any(keep):
                            break
                        idx = idx[keep]
                        D = _take(D, keep)
                        ga_s, gb_s = ga_s.take(keep), gb_s.take(keep)
                        c_new = c_new[:, keep]
                        l = l[keep]
                        delta = delta[keep]
                    c = c_new
                    prev = delta
        out.append(res)
    return out


# ------------------------------------------------------------------ driver
def _finish(method, a1, a2, b1, b2, ga, gb, cores, pre_status, pre_detail, max_beta):
    """Score every hypothesis, sort them, and set each row's status."""
    n = a1.shape[1]
    H = len(cores)
    Rh = np.full((n, H, 3, 3), np.nan)
    th = np.full((n, H, 3), np.nan)
    score = np.full((n, H), np.inf)
    valid = np.zeros((n, H), dtype=bool)
    front = np.zeros((n, H), dtype=bool)
    dist = np.full((n, H), np.nan)
    beta = np.full((n, H), np.nan)
    cpa = np.full((n, H, 3), np.nan)
    cpb = np.full((n, H, 3), np.nan)
    iters = np.zeros((n, H), dtype=np.int64)
    computed = np.zeros((n, H), dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for h, core in enumerate(cores):
            R, t = core["R"], core["t"]
            X1 = V.matvec(R, gb.L) + t
            X2 = V.matvec(R, gb.R) + t
            Y1 = V.matTvec(R, ga.L - t)
            Y2 = V.matTvec(R, ga.R - t)
            inf = (V.dot(a1, X1) > 0) & (V.dot(a2, X2) > 0) & (V.dot(b1, Y1) > 0) & (V.dot(b2, Y2) > 0)
            sq = (V.chord_angle(V.unit(X1), a1) ** 2 + V.chord_angle(V.unit(X2), a2) ** 2
                  + V.chord_angle(V.unit(Y1), b1) ** 2 + V.chord_angle(V.unit(Y2), b2) ** 2)
            sc = np.sqrt(0.25 * sq)
            fin = core["ok"] & np.all(np.isfinite(t), axis=0) & np.all(np.isfinite(R), axis=(0, 1)) \
                & np.isfinite(sc) & (pre_status == "")
            computed[:, h] = fin
            ok = fin & inf
            valid[:, h] = ok
            front[:, h] = inf & fin
            score[:, h] = np.where(ok, sc, np.inf)
            Rh[:, h] = np.where(ok[:, None, None], V.mat_aos(R), np.nan)
            th[:, h] = np.where(ok[:, None], V.aos(t), np.nan)
            dist[:, h] = np.where(ok, V.norm(t), np.nan)
            c = core["c"]
            beta[:, h] = np.where(ok, np.arcsin(np.clip(V.dot(c, ga.u), -1.0, 1.0)), np.nan)
            cpa[:, h] = np.where(ok[:, None], V.aos(c), np.nan)
            cpb[:, h] = np.where(ok[:, None], V.aos(V.unit(V.matTvec(R, -t))), np.nan)
            iters[:, h] = core["iters"]
    # two roots that iterated to the same fixed point are one candidate
    for h in range(1, H):
        for k in range(h):
            same = valid[:, h] & valid[:, k] & (
                np.linalg.norm(th[:, h] - th[:, k], axis=1) <= 1e-9 * np.linalg.norm(th[:, k], axis=1)) & (
                np.linalg.norm(Rh[:, h] - Rh[:, k], axis=(1, 2)) <= 1e-9)
            if np.any(same):
                valid[same, h] = False
                score[same, h] = np.inf
                for arr in (Rh, th, dist, beta, cpa, cpb):
                    arr[same, h] = np.nan
    # best first
    order = np.argsort(score, axis=1, kind="stable")
    take = lambda x: np.take_along_axis(x, order.reshape(order.shape + (1,) * (x.ndim - 2)), axis=1)
    Rh, th, score, valid, front, dist, beta, cpa, cpb, iters, computed = (
        take(x) for x in (Rh, th, score, valid, front, dist, beta, cpa, cpb, iters, computed))
    hyp = Hypotheses(R_ab=Rh, t_ab=th, score=score, valid=valid, distance=dist, beta=beta, camera_point_a=cpa,
                     camera_point_b=cpb, iterations=iters, in_front=front)
    status = pre_status.astype(object)
    detail = pre_detail.astype(object)
    todo = pre_status == ""
    has = valid[:, 0]
    any_comp = np.any(computed, axis=1)
    status[todo & ~has & any_comp] = "behind_camera"
    detail[todo & ~has & any_comp] = "every candidate puts an LED behind a camera"
    status[todo & ~any_comp] = "no_solution"
    detail[todo & ~any_comp] = "the distance equation has no positive root (or the camera point did not converge)"
    sharp = todo & has & (np.abs(beta[:, 0]) > max_beta)
    status[sharp] = "ill_conditioned"
    detail[sharp] = [f"sharp beta: B seen {np.degrees(abs(b)):.1f} deg off the normal of A's rod "
                     f"(limit {np.degrees(max_beta):.1f})" for b in beta[sharp, 0]]
    good = todo & has & ~sharp
    status[good] = "ok"
    detail[good] = ""
    status = status.astype(str)
    detail = detail.astype(str)
    finite = np.isin(status, list(FINITE_POSE))
    R_best = np.where(finite[:, None, None], Rh[:, 0], np.nan)
    t_best = np.where(finite[:, None], th[:, 0], np.nan)
    return hyp, status, detail, np.where(finite, score[:, 0], np.inf), R_best, t_best


def closed_form(rays_a, rays_b, rig_a, rig_b, method: str = "exact", *,
                min_separation: float = MIN_SEPARATION_RAD, max_beta: float = MAX_BETA_RAD,
                max_iter: int = MAX_ITER, tol: float = TOL) -> ClosedFormResult:
    """Every closed-form candidate pose of B in A from the four unit rays.

    Args:
        rays_a: (N, 2, 3) or (2, 3) rig A's rays to [B's L, B's R] (A's frame;
            need not be unit, must point towards the LEDs).
        rays_b: (N, 2, 3) or (2, 3) rig B's rays to [A's L, A's R] (B's frame).
        rig_a, rig_b: :class:`markercl.rig.Rig` or :class:`RigGeometry`
            (one per problem, batch size N, or shared).
        method: ``"exact"`` (default), ``"paper"`` or ``"paper_eq26"``
            (module docstring).
        min_separation: two rays of one image closer than this angle
            (radians) make the row ``"degenerate"``.
        max_beta: ``|beta|`` (eq. 6) above this makes the row
            ``"ill_conditioned"`` (B seen almost along A's rod).
        max_iter, tol: camera-point iteration of the exact method (``tol``
            on the change of the unit ray).

    Returns:
        :class:`ClosedFormResult`; N = 1 for (2, 3) inputs. Statuses:
        ``ok``, ``ill_conditioned`` (finite pose), ``invalid_input``,
        ``degenerate``, ``behind_camera``, ``no_solution`` (NaN pose); see
        :data:`markercl.solver.status.STATUSES`.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    ra = as_ray_pairs(rays_a, "rays_a")
    rb = as_ray_pairs(rays_b, "rays_b")
    if ra.shape[0] != rb.shape[0]:
        raise ValueError(f"rays_a has {ra.shape[0]} rows, rays_b {rb.shape[0]}")
    n = ra.shape[0]
    ga = as_geometry(rig_a, n, "rig_a")
    gb = as_geometry(rig_b, n, "rig_b")
    a1, a2 = V.soa(ra[:, 0]), V.soa(ra[:, 1])
    b1, b2 = V.soa(rb[:, 0]), V.soa(rb[:, 1])
    pre_status = np.full(n, "", dtype=object)
    pre_detail = np.full(n, "", dtype=object)
    with np.errstate(invalid="ignore"):
        sep_a = V.vec_angle(a1, a2)
        sep_b = V.vec_angle(b1, b2)
        finite = np.all(np.isfinite(ra), axis=(1, 2)) & np.all(np.isfinite(rb), axis=(1, 2))
    pre_status[~finite] = "invalid_input"
    pre_detail[~finite] = "a ray is not finite (pixel outside the invertible image, or missing)"
    close = finite & ((sep_a < min_separation) | (sep_b < min_separation))
    pre_status[close] = "degenerate"
    pre_detail[close] = [f"LED images {min(x, y):.2e} rad apart in {'A' if x <= y else 'B'}'s image "
                         f"(limit {min_separation:.1e})" for x, y in zip(sep_a[close], sep_b[close])]
    if method.startswith("paper"):
        from markercl.solver.paper import paper_core

        fwd = (a1[2] > 0) & (a2[2] > 0) & (b1[2] > 0) & (b2[2] > 0)
        bad = (pre_status == "") & ~fwd
        pre_status[bad] = "degenerate"
        pre_detail[bad] = "the paper's image-plane interpolation (eqs. 1-2) needs rays in front of the camera"
        cores = paper_core(a1, a2, b1, b2, ga, gb, correction=(method == "paper_eq26"))
    else:
        cores = exact_core(a1, a2, b1, b2, ga, gb, max_iter=max_iter, tol=tol)
    hyp, status, detail, score, R_best, t_best = _finish(method, a1, a2, b1, b2, ga, gb, cores,
                                                         pre_status.astype(str), pre_detail.astype(str), max_beta)
    return ClosedFormResult(method=method, R_ab=R_best, t_ab=t_best, status=status, detail=detail, score=score,
                            alpha=sep_b, separation_a=sep_a, separation_b=sep_b, hypotheses=hyp)


def consistency_score(rays_a, rays_b, rig_a, rig_b) -> np.ndarray:
    """(N,) the cheapest check that four rays (and their L/R labels) belong to one pose.

    The RMS angle (radians) between the four measured rays and those
    predicted by the best exact closed-form candidate; ``inf`` where there is
    none (wrong geometry, LED behind a camera). With noise sigma (radians,
    about sigma_px / f) a right labelling scores about ``sigma / 2`` (two
    redundant coordinates among eight). Note that swapping L and R in *both*
    images of symmetric rigs yields another nearly consistent pose (B turned
    about the line of sight by about 180 degrees); see ``docs/solver.md``.
    """
    return closed_form(rays_a, rays_b, rig_a, rig_b, "exact").score
