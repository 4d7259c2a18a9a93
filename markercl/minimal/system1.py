"""System 1 ``{d12, b1, b2; d34}``: closed form, two solutions (Section IV-A, C; eqs. 1-2, 7-21).

Zhou & Roumeliotis, Lemma 2. At the first time step both robots measure the
bearing towards the other and their distance; at a second step only the
distance. The position is measured directly, ``p = d12 b1``; the rotation
satisfies the mutual-bearing constraint ``b1 + C b2 = 0`` (eq. 1) and the
distance constraint (eq. 2)::

    v^T C 2p4 + a = 0,   v = 2 (p - 1p3),
    a = p^T p + 2p4^T 2p4 + 1p3^T 1p3 - 2 p^T 1p3 - d34^2

solved by :func:`markercl.minimal.mutual.solve_alpha_linear` (eqs. 14-16).
Both solutions share ``p``; they differ in the rotation about ``b1``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from markercl.minimal._base import check_base_form, finite
from markercl.minimal.mutual import mutual_basis, rotation_family, solve_alpha_linear
from markercl.minimal.problem import Problem
from markercl.minimal.result import Solution, SolverResult

__all__ = ["solve_system1", "system1"]


def solve_system1(
    d12: float, b1: ArrayLike, b2: ArrayLike, p1_3: ArrayLike, p2_4: ArrayLike, d34: float
) -> SolverResult:
    """All real solutions of System 1 from the paper's quantities.

    Args:
        d12: distance at the first step (metres, > 0).
        b1: (3,) unit bearing robot 1 -> robot 2 at the first step, frame {1}.
        b2: (3,) unit bearing robot 2 -> robot 1 at the first step, frame {2}.
        p1_3: (3,) ``{}^1p_3``, robot 1's position at the second step in frame {1}.
        p2_4: (3,) ``{}^2p_4``, robot 2's position at the second step in frame {2}.
        d34: distance at the second step.

    Returns:
        A :class:`SolverResult` with up to two :class:`Solution` s
        ``(R_12, t_12) = (C, p)``.
    """
    b1, b2 = np.asarray(b1, float), np.asarray(b2, float)
    p1_3, p2_4 = np.asarray(p1_3, float), np.asarray(p2_4, float)
    if not finite(d12, b1, b2, p1_3, p2_4, d34) or np.linalg.norm(b1) == 0 or np.linalg.norm(b2) == 0:
        return SolverResult(1, "invalid_input")
    p = d12 * b1  # Section IV-A: p = d12 b1
    v = 2.0 * (p - p1_3)  # eq. 2
    a = p @ p + p2_4 @ p2_4 + p1_3 @ p1_3 - 2.0 * p @ p1_3 - d34 * d34
    basis = mutual_basis(b1, b2)  # eqs. 9-13
    status, roots, details = solve_alpha_linear(basis, v, p2_4, a)  # eqs. 14-16
    details.update(basis.as_dict(), v=v, a=a)
    sols = tuple(Solution(rotation_family(basis, c, s), p.copy(), d12 > 0, (d12, d34)) for c, s in roots)
    if status == "ok" and basis.b2x_zero:
        status = "b2x_zero"
    return SolverResult(1, status, sols, details)


def system1(problem: Problem) -> SolverResult:
    """System 1 on a problem in base form (steps 0, 1 = ``{d, b1, b2}``, ``{d}``)."""
    check_base_form(problem, 1)
    m0, m1 = problem.measurements
    return solve_system1(m0.d, m0.b1, m0.b2, problem.p1_k[1], problem.p2_k[1], m1.d)
