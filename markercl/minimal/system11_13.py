"""Systems 11-13 by elimination templates, with the homotopy as fallback.

Systems 11 ``{b1; b3; d56; d78}``, 12 ``{b1; b4; d56; d78}`` and 13 ``{b1;
d34; d56; d78; d9,10}`` (Zhou & Roumeliotis, Table I; the paper leaves them
open) have 16, 16 and 28 complex solutions (``docs/minimal.md``: monodromy, a
Groebner basis and the templates' own count agree). Their
measurement equations (Section III: eq. 2 for a distance, eq. 3 and its
robot-2 form for a bearing) are solved by the action-matrix method of
:mod:`markercl.minimal.template`; when its check fails (a solution lost or
not converged, e.g. two solutions nearly coinciding), with a second rotation
of robot 2's frame too, the homotopy solver of
:mod:`markercl.minimal.homotopy_solvers` answers instead.
"""

from __future__ import annotations

import numpy as np

from markercl.minimal._base import check_base_form
from markercl.minimal.equations import base_data, finalize
from markercl.minimal.homotopy_solvers import REAL_TOL, solve_by_homotopy
from markercl.minimal.problem import Problem
from markercl.minimal.result import SolverResult
from markercl.minimal.template import solve_template, template_formulation

__all__ = ["solve_by_template", "system11", "system12", "system13", "TURNS"]


def _turn(seed: int) -> np.ndarray:
    G = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))[0]
    return G * np.array([1.0, 1.0, np.sign(np.linalg.det(G))])


#: fixed rotations of robot 2's frame tried in turn (reproducible results): the chart q = (1, x, y, z) cannot
#: represent rotations by 180 degrees and represents those near it poorly; a turned frame moves them elsewhere
TURNS = (_turn(11), _turn(14))


def solve_by_template(number: int, problem: Problem) -> SolverResult:
    """All real solutions of base System ``number`` (11-13) in base form.

    Args:
        number: 11, 12 or 13.
        problem: the problem in base form (:func:`markercl.minimal.reduce_problem`).

    Returns:
        A :class:`~markercl.minimal.result.SolverResult`; ``details`` holds
        ``method`` (``"template"``, or ``"homotopy"`` when the template's check
        failed for every turn), ``turns`` (turns tried), ``n_complex`` and the
        complex solutions ``x``. Statuses ``ok``, ``no_real_root``,
        ``rotation_free``, ``invalid_input``, or the homotopy's.
    """
    check_base_form(problem, number)
    data = base_data(problem)
    if not data.finite():
        return SolverResult(number, "invalid_input")
    L = data.scale
    if not np.abs(data.q).max() > 1e-9 * L:
        return SolverResult(number, "rotation_free", (), {"reason": "robot 2 did not move (all 2p_j = 0)"})
    f = template_formulation(number)
    for turn, G in enumerate(TURNS, start=1):
        inst = f.instance_data(
            u0=data.u[0],
            p=None,
            s=data.s / L,
            q=data.q @ G.T / L,
            d=data.d / L,
            u=data.u,
            w=data.w @ G.T,
        )
        P = f.parameters(inst)
        A = f.system.coefficients(P)[0].real
        X, info = solve_template(number, A)
        if not info["complete"]:  # a solution lost, not converged, or two merged
            continue
        X = X[~info["spurious"]]  # the chart's q^T q = 0: never a rotation
        C, p = f.pose(X, P.astype(complex))
        real = (np.abs(C.imag).max(axis=(1, 2)) <= REAL_TOL) & (
            np.abs(p.imag).max(axis=1) <= REAL_TOL * (1.0 + np.abs(p).max(axis=1))
        )
        sols = finalize(data, np.real(C[real]) @ G, np.real(p[real]) * L)
        details = {"method": "template", "turns": turn, "n_complex": len(X), "x": X}
        return SolverResult(number, "ok" if sols else "no_real_root", sols, details)
    res = solve_by_homotopy(number, problem)
    details = dict(res.details)
    details.update(method="homotopy", turns=len(TURNS))
    return SolverResult(number, res.status, res.solutions, details)


def system11(problem: Problem) -> SolverResult:
    """System 11 ``{b1; b3; d56; d78}`` in base form (16 complex solutions)."""
    return solve_by_template(11, problem)


def system12(problem: Problem) -> SolverResult:
    """System 12 ``{b1; b4; d56; d78}`` in base form (16 complex solutions)."""
    return solve_by_template(12, problem)


def system13(problem: Problem) -> SolverResult:
    """System 13 ``{b1; d34; d56; d78; d9,10}`` in base form (28 complex solutions)."""
    return solve_by_template(13, problem)
