"""Systems 8 ``{b1; b3; b5}``, 9 ``{b1; b3; b6}`` and 10 ``{d12, b1; d34; d56; d78}``: three quadrics in P^3.

Zhou & Roumeliotis, Table I (the paper defers these to its technical report
[24]; the reductions below are ours, in the paper's notation, with eqs. 2-3 as
the pattern). Each becomes three quadrics in four homogeneous unknowns, whose
8 intersection points (Bezout: ``2^3``; the counts of ``docs/minimal.md``, by
monodromy and by a Groebner basis, are 8 for each system) are computed by
:func:`markercl.minimal.quadrics.intersect_three_quadrics`, one small
eigenproblem:

* **System 10** (``p = d12 b1`` known, distances at three more steps): eq. 2 at
  step k, ``|p + C 2p_k - 1p_k| = d_k``, is ``2 g_k^T C h_k = d_k^2 - |g_k|^2 -
  |h_k|^2`` with ``g_k = p - 1p_k``, ``h_k = 2p_k``: linear in ``C``. With
  ``C = Q(q) / q^T q`` (``q`` a quaternion, ``Q`` quadratic) it is the quadric
  ``g_k^T Q(q) h_k - kappa_k q^T q = 0`` in ``q``: three quadrics in ``q``, whose
  points ``q`` and ``-q`` are one rotation.
* **System 8** (robot 1's bearings at three steps): robot 2's positions at the
  three steps in frame {1} are ``X_k = 1p_k + mu_k b_k`` (``mu_k`` the unknown
  signed distances, ``1p_0 = 0``); in frame {2} they are ``Y_k = 2p_k``. A
  rigid motion maps ``Y_k`` onto ``X_k`` exactly when the triangles are
  congruent, ``|X_i - X_j|^2 = |Y_i - Y_j|^2`` for the three pairs: three
  quadrics in ``(mu_0, mu_1, mu_2, 1)``. In 3D two congruent triangles are
  related by exactly one proper rotation and translation (a mirrored copy is
  turned over about its plane), found here from the three point pairs.
* **System 9** (robot 1's bearings at two steps, robot 2's at a third): frame
  {1} holds robot 2 at steps 0 and 1, ``X_0 = mu_0 b_1``, ``X_1 = 1p_3 + mu_1
  b_3``, and robot 1 at the third step, ``X_2 = 1p_5``; frame {2} holds the same
  three points as ``Y_0 = 0``, ``Y_1 = 2p_4`` and ``Y_2 = 2p_6 + mu_2 b_6``
  (robot 2's bearing ``b_6``, frame {2}, points at robot 1): the same three
  congruence quadrics.

A solution is feasible when every ``mu_k > 0`` (finalize recomputes this from
the measurement equations). Singular configurations: System 8, robot 2's
three positions on one line (``0, 2p_4, 2p_6`` collinear: the rotation about
that line is free, status ``rotation_free``); Systems 8-10 generally: data
for which the three quadrics do not meet in 8 isolated points (the
eigenproblem's check fails). Whenever the eigenproblem's points do not
satisfy the quadrics to ``1e-8`` (relative), the problem is passed to the
homotopy solver (:func:`markercl.minimal.homotopy_solvers.solve_by_homotopy`),
which then gives the answer and the status.
"""

from __future__ import annotations

import numpy as np

from markercl.minimal._base import check_base_form
from markercl.minimal.equations import BaseData, base_data, finalize
from markercl.minimal.formulation import quat_matrix
from markercl.minimal.homotopy_solvers import REAL_TOL, solve_by_homotopy
from markercl.minimal.problem import Problem
from markercl.minimal.quadrics import intersect_three_quadrics
from markercl.minimal.result import SolverResult

__all__ = ["system8", "system9", "system10", "solve_by_quadrics", "QUADRIC_TOL"]

#: The eigenproblem's 8 points must satisfy the quadrics to this (relative); else the homotopy solves the problem.
QUADRIC_TOL = 1e-8

# Q(q)_ij = sum_ab _QT[i, j, a, b] q_a q_b (symmetric in a, b)
_QT = np.zeros((3, 3, 4, 4))
for _a in range(4):
    for _b in range(4):
        _e = np.zeros(4)
        _e[_a] += 1.0
        _e[_b] += 1.0
        _f, _g = np.zeros(4), np.zeros(4)
        _f[_a], _g[_b] = 1.0, 1.0
        # polarisation: Q(e_a + e_b) - Q(e_a) - Q(e_b) = 2 B(e_a, e_b)
        _QT[:, :, _a, _b] = 0.5 * (quat_matrix(_e) - quat_matrix(_f) - quat_matrix(_g)) if _a != _b else quat_matrix(_f)


def _congruence_quadric(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``|A m|^2 - |B m|^2`` for ``m = (mu_0, mu_1, mu_2, 1)`` as a ``4 x 4`` matrix (``A, B (3, 4)``)."""
    return A.T @ A - B.T @ B


def _kabsch(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The proper rigid motions with ``X_i = p + C Y_i`` for point triples ``X, Y (N, 3, 3)`` (least squares)."""
    xm, ym = X.mean(axis=1), Y.mean(axis=1)
    H = np.einsum("nki,nkj->nij", Y - ym[:, None], X - xm[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", U, Vt)))
    D = np.ones((len(X), 3))
    D[:, 2] = np.where(d == 0, 1.0, d)
    C = np.einsum("nji,nj,nkj->nik", Vt, D, U)  # V D U^T
    return C, xm - np.einsum("nij,nj->ni", C, ym)


def _real(X: np.ndarray) -> np.ndarray:
    """Points whose imaginary part is below :data:`REAL_TOL` of their size (unit norm rows)."""
    return np.abs(X.imag).max(axis=1) <= REAL_TOL


def _quadrics(number: int, data: BaseData):
    """The three quadrics ``(3, 4, 4)`` of a base problem (scaled units) and a function from points to poses."""
    L = data.scale
    s, q, u, w = data.s / L, data.q / L, data.u, data.w
    z = np.zeros(3)
    if number == 10:
        p = data.d[0] * u[0] / L
        Qs = []
        for k in (1, 2, 3):
            g, h = p - s[k], q[k]
            kappa = 0.5 * ((data.d[k] / L) ** 2 - g @ g - h @ h)
            Qs.append(np.einsum("i,j,ijab->ab", g, h, _QT) - kappa * np.eye(4))

        def poses(X):
            Xr = np.real(X)
            C = quat_matrix(Xr) / np.einsum("ni,ni->n", Xr, Xr)[:, None, None]
            return C, np.broadcast_to(p * L, (len(X), 3)).copy()

        return np.array(Qs), poses
    # Systems 8, 9: the points X_k (frame {1}) and Y_k (frame {2}) as 3 x 4 matrices acting on (mu0, mu1, mu2, 1)
    Xa = [np.column_stack([u[0], z, z, z]), np.column_stack([z, u[1], z, s[1]])]
    Ya = [np.zeros((3, 4)), np.column_stack([z, z, z, q[1]])]
    if number == 8:
        Xa.append(np.column_stack([z, z, u[2], s[2]]))
        Ya.append(np.column_stack([z, z, z, q[2]]))
    else:
        Xa.append(np.column_stack([z, z, z, s[2]]))
        Ya.append(np.column_stack([z, z, w[2], q[2]]))
    Qs = np.array([_congruence_quadric(Xa[i] - Xa[j], Ya[i] - Ya[j]) for i, j in ((0, 1), (0, 2), (1, 2))])

    def poses(X):
        m = np.real(X) / np.real(X[:, 3:4])
        Xp = np.einsum("kij,nj->nki", np.array(Xa), m)
        Yp = np.einsum("kij,nj->nki", np.array(Ya), m)
        C, p = _kabsch(Xp, Yp)
        return C, p * L

    return Qs, poses


def solve_by_quadrics(number: int, problem: Problem) -> SolverResult:
    """All real solutions of base System 8, 9 or 10 (``problem`` in base form).

    Returns:
        A :class:`~markercl.minimal.result.SolverResult`; ``details`` holds
        ``method`` (``"quadrics"``, or ``"homotopy"`` when the eigenproblem's
        check failed and the homotopy answered), ``residual`` (the largest of
        the 8 points), ``n_complex`` (8) and the points ``x``. Statuses
        ``ok``, ``no_real_root``, ``rotation_free``, ``invalid_input``, or the
        homotopy's.
    """
    check_base_form(problem, number)
    data = base_data(problem)
    if not data.finite():
        return SolverResult(number, "invalid_input")
    L = data.scale
    if number == 8:
        a, b = data.q[1] / L, data.q[2] / L
        if np.linalg.norm(np.cross(a, b)) <= 1e-9 * max(1.0, np.linalg.norm(a) * np.linalg.norm(b)):
            return SolverResult(
                number, "rotation_free", (), {"reason": "robot 2's three positions are collinear (2p4 x 2p6 = 0)"}
            )
    elif not np.abs(data.q).max() > 1e-9 * L:
        return SolverResult(number, "rotation_free", (), {"reason": "robot 2 did not move (all 2p_j = 0)"})
    Qs, poses = _quadrics(number, data)
    X, info = intersect_three_quadrics(Qs)
    if not info["residual"].max() <= QUADRIC_TOL:
        res = solve_by_homotopy(number, problem)
        details = dict(res.details)
        details.update(method="homotopy", quadric_residual=float(info["residual"].max()))
        return SolverResult(number, res.status, res.solutions, details)
    real = _real(X)
    if number != 10:
        real &= np.abs(X[:, 3]) > 1e-12  # a point at infinity has no finite distances
    sols = ()
    if real.any():
        C, p = poses(X[real])
        sols = finalize(data, C, p)
    details = {"method": "quadrics", "residual": float(info["residual"].max()), "n_complex": 8, "x": X}
    return SolverResult(number, "ok" if sols else "no_real_root", sols, details)


def system8(problem: Problem) -> SolverResult:
    """System 8 ``{b1; b3; b5}`` in base form: up to 8 real solutions (three congruence quadrics)."""
    return solve_by_quadrics(8, problem)


def system9(problem: Problem) -> SolverResult:
    """System 9 ``{b1; b3; b6}`` in base form: up to 8 real solutions (three congruence quadrics)."""
    return solve_by_quadrics(9, problem)


def system10(problem: Problem) -> SolverResult:
    """System 10 ``{d12, b1; d34; d56; d78}`` in base form: up to 8 real solutions (three quadrics in q)."""
    return solve_by_quadrics(10, problem)
