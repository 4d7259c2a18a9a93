"""The six measurement equations of a base-form minimal problem: data, residuals, Newton polish.

Zhou & Roumeliotis, Section III. A base-form problem (steps ``0..K-1``) gives,
with ``r_k = p + C q_k - s_k`` (robot 1 to robot 2 at step k, frame {1};
``s_k = {}^1p_{2k+1}``, ``q_k = {}^2p_{2k+2}``):

* a distance: ``|r_k| - d_k = 0``;
* robot 1's bearing ``u_k = b_i`` (frame {1}): ``e^T r_k / |r_k| = 0`` for the
  two unit vectors ``e`` normal to ``u_k``, the sines of the bearing error
  along them;
* robot 2's bearing ``w_k = b_j`` (frame {2}): ``f^T C^T r_k / |r_k| = 0``
  for the two unit ``f`` normal to ``w_k``.

Six equations for the six unknowns of ``(C, p)``. Every solver (closed form
or homotopy) ends with :func:`finalize`: Newton's method on these equations
in real arithmetic (``C <- exp([omega]x) C``, ``p <- p + delta``, exact
Jacobian), a residual check, the feasibility flag (every bearing pointing the
measured way: ``u_k^T r_k > 0``, ``-w_k^T C^T r_k > 0``) and removal of
duplicates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markercl.geometry import so3_exp
from markercl.minimal._base import bearing1_initial, bearing2_initial
from markercl.minimal.formulation import normal_pair
from markercl.minimal.problem import Problem
from markercl.minimal.result import Solution

__all__ = ["BaseData", "base_data", "equations", "polish", "finalize", "RESIDUAL_TOL", "DUPLICATE_TOL"]

#: A real solution is returned only when, after the polish, every bearing holds to this (radians)
#: and every distance to this in metres (times ``scale / 1e6 m`` for problems larger than 1000 km,
#: where double precision cannot reach 1e-8 m).
RESIDUAL_TOL = 1e-8
#: Two polished solutions closer than this (rotation in radians, position relative to the scale) are one.
DUPLICATE_TOL = 1e-7


@dataclass(frozen=True)
class BaseData:
    """The data of a base-form problem in the paper's quantities.

    Attributes:
        combination: the step sets, in order.
        s: ``(K, 3)`` robot 1's positions ``{}^1p_{2k+1}`` (frame {1}); ``s[0] = 0``.
        q: ``(K, 3)`` robot 2's positions ``{}^2p_{2k+2}`` (frame {2}); ``q[0] = 0``.
        d: ``(K,)`` distances, NaN where not measured.
        u: ``(K, 3)`` robot 1's bearings in frame {1} (``b_i := {}^1_iC {}^ib_j``), NaN where none.
        w: ``(K, 3)`` robot 2's bearings in frame {2} (``b_j := {}^2_jC {}^jb_i``), NaN where none.
        scale: a length of the problem (RMS of the positions and distances), metres.
    """

    combination: tuple
    s: np.ndarray
    q: np.ndarray
    d: np.ndarray
    u: np.ndarray
    w: np.ndarray
    scale: float

    @property
    def kinds(self) -> list[frozenset]:
        """The measured kinds of each step, in order (the combination as a list)."""
        return list(self.combination)

    def finite(self) -> bool:
        """Whether every measured quantity and position is finite."""
        vals = [self.s, self.q]
        for k, ks in enumerate(self.combination):
            if "d" in ks:
                vals.append(self.d[k : k + 1])
            if "b1" in ks:
                vals.append(self.u[k])
            if "b2" in ks:
                vals.append(self.w[k])
        return bool(all(np.isfinite(v).all() for v in vals))


def base_data(problem: Problem) -> BaseData:
    """:class:`BaseData` of a problem in base form (steps ``0..K-1``, see :func:`markercl.minimal.reduce_problem`)."""
    K = len(problem.measurements)
    s = np.asarray(problem.p1_k[:K], float)
    q = np.asarray(problem.p2_k[:K], float)
    d = np.full(K, np.nan)
    u = np.full((K, 3), np.nan)
    w = np.full((K, 3), np.nan)
    for k, m in enumerate(problem.measurements):
        if m.d is not None:
            d[k] = m.d
        if m.b1 is not None:
            u[k] = bearing1_initial(problem, k)
        if m.b2 is not None:
            w[k] = bearing2_initial(problem, k)
    lengths = np.concatenate([np.linalg.norm(s[1:], axis=1), np.linalg.norm(q[1:], axis=1), d[np.isfinite(d)]])
    lengths = lengths[np.isfinite(lengths)]
    scale = float(np.sqrt(np.mean(lengths**2))) if len(lengths) else 1.0
    if not scale > 0:
        scale = 1.0
    return BaseData(problem.combination, s, q, d, u, w, scale)


def _rows(data: BaseData):
    """The equation rows: ``(kind, step, normal vector or None)``."""
    rows = []
    for k, ks in enumerate(data.combination):
        if "d" in ks:
            rows.append(("d", k, None))
        if "b1" in ks:
            for e in normal_pair(data.u[k]):
                rows.append(("b1", k, e))
        if "b2" in ks:
            for f in normal_pair(data.w[k]):
                rows.append(("b2", k, f))
    return rows


def _skew(v):
    """``[v]x`` for ``v (N, 3)`` -> ``(N, 3, 3)``."""
    Z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([Z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], Z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], Z], -1),
        ],
        -2,
    )


def equations(
    data: BaseData, C: np.ndarray, p: np.ndarray, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray] | np.ndarray:
    """The six equations (module docstring) at poses ``C (N, 3, 3)``, ``p (N, 3)``.

    Returns:
        ``g (N, 6)`` and, with ``jacobian``, ``G (N, 6, 6)``, the derivatives
        with respect to ``(omega, delta)`` of ``C <- exp([omega]x) C``,
        ``p <- p + delta``. Distance rows are divided by ``data.scale`` so that
        all rows are dimensionless.
    """
    rows = _rows(data)
    N = C.shape[0]
    g = np.empty((N, len(rows)))
    G = np.empty((N, len(rows), 6)) if jacobian else None
    cache: dict = {}
    for j, (kind, k, vec) in enumerate(rows):
        if k not in cache:
            Cq = C @ data.q[k]
            r = p + Cq - data.s[k]
            rho = np.linalg.norm(r, axis=1)
            cache[k] = (Cq, r, rho)
        Cq, r, rho = cache[k]
        if kind == "d":
            g[:, j] = (rho - data.d[k]) / data.scale
            if jacobian:
                n = r / rho[:, None]
                G[:, j, :3] = -np.einsum("ni,nij->nj", n, _skew(Cq)) / data.scale  # dr/domega = -[Cq]x
                G[:, j, 3:] = n / data.scale
        elif kind == "b1":
            er = r @ vec
            g[:, j] = er / rho
            if jacobian:
                dg_dr = vec[None, :] / rho[:, None] - (er / rho**3)[:, None] * r
                G[:, j, :3] = -np.einsum("ni,nij->nj", dg_dr, _skew(Cq))
                G[:, j, 3:] = dg_dr
        else:  # b2: h = C^T r = C^T (p - s) + q
            h = np.einsum("nji,nj->ni", C, r)
            fh = h @ vec
            g[:, j] = fh / rho
            if jacobian:
                dg_dh = vec[None, :] / rho[:, None] - (fh / rho**3)[:, None] * h
                # dh/domega = C^T [p - s]x, dh/dp = C^T
                dg_dv = np.einsum("ni,nji->nj", dg_dh, C)  # (dg/dh) C^T, as a row acting on frame {1}
                G[:, j, :3] = np.einsum("ni,nij->nj", dg_dv, _skew(p - data.s[k]))
                G[:, j, 3:] = dg_dv
    return (g, G) if jacobian else g


def polish(
    data: BaseData, C: np.ndarray, p: np.ndarray, iterations: int = 6
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton's method on :func:`equations` from poses ``C (N, 3, 3)``, ``p (N, 3)`` (real).

    A step is kept only while it lowers the residual. Returns ``(C, p, g)``
    with ``g (N, 6)`` the final equation values.
    """
    C, p = C.copy(), p.copy()
    g, G = equations(data, C, p)
    tiny = 16 * np.finfo(float).eps
    for _ in range(iterations):
        nrm = np.abs(g).max(axis=1)
        todo = nrm > tiny
        if not todo.any():
            break
        try:
            step = -np.linalg.solve(G[todo], g[todo][..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.zeros((int(todo.sum()), 6))
            for a, i in enumerate(np.flatnonzero(todo)):
                try:
                    step[a] = -np.linalg.solve(G[i], g[i])
                except np.linalg.LinAlgError:
                    step[a] = 0.0
        idx = np.flatnonzero(todo)
        Cn = np.einsum("nij,njk->nik", so3_exp_batch(step[:, :3]), C[idx])
        pn = p[idx] + step[:, 3:] * data.scale
        gn, Gn = equations(data, Cn, pn)
        better = np.abs(gn).max(axis=1) < nrm[idx]
        if not better.any():
            break
        b = idx[better]
        C[b], p[b], g[b], G[b] = Cn[better], pn[better], gn[better], Gn[better]
        if np.abs(step).max() < 1e-12:  # quadratic convergence: the next step would be ~1e-24
            break
    return C, p, g


def so3_exp_batch(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for rotation vectors ``w (N, 3)`` -> ``(N, 3, 3)``."""
    if len(w) == 0:
        return np.zeros((0, 3, 3))
    if len(w) == 1:
        return so3_exp(w[0])[None]
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-8
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(th) / np.where(small, 1.0, th))
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th) ** 2)
    K = _skew(w)
    return np.eye(3)[None] + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _signed_distances(data: BaseData, C: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Per step: ``u_k^T r_k`` where robot 1 measured a bearing, else ``-w_k^T C^T r_k`` where robot 2
    did, else ``|r_k|``. ``-> (N, K)``; all positive for a feasible solution."""
    N, K = len(C), len(data.combination)
    out = np.empty((N, K))
    for k, ks in enumerate(data.combination):
        r = p + C @ data.q[k] - data.s[k]
        if "b1" in ks:
            out[:, k] = r @ data.u[k]
        elif "b2" in ks:
            out[:, k] = -np.einsum("nji,nj->ni", C, r) @ data.w[k]
        else:
            out[:, k] = np.linalg.norm(r, axis=1)
    return out


def _feasible(data: BaseData, C: np.ndarray, p: np.ndarray) -> np.ndarray:
    ok = np.ones(len(C), dtype=bool)
    for k, ks in enumerate(data.combination):
        r = p + C @ data.q[k] - data.s[k]
        if "b1" in ks:
            ok &= r @ data.u[k] > 0
        if "b2" in ks:
            ok &= -np.einsum("nji,nj->ni", C, r) @ data.w[k] > 0
    return ok


def finalize(data: BaseData, C: np.ndarray, p: np.ndarray, polish_iterations: int = 6) -> tuple[Solution, ...]:
    """Polish candidate real poses, keep those that satisfy the equations, flag feasibility, deduplicate.

    Args:
        data: the problem's data.
        C: ``(N, 3, 3)`` candidate rotations (projected onto SO(3) here).
        p: ``(N, 3)`` candidate positions.
        polish_iterations: Newton iterations at most.

    Returns:
        The solutions, sorted by the first signed distance (feasible first among equals).
    """
    if len(C) == 0:
        return ()
    U, _, Vt = np.linalg.svd(C)
    D = np.ones((len(C), 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    C = U @ (D[:, :, None] * Vt)
    C, p, g = polish(data, C, p, polish_iterations)
    is_d = np.array([kind == "d" for kind, _, _ in _rows(data)])
    limit = np.where(is_d, RESIDUAL_TOL * max(1.0, 1e-6 * data.scale) / data.scale, RESIDUAL_TOL / np.sqrt(2.0))
    good = np.isfinite(g).all(axis=1) & (np.abs(g) <= limit).all(axis=1)
    C, p = C[good], p[good]
    if len(C) == 0:
        return ()
    sd = _signed_distances(data, C, p)
    feas = _feasible(data, C, p)
    order = np.lexsort((~feas, sd[:, 0]))
    sols: list[Solution] = []
    kept: list[int] = []
    for i in order:
        dup = False
        for j in kept:
            if np.linalg.norm(C[i] - C[j]) < DUPLICATE_TOL and np.linalg.norm(p[i] - p[j]) < DUPLICATE_TOL * max(
                1.0, data.scale
            ):
                dup = True
                break
        if dup:
            continue
        kept.append(i)
        sols.append(Solution(C[i], p[i].copy(), bool(feas[i]), tuple(float(v) for v in sd[i])))
    return tuple(sols)
