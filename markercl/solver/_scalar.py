"""One pose on Python floats: the exact closed form, the refinement and its covariance for N = 1.

The batched solvers (:mod:`~markercl.solver.closedform`, :mod:`~markercl.solver.refinement`)
vectorise over the batch axis; for a single pose numpy's cost per call (about a microsecond,
hundreds of calls per pose) is the whole time. Here is the same arithmetic on Python floats and
tuples, in the same order as the batched code wherever the order is free, except ``J^T J`` and
``J^T r`` (one numpy product each, cheaper than 200 products in Python) and the 6 x 6 Cholesky
kernels (unrolled, :mod:`markercl.solver._vec`). The two paths differ only in the rounding of a
few sums (numpy's matrix products use BLAS); ``tests/test_solver_one.py`` checks them against
each other on thousands of seeded problems. The batched path is the reference; nothing here is
public.

Where numpy would quietly produce an infinity or NaN from a zero division or the square root of a
negative number (degenerate input), Python raises ``ArithmeticError`` or ``ValueError``; the
caller (:mod:`markercl.solver.one`) then solves that pose with the batched path. The few places
where such values are part of the normal flow (no real root of the distance equation, a
camera-point change of exactly zero) use :func:`_sqrt` and :func:`_div`, which behave as numpy.
"""

from __future__ import annotations

import functools
import math
import weakref
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from markercl import _compiled as _switch
from markercl.solver._vec import cholesky_6, cholesky_inverse_6, cholesky_solve_6
from markercl.solver.closedform import (
    ACCEPT_TOL,
    FLOOR_TOL,
    MIN_ITER,
    NEWTON_FIRST,
    NEWTON_NEXT,
)
from markercl.solver.refinement import LAMBDA0
from markercl.solver.rigs import RigGeometry

if TYPE_CHECKING:
    from collections.abc import Sequence

    from markercl.rig import Rig

nan = math.nan
inf = math.inf
Vec = tuple[float, float, float]


# ------------------------------------------------------------ numpy semantics
def _sqrt(x: float) -> float:
    """``np.sqrt``: NaN for a negative or NaN argument."""
    return math.sqrt(x) if x >= 0.0 else nan


def _div(a: float, b: float) -> float:
    """``a / b`` as numpy divides (signed infinities, NaN for 0 / 0)."""
    try:
        return a / b
    except ZeroDivisionError:
        if a != a or a == 0.0:
            return nan
        return math.copysign(inf, a) * math.copysign(1.0, b)


def _fmax(a: float, b: float) -> float:
    """``np.maximum``: NaN if either is NaN."""
    return a if (a >= b or a != a) else b


def _fmin(a: float, b: float) -> float:
    """``np.minimum``: NaN if either is NaN."""
    return a if (a <= b or a != a) else b


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec) -> Vec:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


def _vec_angle(x: Vec, y: Vec) -> float:
    c = _cross(x, y)
    return math.atan2(math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), _dot(x, y))


# ----------------------------------------------------------------------- rigs
class Rig1(NamedTuple):
    """A :class:`~markercl.solver.rigs.RigGeometry` of batch size 1 in Python floats."""

    L: Vec
    R: Vec
    u: Vec
    S: Vec
    d: float
    d_L: float
    d_R: float
    collinear: bool


_RIGS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def rig_floats(g: RigGeometry) -> Rig1:
    """The floats of a shared rig geometry (cached: geometries are immutable)."""
    try:
        return _RIGS[g]
    except KeyError:
        pass
    v = [tuple(float(x) for x in a[:, 0]) for a in (g.L, g.R, g.u, g.S)]
    r = Rig1(*v, float(g.d[0]), float(g.d_L[0]), float(g.d_R[0]), bool(g.collinear))
    _RIGS[g] = r
    return r


_LEDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def leds(rig: Rig) -> tuple[Vec, Vec]:
    """A :class:`markercl.rig.Rig`'s LEDs ``(L, R)`` as float tuples (cached: rigs are immutable)."""
    try:
        return _LEDS[rig]
    except KeyError:
        pass
    out = (tuple(rig.L.tolist()), tuple(rig.R.tolist()))
    _LEDS[rig] = out
    return out


# ----------------------------------------------------------------- closed form
class Candidate(NamedTuple):
    """One closed-form candidate (a slot of :class:`~markercl.solver.closedform.Hypotheses`)."""

    R: tuple[float, ...] | None  # 9 floats, row-major; None for an empty slot
    t: Vec | None
    score: float
    valid: bool
    beta: float
    camera_point: Vec | None
    iterations: int
    in_front: bool
    computed: bool


EMPTY = Candidate(None, None, inf, False, nan, None, 0, False, False)


def _distance_roots(c: Vec, cot: float, ga: Rig1) -> tuple[float, float]:
    """:func:`markercl.solver.closedform.distance_roots` for one ray."""
    cu = _dot(c, ga.u)
    s = math.sqrt(_fmax(1.0 - cu * cu, 0.0))
    e = 0.5 * (ga.d_L - ga.d_R)
    if ga.collinear:
        B = 2.0 * cu * e - ga.d * s * cot
        C = -ga.d_L * ga.d_R + 0.0 * cu
    else:
        sig = _dot(c, ga.S)
        sig_s = sig / s if s > 0 else 0.0
        B = 2.0 * (cu * e + sig) - ga.d * s * cot
        C = e * e + _dot(ga.S, ga.S) - ga.d * cot * sig_s - 0.25 * ga.d * ga.d
    D = B * B - 4.0 * C
    q = -0.5 * (B + math.copysign(_sqrt(D), B))
    r2 = _div(C, q)
    return _fmax(q, r2), _fmin(q, r2)


def _distance_newton(l: float, c: Vec, cot: float, ga: Rig1, steps: int) -> tuple[float, float]:
    """:func:`markercl.solver.closedform.distance_newton` for one ray of an offset rig."""
    cu = _dot(c, ga.u)
    s2 = _fmax(1.0 - cu * cu, 0.0)
    e = 0.5 * (ga.d_L - ga.d_R)
    sig = _dot(c, ga.S)
    SS = _dot(ga.S, ga.S)
    err = inf
    for _ in range(steps):
        rho = math.sqrt(_fmax(l * l * s2 + 2.0 * l * sig + SS, 0.0))
        g = l * cu + e
        h = g * g + l * l * s2 + 2.0 * l * sig + SS - ga.d * cot * rho - 0.25 * ga.d * ga.d
        dh = 2.0 * cu * g + 2.0 * l * s2 + 2.0 * sig - ga.d * cot * (l * s2 + sig) / rho
        step = h / dh
        l = l - step
        err = abs(step) / abs(l)
    return l, err


def _distance(c: Vec, l_prev: float | None, cot: float, ga: Rig1, root: int, first: bool):
    """:func:`markercl.solver.closedform._distance` for one ray: ``(l, l_err or None)``."""
    if ga.collinear:
        lb, ls = _distance_roots(c, cot, ga)
        return (lb if root == 0 else ls), None
    if first:
        lb, ls = _distance_roots(c, cot, ga)
        return _distance_newton(lb if root == 0 else ls, c, cot, ga, NEWTON_FIRST)
    return _distance_newton(l_prev, c, cot, ga, NEWTON_NEXT)


def _b_coefficients(x: Vec, b1: Vec, b2: Vec, m: Vec, sb2: float) -> Vec:
    p1 = _dot(x, b1)
    p2 = _dot(x, b2)
    g = _dot(b1, b2)
    return ((p1 - g * p2) / sb2, (p2 - g * p1) / sb2, _dot(x, m) / sb2)


def _plane_step(p, q, C, ga: Rig1, gb: Rig1, root: int):
    """:func:`markercl.solver.closedform._plane_step` for one pose: ``(l, p, q, delta)``."""
    g, ua1, ua2, Lua1, Lua2, Rua1, Rua2, tau, k1, k2, k3, dcot = C
    ac1 = p + q * g
    ac2 = p * g + q
    cu = p * ua1 + q * ua2
    s = math.sqrt(_fmax(1.0 - cu * cu, 0.0))
    dLA, dRA = ga.d_L, ga.d_R
    B = (dLA - dRA) * cu - dcot * s
    sq = _sqrt(B * B + 4.0 * dLA * dRA)
    qq = -0.5 * (B + math.copysign(sq, B))
    r2 = _div(-dLA * dRA, qq)
    l = _fmax(qq, r2) if root == 0 else _fmin(qq, r2)
    lcu = l * cu
    ll = l * l
    in1 = 1.0 / math.sqrt(dLA * dLA + 2.0 * dLA * lcu + ll)
    in2 = 1.0 / math.sqrt(dRA * dRA - 2.0 * dRA * lcu + ll)
    lac1 = l * ac1
    lac2 = l * ac2
    a1v1 = (Lua1 - lac1) * in1
    a2v1 = (Lua2 - lac2) * in1
    a1v2 = (Rua1 - lac1) * in2
    a2v2 = (Rua2 - lac2) * in2
    f = (ga.d * tau) * l * in1 * in2
    a1w = k1 * a1v1 + k2 * a1v2 + k3 * (f * q)
    a2w = k1 * a2v1 + k2 * a2v2 - k3 * (f * p)
    P = gb.d_R * (lac1 - gb.d_L * a1w)
    Q = gb.d_L * (lac2 + gb.d_R * a2w)
    inv = 1.0 / math.sqrt(P * P + Q * Q + 2.0 * g * P * Q)
    pn = P * inv
    qn = Q * inv
    dp = pn - p
    dq = qn - q
    return l, pn, qn, dp * dp + dq * dq + 2.0 * g * dp * dq


def _vector_step(c: Vec, l_prev, C, ga: Rig1, gb: Rig1, root: int, first: bool):
    """:func:`markercl.solver.closedform._exact_step` for one pose: ``(l, c_new, delta, l_err)``."""
    a1, a2, cot, ku, kS = C
    l, l_err = _distance(c, l_prev, cot, ga, root, first)
    t = (l * c[0], l * c[1], l * c[2])
    v1 = _unit((ga.L[0] - t[0], ga.L[1] - t[1], ga.L[2] - t[2]))
    v2 = _unit((ga.R[0] - t[0], ga.R[1] - t[1], ga.R[2] - t[2]))
    m = _cross(v1, v2)
    k1, k2, k3 = ku
    w0 = k1 * v1[0] + k2 * v2[0] + k3 * m[0]
    w1 = k1 * v1[1] + k2 * v2[1] + k3 * m[1]
    w2 = k1 * v1[2] + k2 * v2[2] + k3 * m[2]
    dL, dR = gb.d_L, gb.d_R
    if gb.collinear:
        X1 = (t[0] - dL * w0, t[1] - dL * w1, t[2] - dL * w2)
        X2 = (t[0] + dR * w0, t[1] + dR * w1, t[2] + dR * w2)
    else:
        k1, k2, k3 = kS
        sB = (
            k1 * v1[0] + k2 * v2[0] + k3 * m[0],
            k1 * v1[1] + k2 * v2[1] + k3 * m[1],
            k1 * v1[2] + k2 * v2[2] + k3 * m[2],
        )
        tF0, tF1, tF2 = t[0] - sB[0], t[1] - sB[1], t[2] - sB[2]
        X1 = (tF0 - dL * w0, tF1 - dL * w1, tF2 - dL * w2)
        X2 = (tF0 + dR * w0, tF1 + dR * w1, tF2 + dR * w2)
    lam1 = _dot(a1, X1)
    lam2 = _dot(a2, X2)
    k1, k2 = dR * lam1, dL * lam2
    F = (k1 * a1[0] + k2 * a2[0], k1 * a1[1] + k2 * a2[1], k1 * a1[2] + k2 * a2[2])
    if not gb.collinear:
        d = gb.d
        F = (F[0] / d + sB[0], F[1] / d + sB[1], F[2] / d + sB[2])
    cn = _unit(F)
    dc = (cn[0] - c[0], cn[1] - c[1], cn[2] - c[2])
    return l, cn, _dot(dc, dc), l_err


def _exact_root(root, l0, c0, a1, a2, ga, gb, Cp, Cv, Eb, cot, max_iter, tol):
    """One root of :func:`markercl.solver.closedform.exact_core`: ``(ok, R, t, c, iters)`` (None: no start)."""
    if not (l0 == l0 and abs(l0) != inf and l0 > 0):
        return None
    plane = Cp is not None
    if plane:
        g = Cp[0]
        P0, Q0 = gb.d_R + 0.0 * g, gb.d_L + 0.0 * g
        nrm = math.sqrt(P0 * P0 + Q0 * Q0 + 2.0 * g * P0 * Q0)
        p, q = P0 / nrm, Q0 / nrm
    else:
        c = c0
    tol2, floor2, acc2 = tol * tol, FLOOR_TOL * FLOOR_TOL, ACCEPT_TOL * ACCEPT_TOL
    l = None
    prev = nan
    first_fail = False
    ok = False
    iters = 0
    l_fin = nan
    for it in range(1, max_iter + 1):
        if plane:
            l, p, q, delta = _plane_step(p, q, Cp, ga, gb, root)
            l_err = None
        else:
            l, c, delta, l_err = _vector_step(c, l, Cv, ga, gb, root, it == 1)
        if it == 1 and l_err is not None:
            first_fail = l_err > 1e-10
        if it < MIN_ITER:
            prev = delta
            continue
        rate = _div(delta, prev)
        conv = (delta <= tol2) or (rate < 0.25 and delta * rate <= tol2) or (rate >= 1 and delta <= floor2)
        fail = not (delta == delta and abs(delta) != inf) or not (l > 0) or first_fail
        if it >= 4:
            fail = fail or (rate >= 1 and delta > floor2)
        if conv or fail or it == max_iter:
            ok = (conv or delta <= acc2) and not fail
            iters = it
            l_fin = l
            break
        prev = delta
    if plane:
        c = (p * a1[0] + q * a2[0], p * a1[1] + q * a2[1], p * a1[2] + q * a2[2])
    if not ok:
        return (False, None, None, c, iters)
    ld, lerr = _distance(c, None if ga.collinear else l_fin, cot, ga, root, ga.collinear)
    t = (ld * c[0], ld * c[1], ld * c[2])
    v1 = _unit((ga.L[0] - t[0], ga.L[1] - t[1], ga.L[2] - t[2]))
    v2 = _unit((ga.R[0] - t[0], ga.R[1] - t[1], ga.R[2] - t[2]))
    e1 = _unit((v1[0] + v2[0], v1[1] + v2[1], v1[2] + v2[2]))
    e2 = _unit((v1[0] - v2[0], v1[1] - v2[1], v1[2] - v2[2]))
    e3 = _cross(e1, e2)
    f1, f2, f3 = Eb
    R = (
        e1[0] * f1[0] + e2[0] * f2[0] + e3[0] * f3[0],
        e1[0] * f1[1] + e2[0] * f2[1] + e3[0] * f3[1],
        e1[0] * f1[2] + e2[0] * f2[2] + e3[0] * f3[2],
        e1[1] * f1[0] + e2[1] * f2[0] + e3[1] * f3[0],
        e1[1] * f1[1] + e2[1] * f2[1] + e3[1] * f3[1],
        e1[1] * f1[2] + e2[1] * f2[2] + e3[1] * f3[2],
        e1[2] * f1[0] + e2[2] * f2[0] + e3[2] * f3[0],
        e1[2] * f1[1] + e2[2] * f2[1] + e3[2] * f3[1],
        e1[2] * f1[2] + e2[2] * f2[2] + e3[2] * f3[2],
    )
    okd = ld > 0 and (lerr is None or lerr <= 1e-12)
    return (okd, R, t, c, iters)


def _score(R, t: Vec, a1: Vec, a2: Vec, gb: Rig1) -> tuple[float, bool]:
    """:func:`markercl.solver.closedform._score` with B's rays exact by construction."""
    if gb.collinear:
        u0, u1, u2 = gb.u
        w0 = R[0] * u0 + R[1] * u1 + R[2] * u2
        w1 = R[3] * u0 + R[4] * u1 + R[5] * u2
        w2 = R[6] * u0 + R[7] * u1 + R[8] * u2
        dL, dR = gb.d_L, gb.d_R
        X1 = (t[0] - dL * w0, t[1] - dL * w1, t[2] - dL * w2)
        X2 = (t[0] + dR * w0, t[1] + dR * w1, t[2] + dR * w2)
    else:
        L0, L1, L2 = gb.L
        R0, R1, R2 = gb.R
        X1 = (
            R[0] * L0 + R[1] * L1 + R[2] * L2 + t[0],
            R[3] * L0 + R[4] * L1 + R[5] * L2 + t[1],
            R[6] * L0 + R[7] * L1 + R[8] * L2 + t[2],
        )
        X2 = (
            R[0] * R0 + R[1] * R1 + R[2] * R2 + t[0],
            R[3] * R0 + R[4] * R1 + R[5] * R2 + t[1],
            R[6] * R0 + R[7] * R1 + R[8] * R2 + t[2],
        )
    u1 = _unit(X1)
    u2 = _unit(X2)
    d1 = (u1[0] - a1[0], u1[1] - a1[1], u1[2] - a1[2])
    d2 = (u2[0] - a2[0], u2[1] - a2[1], u2[2] - a2[2])
    sq = _dot(d1, d1) + _dot(d2, d2)
    return math.sqrt(0.25 * sq), (_dot(a1, X1) > 0) and (_dot(a2, X2) > 0)


def _ray_pair(r) -> tuple[Vec, Vec, bool]:
    """Two rays (nested sequences) -> two unit rays and whether both are finite and non-zero."""
    out = []
    ok = True
    for x in r:
        x = (float(x[0]), float(x[1]), float(x[2]))
        n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        if not (n == n and n != inf and n > 0):
            ok = False
            out.append((nan, nan, nan))
        else:
            out.append((x[0] / n, x[1] / n, x[2] / n))
    return out[0], out[1], ok


def closed_form_one(
    rays_a: Sequence[Sequence[float]],
    rays_b: Sequence[Sequence[float]],
    ga: Rig1,
    gb: Rig1,
    min_separation: float,
    max_beta: float,
    max_iter: int,
    tol: float,
) -> tuple[str, str, float, float, list[Candidate]]:
    """The exact closed form of one pose, as :func:`markercl.solver.closedform.closed_form` computes row 0.

    Returns ``(status, detail, sep_a, sep_b, [candidate, candidate])``, the candidates best first.
    """
    a1, a2, fa = _ray_pair(rays_a)
    b1, b2, fb = _ray_pair(rays_b)
    sep_a = _vec_angle(a1, a2)
    sep_b = _vec_angle(b1, b2)
    if not (fa and fb):
        return "invalid_input", _DETAIL_INVALID, sep_a, sep_b, [EMPTY, EMPTY]
    if not (sep_a >= min_separation and sep_b >= min_separation):
        return (
            "degenerate",
            _detail("degenerate", sep_a, sep_b, nan, min_separation, max_beta),
            sep_a,
            sep_b,
            [EMPTY, EMPTY],
        )
    # exact_core
    mb = _cross(b1, b2)
    sb2 = _dot(mb, mb)
    cot = _dot(b1, b2) / math.sqrt(sb2)
    ku = _b_coefficients(gb.u, b1, b2, mb, sb2)
    dR, dL = gb.d_R, gb.d_L
    c0 = _unit((dR * a1[0] + dL * a2[0], dR * a1[1] + dL * a2[1], dR * a1[2] + dL * a2[2]))
    lb0, ls0 = _distance_roots(c0, cot, ga)
    Cp = Cv = None
    if ga.collinear and gb.collinear:
        g = _dot(a1, a2)
        ua1, ua2 = _dot(a1, ga.u), _dot(a2, ga.u)
        tau = _dot(a1, _cross(ga.u, a2))
        Cp = (g, ua1, ua2, -ga.d_L * ua1, -ga.d_L * ua2, ga.d_R * ua1, ga.d_R * ua2, tau, *ku, ga.d * cot)
    else:
        kS = None if gb.collinear else _b_coefficients(gb.S, b1, b2, mb, sb2)
        Cv = (a1, a2, cot, ku, kS)
    f1 = _unit((b1[0] + b2[0], b1[1] + b2[1], b1[2] + b2[2]))
    f2 = _unit((b1[0] - b2[0], b1[1] - b2[1], b1[2] - b2[2]))
    Eb = (f1, f2, _cross(f1, f2))
    cands = []
    for root, l0 in ((0, lb0), (1, ls0)):
        core = _exact_root(root, l0, c0, a1, a2, ga, gb, Cp, Cv, Eb, cot, max_iter, tol)
        if core is None or not core[0]:
            cands.append(EMPTY)
            continue
        _, R, t, c, iters = core
        sc, fr = _score(R, t, a1, a2, gb)
        fin = sc == sc and sc != inf
        if fin and fr:
            beta = math.asin(min(max(_dot(c, ga.u), -1.0), 1.0))
            cands.append(Candidate(R, t, sc, True, beta, c, iters, True, True))
        else:
            cands.append(Candidate(None, None, inf, False, nan, None, iters, False, fin))
    c0_, c1_ = cands
    # two roots that iterated to the same fixed point are one candidate
    if c0_.valid and c1_.valid:
        dt = math.sqrt(sum((c1_.t[i] - c0_.t[i]) ** 2 for i in range(3)))
        dR = math.sqrt(sum((c1_.R[i] - c0_.R[i]) ** 2 for i in range(9)))
        if dt <= 1e-9 * math.sqrt(_dot(c0_.t, c0_.t)) and dR <= 1e-9:
            c1_ = c1_._replace(R=None, t=None, score=inf, valid=False, beta=nan, camera_point=None)
    if c1_.score < c0_.score:
        c0_, c1_ = c1_, c0_
    if not c0_.valid:
        status = "behind_camera" if c0_.computed or c1_.computed else "no_solution"
    else:
        status = "ill_conditioned" if abs(c0_.beta) > max_beta else "ok"
    return status, _detail(status, sep_a, sep_b, c0_.beta, min_separation, max_beta), sep_a, sep_b, [c0_, c1_]


def _detail(status: str, sep_a: float, sep_b: float, beta: float, min_separation: float, max_beta: float) -> str:
    """The detail of a closed form's ``status`` (:func:`closed_form_one`, :func:`unpack_row`), from the
    rays' separations and the best candidate's ``beta``."""
    if status == "ok":
        return ""
    if status == "ill_conditioned":
        return (
            f"sharp beta: B seen {math.degrees(abs(beta)):.1f} deg off the normal of A's rod "
            f"(limit {math.degrees(max_beta):.1f})"
        )
    if status == "degenerate":
        which = "A" if sep_a <= sep_b else "B"
        return f"LED images {min(sep_a, sep_b):.2e} rad apart in {which}'s image (limit {min_separation:.1e})"
    return {"behind_camera": _DETAIL_BEHIND, "no_solution": _DETAIL_NO_ROOT}.get(status, _DETAIL_INVALID)


_DETAIL_INVALID = "a ray is not finite or zero (pixel outside the invertible image, or missing)"
_DETAIL_BEHIND = "every candidate puts an LED behind a camera"
_DETAIL_NO_ROOT = "the distance equation has no positive root (or the camera point did not converge)"


def _smoke_closed(k) -> None:
    """Compile :func:`markercl.solver._closed_numba.closed_forms` for what :func:`closed_form_packed` passes."""
    z6, z16 = np.zeros((1, 6)), np.zeros(16)
    k.closed_forms(z6, z6, z16, z16, 0.0, 0.0, 1, 0.0, _KERNEL_CONSTS)


@functools.cache
def _load_compiled():
    """:mod:`markercl.solver._closed_numba`, compiled, or None (:func:`markercl._compiled.load_kernel`)."""
    return _switch.load_kernel(
        "markercl.solver._closed_numba", _smoke_closed, "the compiled closed form", "the Python kernel"
    )


# the switch (one for all of markercl's compiled kernels) and the batch rule live in markercl._compiled
_USE_COMPILED = _switch._USE_COMPILED
set_compiled = _switch.set_compiled
batch_choice = _switch.batch_choice
COMPILED_MIN_FRAMES = _switch.COMPILED_MIN_FRAMES


def _compiled():
    """The compiled kernel's module if it is to be used (:func:`set_compiled`), else None."""
    if _switch.switched_off():
        return None
    return _load_compiled()


# the iteration's constants as this module uses them (imported from closedform), for the compiled kernel
_KERNEL_CONSTS = np.array([ACCEPT_TOL, FLOOR_TOL, MIN_ITER, NEWTON_FIRST, NEWTON_NEXT], dtype=np.float64)

_GEO: dict = {}  # id(Rig1) -> (Rig1, its packed array) for the compiled kernel


def _geo(g: Rig1) -> np.ndarray:
    """A :class:`Rig1` packed as the compiled kernel's ``(16,)`` array (cached per object)."""
    hit = _GEO.get(id(g))
    if hit is not None and hit[0] is g:
        return hit[1]
    a = np.array((*g.L, *g.R, *g.u, *g.S, g.d, g.d_L, g.d_R, 1.0 if g.collinear else 0.0), dtype=np.float64)
    if len(_GEO) > 64:
        _GEO.clear()
    _GEO[id(g)] = (g, a)
    return a


def _candidate(v: list, o: int) -> Candidate:
    """Candidate ``o`` of a compiled row (``_closed_numba.CAND`` values from ``o``)."""
    if v[o + 16] != 0.0:
        return Candidate(
            tuple(v[o : o + 9]),
            tuple(v[o + 9 : o + 12]),
            v[o + 15],
            True,
            v[o + 17],
            tuple(v[o + 12 : o + 15]),
            int(v[o + 18]),
            v[o + 19] != 0.0,
            v[o + 20] != 0.0,
        )
    return Candidate(None, None, v[o + 15], False, v[o + 17], None, int(v[o + 18]), v[o + 19] != 0.0, v[o + 20] != 0.0)


def closed_form_rows(
    rays_a: Sequence,
    rays_b: Sequence,
    ga: Rig1,
    gb: Rig1,
    min_separation: float,
    max_beta: float,
    max_iter: int,
    tol: float,
) -> list[list[float]] | None:
    """The compiled closed form (:mod:`markercl.solver._closed_numba`) of each row of ``rays_a``,
    ``rays_b`` (``n`` pairs of two rays, nested sequences or ``(n, 2, 3)`` arrays) as its packed rows
    (:func:`unpack_row` makes each what :func:`closed_form_one` returns; ``row[0]`` is the status code of
    ``STATUS``, ``row[3:]`` the best candidate: ``R`` 9, ``t`` 3, camera point 3, score, ...), or
    ``None`` without numba. Raises as :func:`closed_form_one` does."""
    out = closed_form_packed(rays_a, rays_b, ga, gb, min_separation, max_beta, max_iter, tol)
    return None if out is None else out.tolist()


def closed_form_packed(
    rays_a: Sequence,
    rays_b: Sequence,
    ga: Rig1,
    gb: Rig1,
    min_separation: float,
    max_beta: float,
    max_iter: int,
    tol: float,
) -> np.ndarray | None:
    """:func:`closed_form_rows` as the compiled kernel returns them: one ``(n, 3 + 2 * 21)`` float64
    array (row ``r`` is packed row ``r``: status code, the two separations, then the two candidates
    of ``_closed_numba.CAND`` values each), for a caller that reads a few columns of every row
    without unpacking each; ``None`` without numba. Raises as :func:`closed_form_one` does."""
    k = _compiled()
    if k is None:
        return None
    ra = np.asarray(rays_a, dtype=np.float64).reshape(-1, 6)
    rb = np.asarray(rays_b, dtype=np.float64).reshape(-1, 6)
    return k.closed_forms(
        ra, rb, _geo(ga), _geo(gb), float(min_separation), float(max_beta), int(max_iter), float(tol), _KERNEL_CONSTS
    )


def unpack_row(
    v: list[float], min_separation: float, max_beta: float
) -> tuple[str, str, float, float, list[Candidate]]:
    """A packed row of :func:`closed_form_rows` as :func:`closed_form_one` returns it (the same
    status, detail and candidates)."""
    status = STATUS[int(v[0])]
    c0, c1 = _candidate(v, 3), _candidate(v, 3 + _CAND)
    return status, _detail(status, v[1], v[2], c0.beta, min_separation, max_beta), v[1], v[2], [c0, c1]


def closed_forms(
    rays_a: Sequence,
    rays_b: Sequence,
    ga: Rig1,
    gb: Rig1,
    min_separation: float,
    max_beta: float,
    max_iter: int,
    tol: float,
) -> list[tuple[str, str, float, float, list[Candidate]]]:
    """:func:`closed_form_one` of each row of ``rays_a``, ``rays_b`` (``n`` pairs of two rays each),
    compiled by numba when it is installed (:func:`closed_form_rows`: the same arithmetic, bit for
    bit), else by :func:`closed_form_one` row by row. Raises as :func:`closed_form_one` does
    (``ArithmeticError``, ``ValueError``) on input it cannot divide through."""
    rows = closed_form_rows(rays_a, rays_b, ga, gb, min_separation, max_beta, max_iter, tol)
    if rows is None:
        return [
            closed_form_one(ra, rb, ga, gb, min_separation, max_beta, max_iter, tol) for ra, rb in zip(rays_a, rays_b)
        ]
    return [unpack_row(v, min_separation, max_beta) for v in rows]


#: the status of each code of a packed row (:func:`closed_form_rows`; ``_closed_numba.STATUS``)
STATUS = ("ok", "ill_conditioned", "behind_camera", "no_solution", "degenerate", "invalid_input")
_CAND = 21  # _closed_numba.CAND


# ------------------------------------------------------------------ refinement
def _so3_exp(w0: float, w1: float, w2: float) -> tuple[float, ...]:
    """:func:`markercl.geometry.so3_exp` of one rotation vector, row-major 9 floats."""
    theta2 = w0 * w0 + w1 * w1 + w2 * w2
    theta = math.sqrt(theta2)
    if theta < 1e-4:
        a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / (theta * theta)
    # I + a K + b K^2, K = [w]x, K^2 = w w^T - |w|^2 I
    return (
        1.0 + b * (-w2 * w2 - w1 * w1),
        -a * w2 + b * (w0 * w1),
        a * w1 + b * (w0 * w2),
        a * w2 + b * (w0 * w1),
        1.0 + b * (-w2 * w2 - w0 * w0),
        -a * w0 + b * (w1 * w2),
        -a * w1 + b * (w0 * w2),
        a * w0 + b * (w1 * w2),
        1.0 + b * (-w1 * w1 - w0 * w0),
    )


def _matmul(A, B) -> tuple[float, ...]:
    """``A @ B`` of 3 x 3 matrices given row-major as 9 floats."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a1 * b3 + a2 * b6,
        a0 * b1 + a1 * b4 + a2 * b7,
        a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6,
        a3 * b1 + a4 * b4 + a5 * b7,
        a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6,
        a6 * b1 + a7 * b4 + a8 * b7,
        a6 * b2 + a7 * b5 + a8 * b8,
    )


class Problem(NamedTuple):
    """The four observations of one pose and their models (see :func:`markercl.solver.refinement.residuals`)."""

    XB: tuple[Vec, Vec]  # B's LEDs in B
    XA: tuple[Vec, Vec]  # A's LEDs in A
    cam_a: object  # markercl.camera.Camera of A's image
    cam_b: object
    obs: tuple[float, ...]  # 8 measured coordinates: A's image L u, v, R u, v, then B's
    w: tuple[float, ...]  # 8 weights 1 / sigma


def _evaluate(R, t, P: Problem, jacobian: bool):
    """Weighted residuals (8 floats) and, with ``jacobian``, the 8 x 6 Jacobian (48 floats, row-major);
    None where a point does not project (the batched path's NaN residual, cost ``inf``)."""
    r = []
    J = []
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
    t0, t1, t2 = t
    obs, w = P.obs, P.w
    proj = P.cam_a._project_one
    for k in range(2):  # A's image of B's LEDs: pi_A(R X_b + t)
        x0, x1, x2 = P.XB[k]
        p0 = x0 * R00 + x1 * R01 + x2 * R02
        p1 = x0 * R10 + x1 * R11 + x2 * R12
        p2 = x0 * R20 + x1 * R21 + x2 * R22
        o = proj(p0 + t0, p1 + t1, p2 + t2, jacobian)
        if o is None:
            return None
        wk = w[2 * k]
        r.append((o[0] - obs[2 * k]) * wk)
        r.append((o[1] - obs[2 * k + 1]) * wk)
        if jacobian:  # rows [p x g, g], g a row of the weighted projection Jacobian
            g0, g1, g2 = o[2] * wk, o[3] * wk, o[4] * wk
            J += (p1 * g2 - p2 * g1, p2 * g0 - p0 * g2, p0 * g1 - p1 * g0, g0, g1, g2)
            g0, g1, g2 = o[5] * wk, o[6] * wk, o[7] * wk
            J += (p1 * g2 - p2 * g1, p2 * g0 - p0 * g2, p0 * g1 - p1 * g0, g0, g1, g2)
    proj = P.cam_b._project_one
    for k in range(2):  # B's image of A's LEDs: pi_B(R^T (X_a - t))
        x0, x1, x2 = P.XA[k]
        q0, q1, q2 = x0 - t0, x1 - t1, x2 - t2
        Q0 = q0 * R00 + q1 * R10 + q2 * R20
        Q1 = q0 * R01 + q1 * R11 + q2 * R21
        Q2 = q0 * R02 + q1 * R12 + q2 * R22
        o = proj(Q0, Q1, Q2, jacobian)
        if o is None:
            return None
        wk = w[4 + 2 * k]
        r.append((o[0] - obs[4 + 2 * k]) * wk)
        r.append((o[1] - obs[5 + 2 * k]) * wk)
        if jacobian:  # rows [h x q, -h], h = R g
            g0, g1, g2 = o[2] * wk, o[3] * wk, o[4] * wk
            h0 = g0 * R00 + g1 * R01 + g2 * R02
            h1 = g0 * R10 + g1 * R11 + g2 * R12
            h2 = g0 * R20 + g1 * R21 + g2 * R22
            J += (h1 * q2 - h2 * q1, h2 * q0 - h0 * q2, h0 * q1 - h1 * q0, -h0, -h1, -h2)
            g0, g1, g2 = o[5] * wk, o[6] * wk, o[7] * wk
            h0 = g0 * R00 + g1 * R01 + g2 * R02
            h1 = g0 * R10 + g1 * R11 + g2 * R12
            h2 = g0 * R20 + g1 * R21 + g2 * R22
            J += (h1 * q2 - h2 * q1, h2 * q0 - h0 * q2, h0 * q1 - h1 * q0, -h0, -h1, -h2)
    return r, J


def _cost(r) -> float:
    c = 0.0
    for x in r:
        c += x * x
    return c if (c == c and c != inf) else inf


def _normal(J, r) -> tuple[list[list[float]], list[float]]:
    """``J^T J`` (6 x 6 lists) and ``J^T r`` of the 8 x 6 Jacobian ``J`` (48 floats, row-major): one
    numpy product each (the batched path's BLAS calls), far cheaper than 200 products in Python."""
    Jn = np.array(J)
    Jn.shape = (8, 6)
    return (Jn.T @ Jn).tolist(), (Jn.T @ np.array(r)).tolist()


class Refined(NamedTuple):
    """:class:`markercl.solver.refinement.RefineResult` of one pose (covariance as 6 x 6 lists)."""

    R: tuple[float, ...] | None
    t: Vec | None
    residual: float
    covariance: list[list[float]] | None
    iterations: int
    converged: bool
    finite: bool


def refine_one(R: Sequence[float], t: Sequence[float], P: Problem, max_iter: int, tol: float) -> Refined:
    """:func:`markercl.solver.refinement.refine` of one pose (the same Levenberg-Marquardt steps), by the
    compiled kernel (:mod:`markercl.solver._refine_numba`, the same numbers to rounding) when numba is
    installed and compiled kernels are on (:func:`set_compiled`), else in Python."""
    k = _compiled_refine()
    if k is not None:
        return _refine_compiled(k, R, t, P, max_iter, tol)
    e = _evaluate(R, t, P, True)
    if e is None:
        return Refined(None, None, nan, None, 0, False, False)
    r, J = e
    cost = _cost(r)
    if cost == inf:
        return Refined(None, None, nan, None, 0, False, False)
    lam = LAMBDA0
    it = 0
    conv = False
    while True:
        it += 1
        JTJ, g = _normal(J, r)
        A = [row[:] for row in JTJ]
        damp = [lam * max(JTJ[i][i], 1e-300) for i in range(6)]
        for i in range(6):
            A[i][i] += damp[i]
        x = cholesky_solve_6(cholesky_6(A), g)
        ds = [-v for v in x]
        m2 = -sum(ds[i] * g[i] for i in range(6)) - sum(damp[i] * ds[i] * ds[i] for i in range(6))
        R_new = _matmul(_so3_exp(ds[0], ds[1], ds[2]), R)
        t_new = (t[0] + ds[3], t[1] + ds[4], t[2] + ds[5])
        if m2 == m2 and m2 != inf and m2 < tol:  # taken, and the last step
            R, t, out_JTJ, conv = R_new, t_new, JTJ, True
            break
        e2 = _evaluate(R_new, t_new, P, True)
        cost2 = inf if e2 is None else _cost(e2[0])
        if cost2 <= cost * (1.0 + 1e-12):
            R, t, (r, J), cost = R_new, t_new, e2, cost2
            lam = max(lam * 0.1, 1e-12)
        else:
            lam = lam * 10.0
        if lam > 1e12 or it >= max_iter:
            out_JTJ = _normal(J, r)[0]
            break
    e = _evaluate(R, t, P, False)
    if e is None or _cost(e[0]) == inf:
        return Refined(None, None, nan, None, it, False, False)
    s = 0.0
    for ri, wi in zip(e[0], P.w):
        s += (ri / wi) ** 2
    cov = cholesky_inverse_6(cholesky_6(out_JTJ))
    return Refined(R, t, math.sqrt(s / 8.0), cov, it, conv, True)


# ------------------------------------------------------------------ the compiled refinement
def _smoke_refine(k) -> None:
    """Compile :func:`markercl.solver._refine_numba.refine` for the arguments :func:`_refine_compiled` passes."""
    z3, z8 = np.zeros((2, 3)), np.ones(8)
    cam = np.zeros(k.CAM)
    cam.flags.writeable = False  # as Camera._kernel_params: numba compiles read-only arrays apart
    k.refine(np.eye(3).ravel(), np.zeros(3), z3, z3, 0, cam, 1, cam, z8, z8, 1, 1e-4, LAMBDA0)


@functools.cache
def _load_refine():
    """:mod:`markercl.solver._refine_numba`, compiled, or None (:func:`markercl._compiled.load_kernel`)."""
    return _switch.load_kernel(
        "markercl.solver._refine_numba", _smoke_refine, "the compiled refinement", "the Python kernel"
    )


def _compiled_refine():
    """The compiled refinement's module if it is to be used (:func:`set_compiled`), else None."""
    if _switch.switched_off():
        return None
    return _load_refine()


def _refine_compiled(k, R, t, P: Problem, max_iter: int, tol: float) -> Refined:
    """:func:`refine_one` by the compiled kernel ``k``."""
    ca, cb = P.cam_a, P.cam_b
    o = k.refine(
        np.array(R, dtype=np.float64),
        np.array(t, dtype=np.float64),
        np.array(P.XB, dtype=np.float64),
        np.array(P.XA, dtype=np.float64),
        ca._kernel_model,
        ca._kernel_params,
        cb._kernel_model,
        cb._kernel_params,
        np.array(P.obs, dtype=np.float64),
        np.array(P.w, dtype=np.float64),
        int(max_iter),
        float(tol),
        LAMBDA0,
    ).tolist()
    it = int(o[49])
    if not o[51]:
        return Refined(None, None, nan, None, it, False, False)
    cov = [o[13 + 6 * i : 19 + 6 * i] for i in range(6)]
    return Refined(tuple(o[0:9]), tuple(o[9:12]), o[12], cov, it, bool(o[50]), True)
