"""System 2 ``{b1, b2; b3}``: closed form, two solutions (Section IV-B, C; eqs. 1, 3-21).

Zhou & Roumeliotis, Lemma 3. Mutual bearings at the first time step, robot
1's bearing at a second step. The loop {1} -> {2} -> {4} -> {3} -> {1} gives
(eq. 3)::

    d12 b1 + C 2p4 - d34 b3 - 1p3 = 0

Projected on ``v = b1 x b3`` it loses both distances (eq. 6),
``v^T C 2p4 - v^T 1p3 = 0``, which is eq. 8 with ``a = -v^T 1p3``: the
rotation comes from :func:`markercl.minimal.mutual.solve_alpha_linear`, then
``d12`` from eq. 5 and ``p = d12 b1``. ``d34`` follows from eq. 3 crossed with
``b1``; a solution is feasible when ``d12 > 0`` and ``d34 > 0``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from markercl.minimal._base import bearing1_initial, check_base_form, finite
from markercl.minimal.mutual import cross3, mutual_basis, rotation_family, solve_alpha_linear
from markercl.minimal.problem import Problem
from markercl.minimal.result import Solution, SolverResult

__all__ = ["solve_system2", "system2"]

_PARALLEL_TOL = 1e-12


def solve_system2(b1: ArrayLike, b2: ArrayLike, b3: ArrayLike, p1_3: ArrayLike, p2_4: ArrayLike) -> SolverResult:
    """All real solutions of System 2 from the paper's quantities.

    Args:
        b1: (3,) unit bearing robot 1 -> robot 2 at the first step, frame {1}.
        b2: (3,) unit bearing robot 2 -> robot 1 at the first step, frame {2}.
        b3: (3,) unit bearing robot 1 -> robot 2 at the second step, **in frame {1}**
            (``b3 := {}^1_3C {}^3b_4``).
        p1_3, p2_4: (3,) ``{}^1p_3`` and ``{}^2p_4``, the robots' positions at the second step.

    Returns:
        A :class:`SolverResult` with up to two solutions; ``Solution.distances = (d12, d34)``.
    """
    b1, b2, b3 = (np.asarray(x, float) for x in (b1, b2, b3))
    p1_3, p2_4 = np.asarray(p1_3, float), np.asarray(p2_4, float)
    if not finite(b1, b2, b3, p1_3, p2_4) or min(np.linalg.norm(b1), np.linalg.norm(b2), np.linalg.norm(b3)) == 0:
        return SolverResult(2, "invalid_input")
    v = cross3(b1, b3)  # eq. 6
    vv = float(v @ v)
    if not vv > _PARALLEL_TOL**2:
        return SolverResult(2, "bearings_parallel", (), {"v": v})
    a = -float(v @ p1_3)
    basis = mutual_basis(b1, b2)  # eqs. 9-13
    status, roots, details = solve_alpha_linear(basis, v, p2_4, a)  # eqs. 14-16
    details.update(basis.as_dict(), v=v, a=a)
    u = cross3(b3, b1)  # |b3 x| b1
    sols = []
    for c, s in roots:
        C = rotation_family(basis, c, s)
        w = p1_3 - C @ p2_4  # d12 b1 - d34 b3 = w   (eq. 3)
        d12 = float(u @ cross3(b3, w)) / vv  # eq. 5
        d34 = -float(v @ cross3(b1, w)) / vv  # eq. 3 crossed with b1
        sols.append(Solution(C, d12 * b1, d12 > 0 and d34 > 0, (d12, d34)))
    if status == "ok" and basis.b2x_zero:
        status = "b2x_zero"
    return SolverResult(2, status, tuple(sols), details)


def system2(problem: Problem) -> SolverResult:
    """System 2 on a problem in base form (steps 0, 1 = ``{b1, b2}``, ``{b1}``)."""
    check_base_form(problem, 2)
    m0, _ = problem.measurements
    return solve_system2(m0.b1, m0.b2, bearing1_initial(problem, 1), problem.p1_k[1], problem.p2_k[1])
