"""The one-pose exact closed form of :mod:`markercl.solver._scalar`, compiled with numba (optional).

:func:`closed_forms` solves several poses (the four labelings of the LED choice, or one pose) in
one call. Each row is :func:`markercl.solver._scalar.closed_form_one` transliterated: the same
floating-point operations in the same order, compiled without ``fastmath`` (no FMA contraction,
no reassociation), so the results are the Python kernel's bit for bit
(``tests/test_solver_numba.py`` checks that on thousands of seeded problems, degenerate ones
included). Where the Python kernel raises (``math.sqrt`` of a negative number, a division by
zero: degenerate input the caller solves with the batched path instead), this one raises too:
``ValueError`` and ``ZeroDivisionError`` (numba's ``error_model="python"``).

Rows are packed in flat ``float64`` arrays (one unboxing per call instead of one per tuple):
:data:`ROW` values per row of output. :func:`markercl.solver._scalar.closed_forms` calls this and
turns each row back into what :func:`~markercl.solver._scalar.closed_form_one` returns (status,
detail strings built from the numbers, candidates).

Importing this module needs numba (the ``fast`` extra); compiled code is cached on disk
(``cache=True``): only the first call after installation pays the compilation (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# no fastmath: the arithmetic is _scalar's, rounding for rounding
_JIT = {"cache": True, "error_model": "python", "nogil": True}

nan = math.nan
inf = math.inf

#: status codes of a row (``STATUS[code]``)
STATUS = ("ok", "ill_conditioned", "behind_camera", "no_solution", "degenerate", "invalid_input")
#: per candidate (a :class:`markercl.solver._scalar.Candidate`): R (9), t (3), camera point (3), score,
#: valid, beta, iterations, in_front, computed; the pose (R, t, camera point) is there iff valid
CAND = 21
#: per row: status, sep_a, sep_b, then the two candidates (best first)
ROW = 3 + 2 * CAND
#: a rig's geometry: L (3), R (3), u (3), S (3), d, d_L, d_R, collinear
GEO = 16


@njit(**_JIT)
def _msqrt(x):
    """``math.sqrt`` as Python computes it: ``ValueError`` for a negative argument."""
    if x < 0.0:
        raise ValueError("math domain error")
    return math.sqrt(x)


@njit(**_JIT)
def _sqrt(x):
    return math.sqrt(x) if x >= 0.0 else nan


@njit(**_JIT)
def _div(a, b):
    if b == 0.0:
        if a != a or a == 0.0:
            return nan
        return math.copysign(inf, a) * math.copysign(1.0, b)
    return a / b


@njit(**_JIT)
def _fmax(a, b):
    return a if (a >= b or a != a) else b


@njit(**_JIT)
def _fmin(a, b):
    return a if (a <= b or a != a) else b


@njit(**_JIT)
def _pmax(a, b):
    """Python's ``max(a, b)`` (the first unless the second is larger)."""
    return b if b > a else a


@njit(**_JIT)
def _pmin(a, b):
    """Python's ``min(a, b)``."""
    return b if b < a else a


@njit(**_JIT)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**_JIT)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(**_JIT)
def _unit(a):
    n = _msqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


@njit(**_JIT)
def _vec_angle(x, y):
    c = _cross(x, y)
    return math.atan2(_msqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), _dot(x, y))


@njit(**_JIT)
def _distance_roots(c, cot, L, R, u, S, d, d_L, d_R, collinear):
    cu = _dot(c, u)
    s = _msqrt(_fmax(1.0 - cu * cu, 0.0))
    e = 0.5 * (d_L - d_R)
    if collinear:
        B = 2.0 * cu * e - d * s * cot
        C = -d_L * d_R + 0.0 * cu
    else:
        sig = _dot(c, S)
        sig_s = sig / s if s > 0 else 0.0
        B = 2.0 * (cu * e + sig) - d * s * cot
        C = e * e + _dot(S, S) - d * cot * sig_s - 0.25 * d * d
    D = B * B - 4.0 * C
    q = -0.5 * (B + math.copysign(_sqrt(D), B))
    r2 = _div(C, q)
    return _fmax(q, r2), _fmin(q, r2)


@njit(**_JIT)
def _distance_newton(l, c, cot, u, S, d, d_L, d_R, steps):
    cu = _dot(c, u)
    s2 = _fmax(1.0 - cu * cu, 0.0)
    e = 0.5 * (d_L - d_R)
    sig = _dot(c, S)
    SS = _dot(S, S)
    err = inf
    for _ in range(steps):
        rho = _msqrt(_fmax(l * l * s2 + 2.0 * l * sig + SS, 0.0))
        g = l * cu + e
        h = g * g + l * l * s2 + 2.0 * l * sig + SS - d * cot * rho - 0.25 * d * d
        dh = 2.0 * cu * g + 2.0 * l * s2 + 2.0 * sig - d * cot * (l * s2 + sig) / rho
        step = h / dh
        l = l - step
        err = abs(step) / abs(l)
    return l, err


@njit(**_JIT)
def _distance(c, l_prev, cot, L, R, u, S, d, d_L, d_R, collinear, root, first, n_first, n_next):
    """``(l, l_err)``; ``l_err`` NaN where the Python kernel gives None (a collinear rig)."""
    if collinear:
        lb, ls = _distance_roots(c, cot, L, R, u, S, d, d_L, d_R, collinear)
        return (lb if root == 0 else ls), nan
    if first:
        lb, ls = _distance_roots(c, cot, L, R, u, S, d, d_L, d_R, collinear)
        return _distance_newton(lb if root == 0 else ls, c, cot, u, S, d, d_L, d_R, n_first)
    return _distance_newton(l_prev, c, cot, u, S, d, d_L, d_R, n_next)


@njit(**_JIT)
def _b_coefficients(x, b1, b2, m, sb2):
    p1 = _dot(x, b1)
    p2 = _dot(x, b2)
    g = _dot(b1, b2)
    return ((p1 - g * p2) / sb2, (p2 - g * p1) / sb2, _dot(x, m) / sb2)


@njit(**_JIT)
def _plane_step(p, q, Cp, gA, gB, root):
    g, ua1, ua2, Lua1, Lua2, Rua1, Rua2, tau, k1, k2, k3, dcot = Cp
    ac1 = p + q * g
    ac2 = p * g + q
    cu = p * ua1 + q * ua2
    s = _msqrt(_fmax(1.0 - cu * cu, 0.0))
    dLA, dRA, dA = gA[13], gA[14], gA[12]
    B = (dLA - dRA) * cu - dcot * s
    sq = _sqrt(B * B + 4.0 * dLA * dRA)
    qq = -0.5 * (B + math.copysign(sq, B))
    r2 = _div(-dLA * dRA, qq)
    l = _fmax(qq, r2) if root == 0 else _fmin(qq, r2)
    lcu = l * cu
    ll = l * l
    in1 = 1.0 / _msqrt(dLA * dLA + 2.0 * dLA * lcu + ll)
    in2 = 1.0 / _msqrt(dRA * dRA - 2.0 * dRA * lcu + ll)
    lac1 = l * ac1
    lac2 = l * ac2
    a1v1 = (Lua1 - lac1) * in1
    a2v1 = (Lua2 - lac2) * in1
    a1v2 = (Rua1 - lac1) * in2
    a2v2 = (Rua2 - lac2) * in2
    f = (dA * tau) * l * in1 * in2
    a1w = k1 * a1v1 + k2 * a1v2 + k3 * (f * q)
    a2w = k1 * a2v1 + k2 * a2v2 - k3 * (f * p)
    dLB, dRB = gB[13], gB[14]
    P = dRB * (lac1 - dLB * a1w)
    Q = dLB * (lac2 + dRB * a2w)
    inv = 1.0 / _msqrt(P * P + Q * Q + 2.0 * g * P * Q)
    pn = P * inv
    qn = Q * inv
    dp = pn - p
    dq = qn - q
    return l, pn, qn, dp * dp + dq * dq + 2.0 * g * dp * dq


@njit(**_JIT)
def _vector_step(c, l_prev, a1, a2, cot, ku, kS, gA, gB, root, first, n_first, n_next):
    LA = (gA[0], gA[1], gA[2])
    RA = (gA[3], gA[4], gA[5])
    uA = (gA[6], gA[7], gA[8])
    SA = (gA[9], gA[10], gA[11])
    l, l_err = _distance(
        c, l_prev, cot, LA, RA, uA, SA, gA[12], gA[13], gA[14], gA[15] != 0.0, root, first, n_first, n_next
    )
    t = (l * c[0], l * c[1], l * c[2])
    v1 = _unit((LA[0] - t[0], LA[1] - t[1], LA[2] - t[2]))
    v2 = _unit((RA[0] - t[0], RA[1] - t[1], RA[2] - t[2]))
    m = _cross(v1, v2)
    k1, k2, k3 = ku
    w0 = k1 * v1[0] + k2 * v2[0] + k3 * m[0]
    w1 = k1 * v1[1] + k2 * v2[1] + k3 * m[1]
    w2 = k1 * v1[2] + k2 * v2[2] + k3 * m[2]
    dL, dR = gB[13], gB[14]
    sB = (0.0, 0.0, 0.0)
    if gB[15] != 0.0:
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
    if gB[15] == 0.0:
        d = gB[12]
        F = (F[0] / d + sB[0], F[1] / d + sB[1], F[2] / d + sB[2])
    cn = _unit(F)
    dc = (cn[0] - c[0], cn[1] - c[1], cn[2] - c[2])
    return l, cn, _dot(dc, dc), l_err


@njit(**_JIT)
def _exact_root(root, l0, c0, a1, a2, gA, gB, plane, Cp, ku, kS, Eb, cot, max_iter, tol, consts, out, o):
    """One root of the exact core, written into ``out[o : o + CAND]`` (candidate layout, no score yet).

    Returns ``(state, c)``: state 0 no start (``None`` in Python), 1 not converged (``(False, ...)``),
    2 a pose (``okd`` true), 3 a pose whose distance failed (``okd`` false).
    """
    if not (l0 == l0 and abs(l0) != inf and l0 > 0):
        return 0, c0
    p = q = 0.0
    c = c0
    if plane:
        g = Cp[0]
        P0, Q0 = gB[14] + 0.0 * g, gB[13] + 0.0 * g
        nrm = _msqrt(P0 * P0 + Q0 * Q0 + 2.0 * g * P0 * Q0)
        p, q = P0 / nrm, Q0 / nrm
    accept_tol, floor_tol = consts[0], consts[1]
    min_iter, n_first, n_next = int(consts[2]), int(consts[3]), int(consts[4])
    tol2, floor2, acc2 = tol * tol, floor_tol * floor_tol, accept_tol * accept_tol
    l = nan
    prev = nan
    first_fail = False
    ok = False
    iters = 0
    l_fin = nan
    for it in range(1, max_iter + 1):
        l_err = nan
        if plane:
            l, p, q, delta = _plane_step(p, q, Cp, gA, gB, root)
        else:
            l, c, delta, l_err = _vector_step(c, l, a1, a2, cot, ku, kS, gA, gB, root, it == 1, n_first, n_next)
        if it == 1 and not plane and gA[15] == 0.0:  # an offset rig's first Newton solve
            first_fail = l_err > 1e-10
        if it < min_iter:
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
    out[o + 18] = iters
    if not ok:
        return 1, c
    LA = (gA[0], gA[1], gA[2])
    RA = (gA[3], gA[4], gA[5])
    uA = (gA[6], gA[7], gA[8])
    SA = (gA[9], gA[10], gA[11])
    collinear = gA[15] != 0.0
    ld, lerr = _distance(
        c, l_fin, cot, LA, RA, uA, SA, gA[12], gA[13], gA[14], collinear, root, collinear, n_first, n_next
    )
    t = (ld * c[0], ld * c[1], ld * c[2])
    v1 = _unit((LA[0] - t[0], LA[1] - t[1], LA[2] - t[2]))
    v2 = _unit((RA[0] - t[0], RA[1] - t[1], RA[2] - t[2]))
    e1 = _unit((v1[0] + v2[0], v1[1] + v2[1], v1[2] + v2[2]))
    e2 = _unit((v1[0] - v2[0], v1[1] - v2[1], v1[2] - v2[2]))
    e3 = _cross(e1, e2)
    f1, f2, f3 = Eb
    for i in range(3):
        for j in range(3):
            out[o + 3 * i + j] = e1[i] * f1[j] + e2[i] * f2[j] + e3[i] * f3[j]
    out[o + 9], out[o + 10], out[o + 11] = t
    out[o + 12], out[o + 13], out[o + 14] = c
    okd = ld > 0 and (collinear or lerr <= 1e-12)
    return (2 if okd else 3), c


@njit(**_JIT)
def _score(out, o, a1, a2, gB):
    """:func:`markercl.solver._scalar._score` of the pose at ``out[o:]``: ``(score, in front)``."""
    R = out[o : o + 9]
    t = (out[o + 9], out[o + 10], out[o + 11])
    if gB[15] != 0.0:
        u0, u1, u2 = gB[6], gB[7], gB[8]
        w0 = R[0] * u0 + R[1] * u1 + R[2] * u2
        w1 = R[3] * u0 + R[4] * u1 + R[5] * u2
        w2 = R[6] * u0 + R[7] * u1 + R[8] * u2
        dL, dR = gB[13], gB[14]
        X1 = (t[0] - dL * w0, t[1] - dL * w1, t[2] - dL * w2)
        X2 = (t[0] + dR * w0, t[1] + dR * w1, t[2] + dR * w2)
    else:
        L0, L1, L2 = gB[0], gB[1], gB[2]
        R0, R1, R2 = gB[3], gB[4], gB[5]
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
    return _msqrt(0.25 * sq), (_dot(a1, X1) > 0) and (_dot(a2, X2) > 0)


@njit(**_JIT)
def _ray(r, k):
    """Ray ``k`` of the row ``r`` (6 values), normalised: ``(ray, finite and non-zero)``."""
    x = (r[3 * k], r[3 * k + 1], r[3 * k + 2])
    n = _msqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    if not (n == n and n != inf and n > 0):
        return (nan, nan, nan), False
    return (x[0] / n, x[1] / n, x[2] / n), True


@njit(**_JIT)
def _row(ra, rb, gA, gB, min_separation, max_beta, max_iter, tol, consts, out):
    """One row of :func:`closed_forms` into ``out`` (``ROW`` values)."""
    a1, fa1 = _ray(ra, 0)
    a2, fa2 = _ray(ra, 1)
    b1, fb1 = _ray(rb, 0)
    b2, fb2 = _ray(rb, 1)
    sep_a = _vec_angle(a1, a2)
    sep_b = _vec_angle(b1, b2)
    out[1] = sep_a
    out[2] = sep_b
    o0, o1 = 3, 3 + CAND
    _clear(out, o0)
    _clear(out, o1)
    if not (fa1 and fa2 and fb1 and fb2):
        out[0] = 5
        return
    if not (sep_a >= min_separation and sep_b >= min_separation):
        out[0] = 4
        return
    mb = _cross(b1, b2)
    sb2 = _dot(mb, mb)
    cot = _dot(b1, b2) / _msqrt(sb2)
    uB = (gB[6], gB[7], gB[8])
    ku = _b_coefficients(uB, b1, b2, mb, sb2)
    dR, dL = gB[14], gB[13]
    c0 = _unit((dR * a1[0] + dL * a2[0], dR * a1[1] + dL * a2[1], dR * a1[2] + dL * a2[2]))
    LA = (gA[0], gA[1], gA[2])
    RA = (gA[3], gA[4], gA[5])
    uA = (gA[6], gA[7], gA[8])
    SA = (gA[9], gA[10], gA[11])
    colA, colB = gA[15] != 0.0, gB[15] != 0.0
    lb0, ls0 = _distance_roots(c0, cot, LA, RA, uA, SA, gA[12], gA[13], gA[14], colA)
    plane = colA and colB
    Cp = (0.0,) * 12
    kS = (0.0, 0.0, 0.0)
    if plane:
        g = _dot(a1, a2)
        ua1, ua2 = _dot(a1, uA), _dot(a2, uA)
        tau = _dot(a1, _cross(uA, a2))
        dLA, dRA = gA[13], gA[14]
        Cp = (g, ua1, ua2, -dLA * ua1, -dLA * ua2, dRA * ua1, dRA * ua2, tau, ku[0], ku[1], ku[2], gA[12] * cot)
    elif not colB:
        SB = (gB[9], gB[10], gB[11])
        kS = _b_coefficients(SB, b1, b2, mb, sb2)
    f1 = _unit((b1[0] + b2[0], b1[1] + b2[1], b1[2] + b2[2]))
    f2 = _unit((b1[0] - b2[0], b1[1] - b2[1], b1[2] - b2[2]))
    Eb = (f1, f2, _cross(f1, f2))
    for root in range(2):
        o = o0 if root == 0 else o1
        l0 = lb0 if root == 0 else ls0
        state, c = _exact_root(root, l0, c0, a1, a2, gA, gB, plane, Cp, ku, kS, Eb, cot, max_iter, tol, consts, out, o)
        if state != 2:  # EMPTY: no start, not converged, or the final distance failed
            _clear(out, o)
            continue
        sc, fr = _score(out, o, a1, a2, gB)
        fin = sc == sc and sc != inf
        if fin and fr:
            out[o + 15] = sc
            out[o + 16] = 1.0
            out[o + 17] = math.asin(_pmin(_pmax(_dot(c, uA), -1.0), 1.0))
            out[o + 19] = 1.0
            out[o + 20] = 1.0
        else:  # Candidate(None, None, inf, False, nan, None, iters, False, fin)
            iters = out[o + 18]
            _clear(out, o)
            out[o + 18] = iters
            out[o + 20] = 1.0 if fin else 0.0
    _finish(out, o0, o1, max_beta)


@njit(**_JIT)
def _clear(out, o):
    """An empty candidate (``EMPTY``): no pose, score inf, not valid, not computed."""
    for k in range(CAND):
        out[o + k] = nan
    out[o + 15] = inf
    out[o + 16] = 0.0
    out[o + 18] = 0.0
    out[o + 19] = 0.0
    out[o + 20] = 0.0


@njit(**_JIT)
def _finish(out, o0, o1, max_beta):
    """The two candidates deduplicated and ordered, and the row's status (closed_form_one's tail)."""
    v0, v1 = out[o0 + 16] != 0.0, out[o1 + 16] != 0.0
    if v0 and v1:
        s = 0
        for i in range(3):
            s = s + (out[o1 + 9 + i] - out[o0 + 9 + i]) ** 2
        dt = math.sqrt(s)
        s = 0
        for i in range(9):
            s = s + (out[o1 + i] - out[o0 + i]) ** 2
        dR = math.sqrt(s)
        t0 = (out[o0 + 9], out[o0 + 10], out[o0 + 11])
        if dt <= 1e-9 * _msqrt(_dot(t0, t0)) and dR <= 1e-9:
            # c1_._replace(R=None, t=None, score=inf, valid=False, beta=nan, camera_point=None)
            for k in range(15):
                out[o1 + k] = nan
            out[o1 + 15] = inf
            out[o1 + 16] = 0.0
            out[o1 + 17] = nan
    if out[o1 + 15] < out[o0 + 15]:
        for k in range(CAND):
            out[o0 + k], out[o1 + k] = out[o1 + k], out[o0 + k]
    if out[o0 + 16] == 0.0:
        if out[o0 + 20] != 0.0 or out[o1 + 20] != 0.0:
            out[0] = 2
        else:
            out[0] = 3
        return
    if abs(out[o0 + 17]) > max_beta:
        out[0] = 1
        return
    out[0] = 0


@njit(**_JIT)
def closed_forms(
    rays_a: np.ndarray,
    rays_b: np.ndarray,
    geo_a: np.ndarray,
    geo_b: np.ndarray,
    min_separation: float,
    max_beta: float,
    max_iter: int,
    tol: float,
    consts: np.ndarray,
) -> np.ndarray:
    """The exact closed form of each row: ``rays_a``, ``rays_b`` ``(n, 6)`` (two rays per row),
    ``geo_a``, ``geo_b`` ``(GEO,)`` the rigs, ``consts`` the iteration's constants of
    :mod:`markercl.solver.closedform` (``ACCEPT_TOL, FLOOR_TOL, MIN_ITER, NEWTON_FIRST, NEWTON_NEXT``:
    passed, not read as globals, which numba would compile in and its cache keep after they change);
    returns ``(n, ROW)``."""
    n = rays_a.shape[0]
    out = np.empty((n, ROW))
    for k in range(n):
        _row(rays_a[k], rays_b[k], geo_a, geo_b, min_separation, max_beta, max_iter, tol, consts, out[k])
    return out
