"""The one-pose refinement of :mod:`markercl.solver._scalar`, compiled with numba (optional).

:func:`refine` is :func:`markercl.solver._scalar.refine_one` (the Levenberg-Marquardt steps of
:func:`markercl.solver.refinement.refine` for one pose: the four LED images' weighted residuals,
Dugas et al. eq. 26, their Jacobian in the pose's tangent space, the damped normal equations, the
covariance ``(J^T J)^-1`` at the optimum) with the cameras' projection
(:meth:`markercl.camera.Camera._project_one`: radtan with its rational and thin-prism terms, and
fisheye) written out for numba. The operations are the Python kernel's, in its order, except the
normal matrix ``J^T J`` and ``J^T r``: the Python kernel takes them from numpy's BLAS, whose
summation order is its own, so the results agree to rounding, not to the bit
(``tests/test_solver_refine_numba.py`` holds the two together on seeded problems). Where the
Python kernel raises (a division by zero), this one raises too (``error_model="python"``).

Importing this module needs numba (the ``fast`` extra); compiled code is cached on disk.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "error_model": "python", "nogil": True}

#: a camera's parameters: fx, skew, cx, fy, cy, max_radius, then the 12 radtan coefficients
#: (k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4) or the 4 fisheye ones
CAM = 18
#: camera models (``Camera.model``)
RADTAN, FISHEYE = 0, 1
#: the output of :func:`refine`: R (9), t (3), residual, covariance (36), iterations, converged, finite
OUT = 9 + 3 + 1 + 36 + 3


@njit(**_JIT)
def _project(model, c, x, y, z, jac, o):
    """:meth:`markercl.camera.Camera._project_one` into ``o`` (``u, v`` and, with ``jac``, the six
    derivatives); False where the point does not project."""
    fx, sk, cx, fy, cy, max_radius = c[0], c[1], c[2], c[3], c[4], c[5]
    if model == RADTAN:
        if not z > 0.0:
            return False
        xn = x / z
        yn = y / z
        if not math.hypot(xn, yn) <= max_radius:
            return False
        k1, k2, p1, p2, k3, k4, k5, k6 = c[6], c[7], c[8], c[9], c[10], c[11], c[12], c[13]
        s1, s2, s3, s4 = c[14], c[15], c[16], c[17]
        r2 = xn * xn + yn * yn
        r4 = r2 * r2
        num = 1 + k1 * r2 + k2 * r4 + k3 * (r4 * r2)
        rational = k4 != 0.0 or k5 != 0.0 or k6 != 0.0
        den = 1.0
        if rational:
            den = 1 + k4 * r2 + k5 * r4 + k6 * (r4 * r2)
            rad = num / den
        else:
            rad = num
        xd = xn * rad + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
        yd = yn * rad + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
        prism = s1 != 0.0 or s2 != 0.0 or s3 != 0.0 or s4 != 0.0
        if prism:
            xd = xd + s1 * r2 + s2 * r4
            yd = yd + s3 * r2 + s4 * r4
        o[0] = fx * xd + sk * yd + cx
        o[1] = fy * yd + cy
        if not jac:
            return True
        dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4
        if rational:
            drad = (dnum * den - num * (k4 + 2 * k5 * r2 + 3 * k6 * r4)) / (den * den)
        else:
            drad = dnum
        a = rad + xn * drad * 2 * xn + 2 * p1 * yn + p2 * 6 * xn
        b = xn * drad * 2 * yn + 2 * p1 * xn + p2 * 2 * yn
        cc = yn * drad * 2 * xn + p1 * 2 * xn + 2 * p2 * yn
        d = rad + yn * drad * 2 * yn + p1 * 6 * yn + 2 * p2 * xn
        if prism:
            e = s1 + 2 * s2 * r2
            f = s3 + 2 * s4 * r2
            a += e * 2 * xn
            b += e * 2 * yn
            cc += f * 2 * xn
            d += f * 2 * yn
        m00, m01 = fx * a + sk * cc, fx * b + sk * d
        m10, m11 = fy * cc, fy * d
        iz = 1 / z
        ex = -x / (z * z)
        ey = -y / (z * z)
        o[2], o[3], o[4] = m00 * iz, m01 * iz, m00 * ex + m01 * ey
        o[5], o[6], o[7] = m10 * iz, m11 * iz, m10 * ex + m11 * ey
        return True
    rho = math.hypot(x, y)
    theta = math.atan2(rho, z)
    if not (theta <= max_radius and abs(x) + abs(y) + abs(z) > 0):
        return False
    k1, k2, k3, k4 = c[6], c[7], c[8], c[9]
    t2 = theta * theta
    td = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    if not jac:
        if rho < 1e-12 * max(abs(z), 1e-300):
            if not z > 0.0:
                return False
            g = 1.0 / z
        else:
            g = td / rho
        o[0] = fx * (g * x) + sk * (g * y) + cx
        o[1] = fy * (g * y) + cy
        return True
    dtd = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
    if rho < 1e-12 * max(abs(z), 1e-300):
        if not z > 0.0:
            return False
        g = 1.0 / z
        j00, j01, j02, j10, j11, j12 = g, 0.0, 0.0, 0.0, g, 0.0
    else:
        g = td / rho
        n2 = rho * rho + z * z
        rn = rho * n2
        r2 = rho * rho
        dgx = (dtd * (z * x / rn) * rho - td * (x / rho)) / r2
        dgy = (dtd * (z * y / rn) * rho - td * (y / rho)) / r2
        dgz = (dtd * (-rho / n2) * rho - td * 0.0) / r2
        j00, j01, j02 = x * dgx + g, x * dgy, x * dgz
        j10, j11, j12 = y * dgx, y * dgy + g, y * dgz
    xd, yd = g * x, g * y
    o[0] = fx * xd + sk * yd + cx
    o[1] = fy * yd + cy
    o[2], o[3], o[4] = fx * j00 + sk * j10, fx * j01 + sk * j11, fx * j02 + sk * j12
    o[5], o[6], o[7] = fy * j10, fy * j11, fy * j12
    return True


@njit(**_JIT)
def _evaluate(R, t, XB, XA, ma, ca, mb, cb, obs, w, jac, r, J):
    """:func:`markercl.solver._scalar._evaluate` into ``r`` (8) and ``J`` (8, 6); False where a point
    does not project."""
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8]
    t0, t1, t2 = t[0], t[1], t[2]
    o = np.empty(8)
    for k in range(2):  # A's image of B's LEDs: pi_A(R X_b + t)
        x0, x1, x2 = XB[k, 0], XB[k, 1], XB[k, 2]
        p0 = x0 * R00 + x1 * R01 + x2 * R02
        p1 = x0 * R10 + x1 * R11 + x2 * R12
        p2 = x0 * R20 + x1 * R21 + x2 * R22
        if not _project(ma, ca, p0 + t0, p1 + t1, p2 + t2, jac, o):
            return False
        wk = w[2 * k]
        r[2 * k] = (o[0] - obs[2 * k]) * wk
        r[2 * k + 1] = (o[1] - obs[2 * k + 1]) * wk
        if jac:
            for row in range(2):
                g0, g1, g2 = o[2 + 3 * row] * wk, o[3 + 3 * row] * wk, o[4 + 3 * row] * wk
                q = 2 * k + row
                J[q, 0], J[q, 1], J[q, 2] = p1 * g2 - p2 * g1, p2 * g0 - p0 * g2, p0 * g1 - p1 * g0
                J[q, 3], J[q, 4], J[q, 5] = g0, g1, g2
    for k in range(2):  # B's image of A's LEDs: pi_B(R^T (X_a - t))
        x0, x1, x2 = XA[k, 0], XA[k, 1], XA[k, 2]
        q0, q1, q2 = x0 - t0, x1 - t1, x2 - t2
        Q0 = q0 * R00 + q1 * R10 + q2 * R20
        Q1 = q0 * R01 + q1 * R11 + q2 * R21
        Q2 = q0 * R02 + q1 * R12 + q2 * R22
        if not _project(mb, cb, Q0, Q1, Q2, jac, o):
            return False
        wk = w[4 + 2 * k]
        r[4 + 2 * k] = (o[0] - obs[4 + 2 * k]) * wk
        r[5 + 2 * k] = (o[1] - obs[5 + 2 * k]) * wk
        if jac:
            for row in range(2):
                g0, g1, g2 = o[2 + 3 * row] * wk, o[3 + 3 * row] * wk, o[4 + 3 * row] * wk
                h0 = g0 * R00 + g1 * R01 + g2 * R02
                h1 = g0 * R10 + g1 * R11 + g2 * R12
                h2 = g0 * R20 + g1 * R21 + g2 * R22
                q = 4 + 2 * k + row
                J[q, 0], J[q, 1], J[q, 2] = h1 * q2 - h2 * q1, h2 * q0 - h0 * q2, h0 * q1 - h1 * q0
                J[q, 3], J[q, 4], J[q, 5] = -h0, -h1, -h2
    return True


@njit(**_JIT)
def _cost(r):
    c = 0.0
    for i in range(8):
        c += r[i] * r[i]
    return c if (c == c and c != math.inf) else math.inf


@njit(**_JIT)
def _normal(J, r, JTJ, g):
    """``J^T J`` and ``J^T r`` (:func:`markercl.solver._scalar._normal`, in loop order)."""
    for i in range(6):
        for j in range(6):
            s = 0.0
            for q in range(8):
                s += J[q, i] * J[q, j]
            JTJ[i, j] = s
        s = 0.0
        for q in range(8):
            s += J[q, i] * r[q]
        g[i] = s


@njit(**_JIT)
def _cholesky(a):
    """:func:`markercl.solver._vec.cholesky_list` (the same operations in the same order)."""
    L = np.zeros((6, 6))
    for j in range(6):
        s = a[j, j]
        for m in range(j):
            s -= L[j, m] * L[j, m]
        d = math.sqrt(s) if s > 0 else math.nan
        L[j, j] = d
        inv = 1.0 / d if d == d else math.nan
        for i in range(j + 1, 6):
            s = a[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            L[i, j] = s * inv
    return L


@njit(**_JIT)
def _div(s, d, zero):
    """``s / d``, or ``zero`` where ``d`` is 0 (the list kernels' guarded divisions)."""
    return s / d if d != 0 else zero


@njit(**_JIT)
def _cholesky_solve(L, b):
    """:func:`markercl.solver._vec.cholesky_solve_list`."""
    y = np.zeros(6)
    for i in range(6):
        s = b[i]
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = _div(s, L[i, i], math.copysign(math.inf, s) if s != 0 else math.nan)
    x = np.zeros(6)
    for i in range(5, -1, -1):
        s = y[i]
        for m in range(i + 1, 6):
            s -= L[m, i] * x[m]
        x[i] = _div(s, L[i, i], math.copysign(math.inf, s) if s != 0 else math.nan)
    return x


@njit(**_JIT)
def _cholesky_inverse(L, C):
    """:func:`markercl.solver._vec.cholesky_inverse_list` into ``C`` (6, 6)."""
    M = np.zeros((6, 6))
    for j in range(6):
        Mjj = _div(1.0, L[j, j], math.inf)
        M[j, j] = Mjj
        for i in range(j + 1, 6):
            s = L[i, j] * Mjj
            for m in range(j + 1, i):
                s = s + L[i, m] * M[m, j]
            M[i, j] = _div(-s, L[i, i], math.nan)
    for i in range(6):
        for j in range(i + 1):
            s = M[i, i] * M[i, j]
            for m in range(i + 1, 6):
                s = s + M[m, i] * M[m, j]
            C[i, j] = s
            C[j, i] = s


@njit(**_JIT)
def _so3_exp_matmul(w0, w1, w2, R, out):
    """``so3_exp(w) @ R`` (:func:`markercl.solver._scalar._so3_exp`, ``_matmul``) into ``out`` (9)."""
    theta2 = w0 * w0 + w1 * w1 + w2 * w2
    theta = math.sqrt(theta2)
    if theta < 1e-4:
        a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / (theta * theta)
    E = (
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
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = E[3 * i] * R[j] + E[3 * i + 1] * R[3 + j] + E[3 * i + 2] * R[6 + j]


@njit(**_JIT)
def refine(
    R0: np.ndarray,
    t0: np.ndarray,
    XB: np.ndarray,
    XA: np.ndarray,
    ma: int,
    ca: np.ndarray,
    mb: int,
    cb: np.ndarray,
    obs: np.ndarray,
    w: np.ndarray,
    max_iter: int,
    tol: float,
    lam0: float,
) -> np.ndarray:
    """:func:`markercl.solver._scalar.refine_one` from ``R0`` (9, row-major), ``t0`` (3): ``(OUT,)``
    float64, ``R, t, residual, covariance (36), iterations, converged, finite`` (``finite`` 0: no
    refined pose; then R, t and the covariance are NaN). ``XB``, ``XA`` (2, 3): the LEDs of B in B
    and of A in A; ``ma``, ``ca`` and ``mb``, ``cb``: the cameras of A's and B's image (model,
    :data:`CAM` parameters); ``obs`` (8), ``w`` (8): the measured pixels and their weights."""
    out = np.full(OUT, math.nan)
    out[49] = 0.0
    out[50] = 0.0
    out[51] = 0.0
    R = R0.copy()
    t = t0.copy()
    r = np.empty(8)
    J = np.empty((8, 6))
    if not _evaluate(R, t, XB, XA, ma, ca, mb, cb, obs, w, True, r, J):
        return out
    cost = _cost(r)
    if cost == math.inf:
        return out
    lam = lam0
    it = 0
    conv = False
    JTJ = np.empty((6, 6))
    g = np.empty(6)
    A = np.empty((6, 6))
    out_JTJ = np.empty((6, 6))
    R_new = np.empty(9)
    t_new = np.empty(3)
    r2 = np.empty(8)
    J2 = np.empty((8, 6))
    damp = np.empty(6)
    while True:
        it += 1
        _normal(J, r, JTJ, g)
        A[:, :] = JTJ
        for i in range(6):
            damp[i] = lam * max(JTJ[i, i], 1e-300)
            A[i, i] += damp[i]
        x = _cholesky_solve(_cholesky(A), g)
        ds = -x
        s1 = 0.0
        for i in range(6):
            s1 += ds[i] * g[i]
        s2 = 0.0
        for i in range(6):
            s2 += damp[i] * ds[i] * ds[i]
        m2 = -s1 - s2
        _so3_exp_matmul(ds[0], ds[1], ds[2], R, R_new)
        t_new[0], t_new[1], t_new[2] = t[0] + ds[3], t[1] + ds[4], t[2] + ds[5]
        if m2 == m2 and m2 != math.inf and m2 < tol:
            R[:] = R_new
            t[:] = t_new
            out_JTJ[:, :] = JTJ
            conv = True
            break
        ok = _evaluate(R_new, t_new, XB, XA, ma, ca, mb, cb, obs, w, True, r2, J2)
        cost2 = _cost(r2) if ok else math.inf
        if cost2 <= cost * (1.0 + 1e-12):
            R[:] = R_new
            t[:] = t_new
            r[:] = r2
            J[:, :] = J2
            cost = cost2
            lam = max(lam * 0.1, 1e-12)
        else:
            lam = lam * 10.0
        if lam > 1e12 or it >= max_iter:
            _normal(J, r, out_JTJ, g)
            break
    out[49] = it
    if not _evaluate(R, t, XB, XA, ma, ca, mb, cb, obs, w, False, r, J) or _cost(r) == math.inf:
        return out
    s = 0.0
    for i in range(8):
        s += (r[i] / w[i]) ** 2
    C = np.empty((6, 6))
    _cholesky_inverse(_cholesky(out_JTJ), C)
    out[0:9] = R
    out[9:12] = t
    out[12] = math.sqrt(s / 8.0)
    out[13:49] = C.ravel()
    out[50] = 1.0 if conv else 0.0
    out[51] = 1.0
    return out
