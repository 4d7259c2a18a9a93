"""System 5 ``{b1, b2; d34; d56}``: closed form, four solutions (Section V, eqs. 22-29).

Zhou & Roumeliotis, Lemma 4. Mutual bearings at the first time step, the
distance at two further steps. The mutual bearings fix ``C`` up to the angle
alpha about ``b1`` (eqs. 9-13, :mod:`markercl.minimal.mutual`); the unknowns
left are alpha and ``d12`` (``p = d12 b1``). The distance constraints (eqs.
22-23)::

    |d12 b1 + C 2p4 - 1p3|^2 = d34^2,   |d12 b1 + C 2p6 - 1p5|^2 = d56^2

are linear in ``(c_alpha, s_alpha)`` with coefficients ``l11, l12, l21, l22``
independent of ``d12`` and ``l13, l23`` quadratic in ``d12`` (eqs. 24-25; no
cross terms because ``b1`` is the rotation axis of ``Rx(alpha)``). In the
basis E, with ``r = E^T 1p_{2k+1}`` and ``q = Ry(beta0) E^T 2p_{2k+2}``::

    l_k1 = -2 (r_y q_y + r_z q_z),   l_k2 = -2 (r_z q_y - r_y q_z),
    l_k3 = d12^2 + 2 (r_x - q_x) d12 + |q|^2 + |r|^2 - 2 r_x q_x - d^2

Eq. 26 solves for ``(c_alpha, s_alpha)``; ``c^2 + s^2 = 1`` gives the quartic::

    (l22 l13 - l12 l23)^2 + (l11 l23 - l21 l13)^2 - (l11 l22 - l12 l21)^2 = 0

whose real roots ``d12`` each give one solution (eq. 26 back-substituted,
then polished by Newton steps on eqs. 22-23, which matters for close roots);
the second branch (eqs. 27-29) repeats the same rotations (eq. 21). The
determinant ``l11 l22 - l12 l21 = 0`` is reported (``l_det_zero``), not
divided by: it happens for instance when both robots drive in straight lines
from their starting points (``1p5 || 1p3`` and ``2p6 || 2p4``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from markercl.minimal._base import check_base_form, finite
from markercl.minimal.mutual import cross3, mutual_basis, rotation_family
from markercl.minimal.problem import Problem
from markercl.minimal.result import Solution, SolverResult

__all__ = ["solve_system5", "system5", "REAL_ROOT_TOL"]

#: a root of the quartic counts as real when |Im| <= REAL_ROOT_TOL * max(1, |root|).
REAL_ROOT_TOL = 1e-8
_DET_TOL = 1e-12


def _coefficients(basis, r_world, q_world, d):
    r = basis.E.T @ r_world
    q = basis.Ry0 @ (basis.E.T @ q_world)
    l1 = -2.0 * (r[1] * q[1] + r[2] * q[2])
    l2 = -2.0 * (r[2] * q[1] - r[1] * q[2])
    l3 = np.array([q @ q + r @ r - 2.0 * r[0] * q[0] - d * d, 2.0 * (r[0] - q[0]), 1.0])  # low -> high
    return l1, l2, l3


def _horner(coef, x):
    """Value of the polynomial ``coef`` (low -> high) at ``x``."""
    y = 0.0
    for c in coef[::-1]:
        y = y * x + c
    return y


def _polish(coef, x, iterations=3):
    """Newton steps on the real polynomial ``coef`` (low -> high) from ``x``."""
    dcoef = coef[1:] * np.arange(1, len(coef))
    f = _horner(coef, x)
    for _ in range(iterations):
        g = _horner(dcoef, x)
        if g == 0 or not np.isfinite(f / g):
            break
        x_new = x - f / g
        f_new = _horner(coef, x_new)
        if abs(f_new) >= abs(f):
            break
        x, f = x_new, f_new
    return x


def _newton_eqs_22_23(basis, b1, data, d12, alpha, iterations=4):
    """Newton on eqs. 22-23 themselves in ``(d12, alpha)``.

    Two roots of the quartic close together (a near-double root) lose
    digits in the polynomial; one or two Newton steps on the distance
    equations restore them. A step is kept only when it lowers the residual.
    """
    e1 = -b1

    def f_and_j(d, a):
        C = rotation_family(basis, np.cos(a), np.sin(a))
        f = np.empty(2)
        J = np.empty((2, 2))
        for k, (r, q, dist) in enumerate(data):
            Cq = C @ q
            w = d * b1 + Cq - r
            f[k] = w @ w - dist * dist
            J[k] = (2.0 * (w @ b1), 2.0 * (w @ cross3(e1, Cq)))  # d(Cq)/d(alpha) = e1 x Cq
        return f, J

    f, J = f_and_j(d12, alpha)
    tiny = 16 * np.finfo(float).eps * max(dist * dist for _, _, dist in data)
    for _ in range(iterations):
        if np.max(np.abs(f)) <= tiny:
            break
        try:
            step = np.linalg.solve(J, -f)
        except np.linalg.LinAlgError:
            break
        fn, Jn = f_and_j(d12 + step[0], alpha + step[1])
        if not np.linalg.norm(fn) < np.linalg.norm(f):
            break
        d12, alpha, f, J = d12 + step[0], alpha + step[1], fn, Jn
    return d12, alpha


def solve_system5(
    b1: ArrayLike,
    b2: ArrayLike,
    p1_3: ArrayLike,
    p2_4: ArrayLike,
    d34: float,
    p1_5: ArrayLike,
    p2_6: ArrayLike,
    d56: float,
) -> SolverResult:
    """All real solutions of System 5 from the paper's quantities.

    Args:
        b1: (3,) unit bearing robot 1 -> robot 2 at the first step, frame {1}.
        b2: (3,) unit bearing robot 2 -> robot 1 at the first step, frame {2}.
        p1_3, p2_4: (3,) the robots' positions at the second step (frames {1}, {2}).
        d34: distance at the second step.
        p1_5, p2_6: (3,) the robots' positions at the third step.
        d56: distance at the third step.

    Returns:
        A :class:`SolverResult` with up to four solutions; ``Solution.distances
        = (d12, d34, d56)``; a root ``d12 <= 0`` gives an infeasible solution
        (bearings reversed). ``details`` holds ``L`` (the 2x2 matrix of eq. 26),
        ``det``, the quartic coefficients (low -> high) and all its complex roots.
    """
    b1, b2 = np.asarray(b1, float), np.asarray(b2, float)
    p1_3, p2_4, p1_5, p2_6 = (np.asarray(x, float) for x in (p1_3, p2_4, p1_5, p2_6))
    if not finite(b1, b2, p1_3, p2_4, d34, p1_5, p2_6, d56) or min(np.linalg.norm(b1), np.linalg.norm(b2)) == 0:
        return SolverResult(5, "invalid_input")
    basis = mutual_basis(b1, b2)  # eqs. 9-13
    l11, l12, l13 = _coefficients(basis, p1_3, p2_4, d34)  # eq. 24
    l21, l22, l23 = _coefficients(basis, p1_5, p2_6, d56)  # eq. 25
    det = l11 * l22 - l12 * l21
    L = np.array([[l11, l12], [l21, l22]])
    details = {**basis.as_dict(), "L": L, "det": det, "l13": l13, "l23": l23}
    if not abs(det) > _DET_TOL * np.hypot(l11, l12) * np.hypot(l21, l22):
        return SolverResult(5, "l_det_zero", (), details)
    # det * [c, s] = -adj(L) [l13, l23]   (eq. 26), polynomials in d12
    nc = l12 * l23 - l22 * l13  # (3,) low -> high
    ns = l21 * l13 - l11 * l23
    quartic = np.convolve(nc, nc) + np.convolve(ns, ns)
    quartic[0] -= det * det
    nz = np.flatnonzero(quartic)
    quartic = quartic[: nz[-1] + 1] if len(nz) else quartic[:1]
    roots = np.roots(quartic[::-1]) if len(quartic) > 1 else np.array([], dtype=complex)
    details.update(quartic=quartic, roots=roots)
    real = [z.real for z in roots if abs(z.imag) <= REAL_ROOT_TOL * max(1.0, abs(z))]
    data = ((p1_3, p2_4, d34), (p1_5, p2_6, d56))
    sols = []
    for d12 in sorted(real):
        d12 = float(_polish(quartic, d12))
        c = _horner(nc, d12) / det
        s = _horner(ns, d12) / det
        d12, alpha = _newton_eqs_22_23(basis, b1, data, d12, np.arctan2(s, c))
        C = rotation_family(basis, np.cos(alpha), np.sin(alpha))
        sols.append(Solution(C, d12 * b1, d12 > 0, (d12, d34, d56)))
    if not sols:
        return SolverResult(5, "no_real_root", (), details)
    status = "b2x_zero" if basis.b2x_zero else "ok"
    return SolverResult(5, status, tuple(sols), details)


def system5(problem: Problem) -> SolverResult:
    """System 5 on a problem in base form (steps 0, 1, 2 = ``{b1, b2}``, ``{d}``, ``{d}``)."""
    check_base_form(problem, 5)
    m0, m1, m2 = problem.measurements
    return solve_system5(m0.b1, m0.b2, problem.p1_k[1], problem.p2_k[1], m1.d, problem.p1_k[2], problem.p2_k[2], m2.d)
