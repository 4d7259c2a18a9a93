"""Systems 11-13 by elimination templates: action-matrix solvers generated offline.

The measurement equations of :mod:`markercl.minimal.formulation` (Zhou &
Roumeliotis, Section III: eqs. 2-3 and their robot-2 form for every step),
written in the real quaternion chart ``q = (1, x, y, z)`` (``C = Q(q) / q^T q``),
with ``lambda`` (``p = lambda b_1``) as the fourth unknown, are solved by the action-matrix method:

* ``scripts/zr_templates.py`` found once, over a finite field with Macaulay2,
  the standard monomials ``B`` of the quotient ring (``|B|`` = 20, 24, 28
  for Systems 11-13: the solutions of these equations; for 11 and 12 that
  includes 4 and 8 spurious complex solutions with ``q^T q = 0``) and an
  elimination template: which multiples ``m f_i`` of the equations to stack
  so that, after eliminating the other monomials ``E``, every monomial of
  ``R = x_a B \\ B`` is expressed in ``B`` (shipped in
  ``data/zr_templates.npz``);
* per problem: the template matrix is filled with the problem's
  coefficients; its ``[E R]`` block is square (the generator keeps only the
  ``E`` columns that are pivots for generic data), so one LU solve
  eliminates ``E`` and gives ``R = -T B`` (Systems 11, 12, 13: 250 x 270,
  264 x 288, 224 x 252; ``|R|`` = 15, 17, 18, action variable ``z1``); the matrix of
  multiplication by ``x_a`` on ``B`` then has the solutions' monomial vectors
  as eigenvectors, from which every unknown is read;
* every eigen-solution gets Newton's method on the polynomial system
  (complex, at most 8 steps); the answer counts only when exactly 16, 16, 28
  points lie off the chart's spurious ``q^T q = 0`` and those converge to
  distinct points (all solutions, none lost). The problem is first turned by a fixed
  random rotation of robot 2's frame, so that no solution is likely near the
  chart's exceptional set (rotations by 180 degrees in the turned frame);
  when the check fails, a second rotation is tried, and then the homotopy
  solver (:mod:`markercl.minimal.homotopy_solvers`) answers.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from markercl.minimal._base import shipped_arrays
from markercl.minimal.formulation import Formulation, formulation
from markercl.minimal.taxonomy import base_system

__all__ = [
    "CHART",
    "GENERIC_SOLUTIONS",
    "TEMPLATE_SYSTEMS",
    "template_formulation",
    "Template",
    "load_template",
    "solve_template",
]

#: the quaternion chart of the templates: ``q = (1, x, y, z)`` (real)
CHART = np.array([1.0, 0.0, 0.0, 0.0])
#: the systems with a shipped template, and their number of solutions as written (``|B|``)
TEMPLATE_SYSTEMS = {11: 20, 12: 24, 13: 28}
#: of those, the solutions of the problem (off the chart's spurious ``q^T q = 1 + z^T z = 0``; docs/minimal.md)
GENERIC_SOLUTIONS = {11: 16, 12: 16, 13: 28}
#: a point is spurious when ``|q^T q| / (|q|^T |q|)`` is below this (a real rotation has 1)
SPURIOUS_TOL = 1e-6


def template_formulation(number: int) -> Formulation:
    """The formulation the template of base system ``number`` is written in (chart ``w = 1``, affine)."""
    return formulation(base_system(number).combination, CHART.astype(complex), None)


class Template:
    """A shipped elimination template, with its index tables for filling and for the action matrix.

    Attributes:
        number: the base system.
        formulation: its polynomial system.
        shape: ``(rows, columns)`` of the template matrix.
        nE, nR, nB: column counts of the eliminated, reducible and basis monomials.
        rank_E: rank of the ``E`` block for generic data.
        action: the action variable's index.
    """

    def __init__(self, number: int, z: dict):
        self.number = number
        self.formulation = f = template_formulation(number)
        k = f"s{number}_"
        row_eq, row_mult, cols = z[k + "row_eq"], z[k + "row_mult"], z[k + "cols"]
        self.nE, self.nR = int(z[k + "nE"]), int(z[k + "nR"])
        self.rank_E = int(z[k + "rank_E"])
        self.action = int(z[k + "action"])
        self.nB = len(cols) - self.nE - self.nR
        self.shape = (len(row_eq), len(cols))
        pos = {tuple(e): j for j, e in enumerate(cols.tolist())}
        E = f.system.exponents
        T = f.system.T
        supp = [np.flatnonzero(np.abs(T[:, e, :]).max(axis=0) > 0) for e in range(f.system.n)]
        ri, ci, ei, ki = [], [], [], []
        for r, (i, m) in enumerate(zip(row_eq.tolist(), row_mult)):
            for mono in supp[i]:
                c = pos.get(tuple(m + E[mono]))
                if c is None:  # a column dropped by the generator (in the span of the kept E columns)
                    continue
                ri.append(r)
                ci.append(c)
                ei.append(i)
                ki.append(mono)
        self._fill = (np.array(ri), np.array(ci), np.array(ei), np.array(ki))
        B = cols[self.nE + self.nR :]
        bpos = {tuple(e): j for j, e in enumerate(B.tolist())}
        rpos = {tuple(e): j for j, e in enumerate(cols[self.nE : self.nE + self.nR].tolist())}
        step = np.zeros(f.system.n, dtype=np.int64)
        step[self.action] = 1
        in_b, src = [], []
        for b in B:
            e = tuple(b + step)
            in_b.append(e in bpos)
            src.append(bpos[e] if e in bpos else rpos[e])
        self._in_b, self._src = np.array(in_b), np.array(src)
        n = f.system.n
        self._one = bpos[(0,) * n]
        self._vars = np.array([bpos[tuple(np.eye(n, dtype=np.int64)[j])] for j in range(n)])

    def matrix(self, A: np.ndarray) -> np.ndarray:
        """The template matrix ``(rows, columns)`` for the system's coefficients ``A (n, M)``."""
        ri, ci, ei, ki = self._fill
        Mt = np.zeros(self.shape, dtype=A.dtype)
        Mt[ri, ci] = A[ei, ki]
        return Mt

    def solve(self, A: np.ndarray) -> np.ndarray:
        """All ``|B|`` solutions ``(nB, n)`` (complex) of the system with coefficients ``A (n, M)`` (real, complex)."""
        Mt = self.matrix(A)
        nE, nR = self.nE, self.nR
        k = nE + nR
        if Mt.shape[0] == k:  # square [E R] (the shipped templates): one LU solve
            Tm = np.linalg.solve(Mt[:, :k], Mt[:, k:])[nE:]
        else:  # the combinations of the rows free of E: the left null space of the E block (SVD)
            U = np.linalg.svd(Mt[:, :nE], full_matrices=True)[0]
            Y = U[:, self.rank_E :].conj().T
            Tm = np.linalg.lstsq(Y @ Mt[:, nE:k], Y @ Mt[:, k:], rcond=None)[0]
        act = np.zeros((self.nB, self.nB), dtype=Tm.dtype)
        rows_b = np.flatnonzero(self._in_b)
        act[rows_b, self._src[rows_b]] = 1.0
        rows_r = np.flatnonzero(~self._in_b)
        act[rows_r] = -Tm[self._src[rows_r]]
        _, V = np.linalg.eig(act)
        return (V[self._vars] / V[self._one]).T


def _newton(system, A: np.ndarray, X: np.ndarray, iterations: int, tol: float = 1e-10):
    """Newton's method on ``A m(x) = 0`` from ``X (N, n)``; converged: last step below ``tol (1 + |x|)``."""
    M = system.M
    conv = np.zeros(len(X), dtype=bool)
    for _ in range(iterations):
        m = system.monomials(X)
        F = m[:, :M] @ A.T
        J = np.einsum("em,nmi->nei", A, system.monomial_jacobian(m)[:, :M])
        try:
            dx = np.linalg.solve(J, -F[..., None])[..., 0]
        except np.linalg.LinAlgError:
            return X, conv
        nd = np.linalg.norm(dx, axis=1)
        X = X + dx
        conv = np.isfinite(nd) & (nd <= tol * (1.0 + np.linalg.norm(X, axis=1)))
        if conv.all():
            break
    return X, conv


@cache
def load_template(number: int) -> Template:
    """The shipped template of base system ``number`` (11-13).

    Raises:
        KeyError: for a system without a template.
    """
    if number not in TEMPLATE_SYSTEMS:
        raise KeyError(f"System {number} has no elimination template")
    return Template(number, shipped_arrays("zr_templates.npz"))


def solve_template(number: int, A: np.ndarray, newton_iterations: int = 8) -> tuple[np.ndarray, dict]:
    """All solutions of base system ``number``'s template formulation with coefficients ``A (n, M)``.

    Args:
        number: 11-13.
        A: the coefficients, ``template_formulation(number).system.coefficients(P)[0]``.
        newton_iterations: at most this many steps of Newton's method on the
            polynomial system from every eigen-solution (it stops when all converged).

    Returns:
        ``(X, info)``: ``X (|B|, n)`` complex; ``info["spurious"] (|B|,)`` marks
        the chart's spurious points (``q^T q = 0``, never a rotation);
        ``info["complete"]`` is True when exactly ``GENERIC_SOLUTIONS[number]``
        points are not spurious, every one of them converged (relative step
        below ``1e-10``) and they are pairwise distinct (the spurious points
        are often nearly singular: Newton converges slowly there, and they are
        never used); ``info["converged"] (|B|,)``, ``info["min_distance"]``
        (between the non-spurious points, relative).
    """
    t = load_template(number)
    with np.errstate(all="ignore"):
        try:
            X = t.solve(np.asarray(A))
        except (np.linalg.LinAlgError, ValueError):
            return np.zeros((0, t.formulation.system.n), complex), {"complete": False}
        if not np.isfinite(X).all():
            return X, {"complete": False}
        X, conv = _newton(t.formulation.system, np.asarray(A), X.astype(complex), newton_iterations)
        qq = t.formulation.quaternion(X)
        spurious = ~(np.abs(np.einsum("ni,ni->n", qq, qq)) > SPURIOUS_TOL * np.einsum("ni,ni->n", abs(qq), abs(qq)))
    Xg = X[~spurious]
    scale = 1.0 + np.linalg.norm(Xg, axis=1)
    D = np.linalg.norm(Xg[:, None] - Xg[None], axis=2) / scale[:, None]
    np.fill_diagonal(D, np.inf)
    dmin = float(D.min()) if len(Xg) > 1 else np.inf
    complete = bool(len(Xg) == GENERIC_SOLUTIONS[number] and conv[~spurious].all() and dmin > 1e-6)
    return X, {"complete": complete, "spurious": spurious, "converged": conv, "min_distance": dmin}
