"""The path tracker of :func:`markercl.minimal.homotopy.track`, compiled with numba (optional).

The same algorithm as the pure-numpy tracker, path by path instead of all
paths at once: per path an adaptive step in ``t``, a fourth-order Runge-Kutta
predictor on ``H_x x' = -H_t``, Newton's method as corrector (at most
``max_corrector`` iterations, which must contract; the first correction sets
the next step), Newton on the target system at ``t = 1``. Same step control,
same tolerances, same statuses: a path ends where the numpy tracker ends it, to
rounding (the only difference is that the final Newton stops each path as soon
as it has converged, where the batched one runs until all have).

The homotopy ``H(x, t) = sum_j s(t)^j A_j m(x)`` is passed as its non-zero
coefficients (coordinate lists of the ``A_j`` and of the Jacobian's ``B_j``,
:class:`markercl.minimal.homotopy._Homotopy`) and the monomial recurrence
``m[k] = m[parent[k]] x[var[k]]`` of :class:`markercl.minimal.polysys.CompiledSystem`.
A 7 x 7 complex solve is Gaussian elimination with partial pivoting; a zero
pivot gives non-finite values, which stop the step as numpy's singular
solve does.

Importing this module needs numba (the ``fast`` extra); compiled code is cached
on disk (``cache=True``), so only the first call after installation pays the
compilation (a few seconds).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}
#: the arithmetic kernels may contract to FMA and reassociate sums (not assume finite values: a
#: non-finite result must stay visible, it stops a step)
_FAST = dict(_JIT, fastmath={"contract", "reassoc", "nsz", "arcp"})

RUNNING, SUCCESS, FAILED, DIVERGED = 0, 1, 2, 3


@njit(**_FAST)
def _coefficients(t, gamma, fc, fpos, jsrc, jscale, jpos, cFr, cFi, cFsr, cFsi, cJr, cJi):
    """The coefficients at ``s(t)``; returns ``ds/dt``.

    ``c_r = sum_j fc[j, r] s^j`` and ``dc_r/ds`` (Horner) of the non-zero terms
    of ``F``, put at their places ``fpos`` of the dense, real and imaginary
    ``(n, M)`` arrays; the Jacobian's (a term of ``F`` differentiated)
    ``c_{jsrc} jscale`` at ``jpos`` of ``(n n, kJ)``. Every evaluation at one
    ``t`` (two RK4 stages share one, the last stage and the corrector another)
    uses them: computed once per ``t``.
    """
    den = gamma + (1.0 - gamma) * t
    s = t / den
    D1 = fc.shape[0]
    for r in range(fc.shape[1]):
        c = fc[D1 - 1, r]
        cd = 0.0 * c
        for j in range(D1 - 2, -1, -1):
            cd = cd * s + c
            c = c * s + fc[j, r]
        q = fpos[r]
        cFr[q] = c.real
        cFi[q] = c.imag
        cFsr[q] = cd.real
        cFsi[q] = cd.imag
    for r in range(jsrc.shape[0]):
        q = jpos[r]
        cJr[q] = cFr[fpos[jsrc[r]]] * jscale[r]
        cJi[q] = cFi[fpos[jsrc[r]]] * jscale[r]
    return gamma / (den * den)


@njit(**_FAST)
def _evaluate(x, with_f, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J):
    """``F`` (when ``with_f``), ``dF/ds`` (into ``Fs``), ``J = H_x`` at ``x``, coefficients of :func:`_coefficients`.

    Dense products in real arithmetic (contiguous, so they vectorise): the
    monomials ``m[k] = m[parent[k]] x[var[k]]``, then ``F_e = sum_k c_ek m_k``
    over all ``M`` monomials and ``J_q = sum_k c_qk m_k`` over the first ``kJ``.
    """
    M = mr.shape[0]
    n = x.shape[0]
    kJ = cJr.shape[0] // (n * n)
    mr[0] = 1.0
    mi[0] = 0.0
    for k in range(1, M):
        a = mr[parent[k]]
        b = mi[parent[k]]
        xr = x[var[k]].real
        xi = x[var[k]].imag
        mr[k] = a * xr - b * xi
        mi[k] = a * xi + b * xr
    for e in range(n):
        o = e * M
        br = 0.0
        bi = 0.0
        for k in range(M):
            br += cFsr[o + k] * mr[k] - cFsi[o + k] * mi[k]
            bi += cFsr[o + k] * mi[k] + cFsi[o + k] * mr[k]
        Fs[e] = complex(br, bi)
        if with_f:
            ar = 0.0
            ai = 0.0
            for k in range(M):
                ar += cFr[o + k] * mr[k] - cFi[o + k] * mi[k]
                ai += cFr[o + k] * mi[k] + cFi[o + k] * mr[k]
            F[e] = complex(ar, ai)
    for e in range(n):
        for i in range(n):
            o = (e * n + i) * kJ
            ar = 0.0
            ai = 0.0
            for k in range(kJ):
                ar += cJr[o + k] * mr[k] - cJi[o + k] * mi[k]
                ai += cJr[o + k] * mi[k] + cJi[o + k] * mr[k]
            J[e, i] = complex(ar, ai)


@njit(**_JIT)
def _solve2(J, b1, b2, two, A, out1, out2):
    """``out1 = J^-1 b1`` (and ``out2 = J^-1 b2`` when ``two``) by elimination with partial pivoting."""
    n = J.shape[0]
    for i in range(n):
        out1[i] = b1[i]
        out2[i] = b2[i] if two else 0.0
        for j in range(n):
            A[i, j] = J[i, j]
    for c in range(n):
        p = c
        best = abs(A[c, c])
        for r in range(c + 1, n):
            a = abs(A[r, c])
            if a > best:
                best, p = a, r
        if not best > 0.0:  # singular (or nan): like numpy's singular solve, no finite answer
            for i in range(n):
                out1[i] = np.nan
                out2[i] = np.nan
            return
        if p != c:
            for j in range(c, n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            out1[c], out1[p] = out1[p], out1[c]
            out2[c], out2[p] = out2[p], out2[c]
        inv = 1.0 / A[c, c]
        for r in range(c + 1, n):
            f = A[r, c] * inv
            if f != 0.0:
                for j in range(c + 1, n):
                    A[r, j] -= f * A[c, j]
                out1[r] -= f * out1[c]
                out2[r] -= f * out2[c]
    for i in range(n - 1, -1, -1):
        a1 = out1[i]
        a2 = out2[i]
        for j in range(i + 1, n):
            a1 -= A[i, j] * out1[j]
            a2 -= A[i, j] * out2[j]
        out1[i] = a1 / A[i, i]
        out2[i] = a2 / A[i, i]


@njit(**_JIT)
def _norm(v):
    acc = 0.0
    for i in range(v.shape[0]):
        acc += v[i].real * v[i].real + v[i].imag * v[i].imag
    return np.sqrt(acc)


@njit(**_JIT)
def _finite(v):
    for i in range(v.shape[0]):
        if not (np.isfinite(v[i].real) and np.isfinite(v[i].imag)):
            return False
    return True


@njit(**_JIT)
def track_paths(
    X0: np.ndarray,
    gamma: complex,
    parent: np.ndarray,
    var: np.ndarray,
    fc: np.ndarray,
    fpos: np.ndarray,
    jsrc: np.ndarray,
    jscale: np.ndarray,
    jpos: np.ndarray,
    kJ: int,
    h0: float,
    h_max: float,
    h_min: float,
    predictor_tol: float,
    corrector_tol: float,
    stall_tol: float,
    max_corrector: int,
    final_tol: float,
    max_final: int,
    x_max: float,
    max_steps: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Track every path from ``X0 (N, n)`` at ``t = 0`` to ``t = 1``.

    Args:
        X0: ``(N, n)`` complex start solutions.
        gamma: the constant of ``s(t) = t / (t + gamma (1 - t))``.
        parent, var, fc, fpos, jsrc, jscale, jpos, kJ: the homotopy
            (:meth:`markercl.minimal.homotopy._Homotopy.sparse`).
        h0, h_max, h_min, predictor_tol, corrector_tol, stall_tol,
            max_corrector, final_tol, max_final, x_max, max_steps: the step
            control (:class:`markercl.minimal.homotopy.TrackOptions`).

    Returns:
        ``(X (N, n), status (N,), steps (N,), t (N,))``: endpoints (where a
        failed path stopped), SUCCESS / FAILED / DIVERGED, steps attempted,
        the ``t`` reached.
    """
    N, n = X0.shape
    M = parent.shape[0]
    X = X0.copy()
    status = np.zeros(N, dtype=np.int64)
    steps = np.zeros(N, dtype=np.int64)
    T = np.zeros(N)
    F = np.empty(n, dtype=np.complex128)
    Fs = np.empty(n, dtype=np.complex128)
    J = np.empty((n, n), dtype=np.complex128)
    A = np.empty((n, n), dtype=np.complex128)
    b1 = np.empty(n, dtype=np.complex128)
    b2 = np.empty(n, dtype=np.complex128)
    o1 = np.empty(n, dtype=np.complex128)
    o2 = np.empty(n, dtype=np.complex128)
    x = np.empty(n, dtype=np.complex128)
    v = np.empty(n, dtype=np.complex128)
    vc = np.empty(n, dtype=np.complex128)
    xc = np.empty(n, dtype=np.complex128)
    xs = np.empty(n, dtype=np.complex128)
    k1 = np.empty(n, dtype=np.complex128)
    k2 = np.empty(n, dtype=np.complex128)
    k3 = np.empty(n, dtype=np.complex128)
    k4 = np.empty(n, dtype=np.complex128)
    mr = np.empty(M)
    mi = np.empty(M)
    cFr = np.zeros(n * M)  # the zero coefficients stay zero
    cFi = np.zeros(n * M)
    cFsr = np.zeros(n * M)
    cFsi = np.zeros(n * M)
    cJr = np.zeros(n * n * kJ)
    cJi = np.zeros(n * n * kJ)
    for p in range(N):
        for i in range(n):
            x[i] = X0[p, i]
        t = 0.0
        h = h0
        st = RUNNING
        nst = 0
        g = _coefficients(t, gamma, fc, fpos, jsrc, jscale, jpos, cFr, cFi, cFsr, cFsi, cJr, cJi)
        _evaluate(x, False, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J)
        for i in range(n):
            b1[i] = Fs[i] * g
        _solve2(J, b1, b2, False, A, o1, o2)
        for i in range(n):
            v[i] = -o1[i]
        while st == RUNNING:
            nst += 1
            t1 = min(t + h, 1.0)
            dt = t1 - t
            tm = t + 0.5 * dt
            # RK4 on x' = -H_x^-1 H_t; its first stage is the tangent v at x
            for i in range(n):
                k1[i] = v[i]
                xs[i] = x[i] + 0.5 * dt * k1[i]
            g = _coefficients(tm, gamma, fc, fpos, jsrc, jscale, jpos, cFr, cFi, cFsr, cFsi, cJr, cJi)
            _evaluate(xs, False, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J)
            for i in range(n):
                b1[i] = Fs[i] * g
            _solve2(J, b1, b2, False, A, o1, o2)
            for i in range(n):
                k2[i] = -o1[i]
                xs[i] = x[i] + 0.5 * dt * k2[i]
            _evaluate(xs, False, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J)
            for i in range(n):
                b1[i] = Fs[i] * g
            _solve2(J, b1, b2, False, A, o1, o2)
            for i in range(n):
                k3[i] = -o1[i]
                xs[i] = x[i] + dt * k3[i]
            g = _coefficients(t1, gamma, fc, fpos, jsrc, jscale, jpos, cFr, cFi, cFsr, cFsi, cJr, cJi)
            _evaluate(xs, False, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J)
            for i in range(n):
                b1[i] = Fs[i] * g
            _solve2(J, b1, b2, False, A, o1, o2)
            for i in range(n):
                k4[i] = -o1[i]
                xs[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            scale = 1.0 + _norm(xs)
            ok = _finite(xs)
            for i in range(n):
                xc[i] = xs[i] if ok else x[i]
                vc[i] = v[i]
            conv = not ok
            last = np.inf
            first = np.nan
            # Newton at t1: it must contract; its first correction is the predictor's error
            for it in range(max_corrector):
                _evaluate(xc, True, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J)
                for i in range(n):
                    b1[i] = -F[i]
                    b2[i] = -Fs[i] * g
                _solve2(J, b1, b2, True, A, o1, o2)
                nd = _norm(o1)
                if it == 0:
                    first = nd
                todo = ok and not conv
                if it > 0 and todo and not (nd <= 0.5 * last):
                    # not contracting: off the path, unless stalled at the precision floor
                    if last <= stall_tol * scale:
                        conv = True
                    else:
                        ok = False
                    todo = False
                if not np.isfinite(nd) and not conv:
                    ok = False
                if ok and todo:
                    for i in range(n):
                        xc[i] += o1[i]
                        vc[i] = o2[i]
                    last = nd
                    if nd <= corrector_tol * scale:
                        conv = True
                if conv or not ok:
                    break
            ok = ok and conv
            err = first / (predictor_tol * scale)
            factor = 0.9 * max(err, 1e-300) ** -0.2
            factor = min(max(factor, 0.25), 2.0)
            if not np.isfinite(factor):
                factor = 0.25
            if ok:
                for i in range(n):
                    x[i] = xc[i]
                    v[i] = vc[i]
                t = t1
                h = min(dt * factor, h_max)
                if t >= 1.0:
                    st = SUCCESS
                if _norm(x) > x_max:
                    st = DIVERGED
            else:
                h = dt * min(0.5, factor)
                if h < h_min:
                    st = FAILED
            if st == RUNNING and nst >= max_steps:
                st = FAILED
        if st == SUCCESS:
            # Newton on the target system to full precision
            last = np.inf
            nd = np.inf
            good = True
            _coefficients(1.0, gamma, fc, fpos, jsrc, jscale, jpos, cFr, cFi, cFsr, cFsi, cJr, cJi)
            for _ in range(max_final):
                _evaluate(x, True, parent, var, cFr, cFi, cFsr, cFsi, cJr, cJi, mr, mi, F, Fs, J)
                for i in range(n):
                    b1[i] = -F[i]
                _solve2(J, b1, b2, False, A, o1, o2)
                nd = _norm(o1)
                good = np.isfinite(nd)
                if good:
                    for i in range(n):
                        x[i] += o1[i]
                scale = 1.0 + _norm(x)
                if not good or nd <= final_tol * scale or nd >= last:
                    break
                last = nd
            scale = 1.0 + _norm(x)
            if not (good and nd <= 1e3 * final_tol * scale):  # a slightly looser tolerance at rounding level
                st = FAILED
        for i in range(n):
            X[p, i] = x[i]
        status[p] = st
        steps[p] = nst
        T[p] = t
    return X, status, steps, T
