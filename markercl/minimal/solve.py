"""Solve any minimal problem: reduce (Lemma 1), solve the base system, map back."""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from markercl.errors import NotSupportedError
from markercl.minimal import SOLVERS
from markercl.minimal.problem import Problem, load_problem
from markercl.minimal.reduce import Reduction, reduce_problem
from markercl.minimal.result import Solution, SolverResult

__all__ = ["MinimalResult", "solve_minimal", "solve_minimal_file"]


@dataclass(frozen=True)
class MinimalResult:
    """A minimal problem solved through its base system.

    ``solutions`` are all real solutions mapped back to the original
    problem's frames (``R_12``: robot-2-initial into robot-1-initial,
    ``t_12``: robot 2's initial position in robot 1's initial frame);
    ``base`` is the base solver's result (solutions in the base problem's
    frames), ``reduction`` the Lemma-1 transformation.
    """

    system: int
    reduction: Reduction
    base: SolverResult
    solutions: tuple

    @property
    def status(self) -> str:
        return self.base.status

    @property
    def feasible(self) -> tuple:
        """The solutions consistent with the measurements (positive distances)."""
        return tuple(s for s in self.solutions if s.feasible)

    def to_json_dict(self, all_real: bool = False) -> dict:
        """``{"system": N, "solutions": [{"p": [x, y, z], "R": [[...], [...], [...]]}, ...]}``.

        Only the feasible solutions unless ``all_real``.
        """
        sols = self.solutions if all_real else self.feasible
        return {"system": self.system, "solutions": [{"p": s.t_12.tolist(), "R": s.R_12.tolist()} for s in sols]}


def solve_minimal(problem: Problem) -> MinimalResult:
    """Solve a minimal problem of any of the 14 families.

    Raises ``NotMinimalError`` when the measurements do not give 6
    constraints, ``NotSupportedError`` when the base system has no solver
    (see :data:`markercl.minimal.SOLVERS`).
    """
    red = reduce_problem(problem)
    entry = SOLVERS.get(red.system.number)
    if entry is None:
        have = ", ".join(f"{n} {e.notation}" for n, e in sorted(SOLVERS.items()))
        raise NotSupportedError(
            f"{problem.source + ': ' if problem.source else ''}the measurements form System "
            f"{red.system.number} {red.system.notation} (Table I); solving System {red.system.number} "
            f"is not supported yet (solvers exist for Systems {have})"
        )
    base = entry.solve(red.base)
    sols = []
    for s in base.solutions:
        R, t = red.to_original(s.R_12, s.t_12)
        sols.append(Solution(R, np.asarray(t), s.feasible, s.distances))
    return MinimalResult(red.system.number, red, base, tuple(sols))


def solve_minimal_file(path: str | PathLike) -> MinimalResult:
    """:func:`solve_minimal` on a PROBLEM.json file (what ``markercl minimal`` runs)."""
    return solve_minimal(load_problem(path))
