"""The one-pose refinement of :mod:`markercl.solver._scalar`, compiled with numba (optional).

:func:`refine` is :func:`markercl.solver._scalar.refine_one` (the Levenberg-Marquardt steps of
:func:`markercl.solver.refinement.refine` for one pose: the four LED images' weighted residuals,
Dugas et al. eq. 26, their Jacobian in the pose's tangent space, the damped normal equations, the
covariance ``(J^T J)^-1`` at the optimum) with the cameras' projection
(:func:`markercl._camera_numba.project`: :meth:`markercl.camera.Camera._project_one`, radtan with its
rational and thin-prism terms, and fisheye) written out for numba. The operations are the Python
kernel's, in its order, except the normal matrix ``J^T J`` and ``J^T r``: the Python kernel takes
them from numpy's BLAS, whose summation order is its own, so the results agree to rounding, not to
the bit
(``tests/test_solver_refine_numba.py`` holds the two together on seeded problems). Where the
Python kernel raises (a division by zero), this one raises too (``error_model="python"``).

Importing this module needs numba (the ``fast`` extra); compiled code is cached on disk.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from markercl._camera_numba import CAM  # noqa: F401  (a camera's parameters: Camera._kernel_params)
from markercl._camera_numba import project as _project

_JIT = {"cache": True, "error_model": "python", "nogil": True}

#: the output of :func:`refine`: R (9), t (3), residual, covariance (36), iterations, converged, finite
OUT = 9 + 3 + 1 + 36 + 3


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
