"""Component-array ("structure of arrays") helpers for the batched solvers.

Internally the solvers keep a batch of 3-vectors as one ``(3, N)`` array and a
batch of 3x3 matrices as one ``(3, 3, N)`` array, so that every component is a
contiguous ``(N,)`` row and a dot product is five vectorised multiplications
and additions. On this machine ``np.cross`` on ``(N, 3)`` arrays costs about
ten times more than the same product written out on ``(3, N)`` rows; the
closed form reaches its speed (``scripts/bench_solver.py``) this way.

Rig constants broadcast as ``(3, 1)``. Nothing here is public; the public
functions take and return batch-first arrays (``docs/conventions.md``).
"""

from __future__ import annotations

import math

import numpy as np


def soa(x: np.ndarray) -> np.ndarray:
    """``(N, 3) -> (3, N)`` contiguous copy."""
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).T)


def aos(v: np.ndarray) -> np.ndarray:
    """``(3, N) -> (N, 3)``."""
    return np.ascontiguousarray(v.T)


def mat_aos(M: np.ndarray) -> np.ndarray:
    """``(3, 3, N) -> (N, 3, 3)``."""
    return np.ascontiguousarray(M.transpose(2, 0, 1))


def mat_soa(M: np.ndarray) -> np.ndarray:
    """``(N, 3, 3) -> (3, 3, N)``."""
    return np.ascontiguousarray(np.asarray(M, dtype=np.float64).transpose(1, 2, 0))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a . b`` of (3, ...) component arrays."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a: np.ndarray) -> np.ndarray:
    """``|a|`` of a (3, ...) component array."""
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of (3, ...) component arrays (broadcasting)."""
    n = np.broadcast_shapes(np.shape(a[0]), np.shape(b[0]))
    out = np.empty((3,) + n)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def unit(a: np.ndarray) -> np.ndarray:
    """Unit vectors; zero vectors give NaN (never a silent wrong direction).

    Callers run under ``np.errstate(invalid="ignore", divide="ignore")``.
    """
    return a / norm(a)


def matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M @ v`` for ``M`` (3, 3, N|1) and ``v`` (3, N|1)."""
    return M[:, 0] * v[0] + M[:, 1] * v[1] + M[:, 2] * v[2]


def matTvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M^T @ v``."""
    return M[0] * v[0] + M[1] * v[1] + M[2] * v[2]


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for (3, 3, N) matrices."""
    out = np.empty(np.broadcast_shapes(A.shape, B.shape))
    for i in range(3):
        out[i] = A[i, 0][None] * B[0] + A[i, 1][None] * B[1] + A[i, 2][None] * B[2]
    return out


def frame_from_pair(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Orthonormal frame ``[e1 e2 e3]`` (3, 3, N) from two unit vectors ``x``, ``y``.

    ``e1`` bisects them, ``e2`` is along ``x - y``, ``e3 = e1 x e2``; for two
    pairs with the same angle, ``F(v1, v2) F(b1, b2)^T`` maps ``b_i`` exactly
    onto ``v_i`` (the symmetric TRIAD).
    """
    F = np.empty((3, 3) + np.broadcast_shapes(np.shape(x[0]), np.shape(y[0])))
    e1 = unit(x + y)
    e2 = unit(x - y)
    F[:, 0] = e1
    F[:, 1] = e2
    F[0, 2] = e1[1] * e2[2] - e1[2] * e2[1]
    F[1, 2] = e1[2] * e2[0] - e1[0] * e2[2]
    F[2, 2] = e1[0] * e2[1] - e1[1] * e2[0]
    return F  # columns e1 e2 e3


def rodrigues(axis_unit: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Eq. (12) of Dugas et al.: ``I + [e]x sin(t) + (1 - cos(t)) (e e^T - I)``. -> (3, 3, N)."""
    e = axis_unit
    s = np.sin(angle)
    c1 = 1.0 - np.cos(angle)
    n = np.broadcast_shapes(np.shape(e[0]), np.shape(angle))
    M = np.empty((3, 3) + n)
    for i in range(3):
        for j in range(3):
            M[i, j] = c1 * (e[i] * e[j] - (1.0 if i == j else 0.0)) + (1.0 if i == j else 0.0)
    M[0, 1] -= s * e[2]
    M[0, 2] += s * e[1]
    M[1, 0] += s * e[2]
    M[1, 2] -= s * e[0]
    M[2, 0] -= s * e[1]
    M[2, 1] += s * e[0]
    return M


def chord_angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Angle between unit vectors from their chord, accurate for small angles."""
    c = norm(x - y)
    return 2.0 * np.arcsin(np.minimum(0.5 * c, 1.0))


def vec_angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Angle between (not necessarily unit) vectors, ``atan2(|x^y|, x.y)``."""
    return np.arctan2(norm(cross(x, y)), dot(x, y))


# ------------------------------------------------------- small SPD systems
def cholesky_soa(A: np.ndarray) -> np.ndarray:
    """Cholesky factor of SPD matrices in component layout ``A`` (k, k, N): lower ``L`` (k, k, N).

    Non-positive pivots give NaN rows (the caller treats them as singular).
    About k^3/6 vectorised multiply-adds: for k = 6 several times faster than
    ``np.linalg.solve`` on (N, 6, 6), which calls LAPACK once per matrix.
    """
    k = A.shape[0]
    if A.shape[-1] == 1 and A.ndim == 3:
        return _cholesky_one(A)
    L = np.zeros_like(A)
    for j in range(k):
        s = A[j, j].copy()
        for m in range(j):
            s -= L[j, m] * L[j, m]
        d = np.sqrt(np.where(s > 0, s, np.nan))
        L[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, k):
            s = A[i, j].copy()
            for m in range(j):
                s -= L[i, m] * L[j, m]
            L[i, j] = s * inv
    return L


def _cholesky_one(A: np.ndarray) -> np.ndarray:
    """:func:`cholesky_soa` of a single matrix (N = 1) on Python floats (:func:`cholesky_list`)."""
    k = A.shape[0]
    f = cholesky_6 if k == 6 else cholesky_list
    return np.array(f(A[:, :, 0].tolist()), dtype=A.dtype).reshape(k, k, 1)


def cholesky_list(a: list[list[float]]) -> list[list[float]]:
    """:func:`cholesky_soa` of one k x k matrix given as lists of Python floats: the same operations in
    the same order (so the same result to the last bit) without numpy's per-operation overhead, which
    is what a one-pose refinement spends its time on. A non-positive pivot gives NaN rows."""
    k = len(a)
    L = [[0.0] * k for _ in range(k)]
    for j in range(k):
        Lj = L[j]
        s = a[j][j]
        for m in range(j):
            s -= Lj[m] * Lj[m]
        d = math.sqrt(s) if s > 0 else math.nan
        Lj[j] = d
        inv = 1.0 / d if d == d else math.nan
        for i in range(j + 1, k):
            Li = L[i]
            s = a[i][j]
            for m in range(j):
                s -= Li[m] * Lj[m]
            Li[j] = s * inv
    return L


def cholesky_solve_soa(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L L^T x = b`` for ``L`` (k, k, N) from :func:`cholesky_soa` and ``b`` (k, N)."""
    k = L.shape[0]
    if L.ndim == 3 and L.shape[-1] == 1 and b.ndim == 2:
        return _cholesky_solve_one(L, b)
    y = np.empty_like(b)
    for i in range(k):
        s = b[i].copy()
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = s / L[i, i]
    x = np.empty_like(b)
    for i in range(k - 1, -1, -1):
        s = y[i].copy()
        for m in range(i + 1, k):
            s -= L[m, i] * x[m]
        x[i] = s / L[i, i]
    return x


def _cholesky_solve_one(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`cholesky_solve_soa` for N = 1 on Python floats (:func:`cholesky_solve_list`)."""
    k = L.shape[0]
    f = cholesky_solve_6 if k == 6 else cholesky_solve_list
    return np.array(f(L[:, :, 0].tolist(), b[:, 0].tolist()), dtype=b.dtype).reshape(k, 1)


def cholesky_solve_list(Lf: list[list[float]], bf: list[float]) -> list[float]:
    """:func:`cholesky_solve_soa` for one system on lists of Python floats (same operations, same order)."""
    k = len(Lf)
    y = [0.0] * k
    for i in range(k):
        s = bf[i]
        for m in range(i):
            s -= Lf[i][m] * y[m]
        y[i] = s / Lf[i][i] if Lf[i][i] != 0 else math.copysign(math.inf, s) if s != 0 else math.nan
    x = [0.0] * k
    for i in range(k - 1, -1, -1):
        s = y[i]
        for m in range(i + 1, k):
            s -= Lf[m][i] * x[m]
        x[i] = s / Lf[i][i] if Lf[i][i] != 0 else math.copysign(math.inf, s) if s != 0 else math.nan
    return x


def _cholesky_inverse_one(L: np.ndarray) -> np.ndarray:
    """:func:`cholesky_inverse_soa` for N = 1 on Python floats (:func:`cholesky_inverse_list`)."""
    k = L.shape[0]
    f = cholesky_inverse_6 if k == 6 else cholesky_inverse_list
    return np.array(f(L[:, :, 0].tolist()), dtype=L.dtype).reshape(k, k, 1)


def cholesky_inverse_list(Lf: list[list[float]]) -> list[list[float]]:
    """:func:`cholesky_inverse_soa` for one factor on lists of Python floats (same operations, same order)."""
    k = len(Lf)
    M = [[0.0] * k for _ in range(k)]
    for j in range(k):
        Mjj = M[j][j] = 1.0 / Lf[j][j] if Lf[j][j] != 0 else math.inf
        for i in range(j + 1, k):
            Li = Lf[i]
            s = Li[j] * Mjj
            for m in range(j + 1, i):
                s = s + Li[m] * M[m][j]
            M[i][j] = -s / Li[i] if Li[i] != 0 else math.nan
    C = [[0.0] * k for _ in range(k)]
    for i in range(k):
        Ci = C[i]
        for j in range(i + 1):
            # m0 = max(i, j) = i
            s = M[i][i] * M[i][j]
            for m in range(i + 1, k):
                Mm = M[m]
                s = s + Mm[i] * Mm[j]
            Ci[j] = s
            C[j][i] = s
    return C


def cholesky_inverse_soa(L: np.ndarray) -> np.ndarray:
    """``(L L^T)^-1`` (k, k, N) from the Cholesky factor ``L`` (k, k, N)."""
    k = L.shape[0]
    if L.ndim == 3 and L.shape[-1] == 1:
        return _cholesky_inverse_one(L)
    # M = L^-1 (lower triangular)
    M = np.zeros_like(L)
    for j in range(k):
        M[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, k):
            s = L[i, j] * M[j, j]
            for m in range(j + 1, i):
                s = s + L[i, m] * M[m, j]
            M[i, j] = -s / L[i, i]
    C = np.empty_like(L)
    for i in range(k):
        for j in range(i + 1):
            m0 = max(i, j)
            s = M[m0, i] * M[m0, j]
            for m in range(m0 + 1, k):
                s = s + M[m, i] * M[m, j]
            C[i, j] = s
            C[j, i] = s
    return C


# ----------------------------------------------- the list kernels, unrolled
# For the one-pose path every Python-level loop iteration costs about as much as the arithmetic
# it does: the three list kernels above, written out for k = 6 without loops, cost about a
# quarter. The straight-line code is generated from the loops' structure (the same operations in
# the same order, so the same results to the last bit: tests/test_solver_one.py), not kept by hand.
def _unrolled_sources(k: int) -> str:
    a = [f"a{i}" for i in range(k)]
    out = [f"def cholesky_{k}(a):", f"    {', '.join(a)} = a"]
    for j in range(k):
        out.append(f"    s = a{j}[{j}]")
        out += [f"    s -= L{j}_{m} * L{j}_{m}" for m in range(j)]
        out.append(f"    L{j}_{j} = sqrt(s) if s > 0 else nan")
        out.append(f"    v = 1.0 / L{j}_{j} if L{j}_{j} == L{j}_{j} else nan")
        for i in range(j + 1, k):
            out.append(f"    s = a{i}[{j}]")
            out += [f"    s -= L{i}_{m} * L{j}_{m}" for m in range(j)]
            out.append(f"    L{i}_{j} = s * v")
    rows = ", ".join("[" + ", ".join(f"L{i}_{j}" if j <= i else "0.0" for j in range(k)) + "]" for i in range(k))
    out.append(f"    return [{rows}]")
    # solve L L^T x = b
    out += ["", f"def cholesky_solve_{k}(L, b):"]
    out.append(f"    {', '.join(f'L{i}' for i in range(k))} = L")
    out.append(f"    {', '.join(f'b{i}' for i in range(k))} = b")
    for i in range(k):
        out.append(f"    s = b{i}")
        out += [f"    s -= L{i}[{m}] * y{m}" for m in range(i)]
        out.append(f"    d = L{i}[{i}]")
        out.append(f"    y{i} = s / d if d != 0 else copysign(inf, s) if s != 0 else nan")
    for i in range(k - 1, -1, -1):
        out.append(f"    s = y{i}")
        out += [f"    s -= L{m}[{i}] * x{m}" for m in range(i + 1, k)]
        out.append(f"    d = L{i}[{i}]")
        out.append(f"    x{i} = s / d if d != 0 else copysign(inf, s) if s != 0 else nan")
    out.append(f"    return [{', '.join(f'x{i}' for i in range(k))}]")
    # (L L^T)^-1 = M^T M, M = L^-1
    out += ["", f"def cholesky_inverse_{k}(L):"]
    out.append(f"    {', '.join(f'L{i}' for i in range(k))} = L")
    for j in range(k):
        out.append(f"    d = L{j}[{j}]")
        out.append(f"    M{j}_{j} = 1.0 / d if d != 0 else inf")
        for i in range(j + 1, k):
            out.append(f"    s = L{i}[{j}] * M{j}_{j}")
            out += [f"    s = s + L{i}[{m}] * M{m}_{j}" for m in range(j + 1, i)]
            out.append(f"    d = L{i}[{i}]")
            out.append(f"    M{i}_{j} = -s / d if d != 0 else nan")
    for i in range(k):
        for j in range(i + 1):
            out.append(f"    s = M{i}_{i} * M{i}_{j}")
            out += [f"    s = s + M{m}_{i} * M{m}_{j}" for m in range(i + 1, k)]
            out.append(f"    C{i}_{j} = s")
    rows = ", ".join("[" + ", ".join(f"C{max(i, j)}_{min(i, j)}" for j in range(k)) + "]" for i in range(k))
    out.append(f"    return [{rows}]")
    return "\n".join(out) + "\n"


_ns = {"sqrt": math.sqrt, "nan": math.nan, "inf": math.inf, "copysign": math.copysign}
exec(compile(_unrolled_sources(6), "<markercl.solver._vec: unrolled 6 x 6 kernels>", "exec"), _ns)
cholesky_6 = _ns["cholesky_6"]  # cholesky_list for k = 6
cholesky_solve_6 = _ns["cholesky_solve_6"]  # cholesky_solve_list for k = 6
cholesky_inverse_6 = _ns["cholesky_inverse_6"]  # cholesky_inverse_list for k = 6
del _ns
