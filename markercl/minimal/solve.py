"""Solve any minimal problem: reduce (Lemma 1), solve the base system, map back."""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from markercl.minimal import SOLVERS
from markercl.minimal.problem import Problem, load_problem
from markercl.minimal.reduce import Reduction, reduce_problem
from markercl.minimal.result import PoseFamily, Solution, SolverResult

__all__ = ["MinimalResult", "solve_minimal", "solve_minimal_file"]


@dataclass(frozen=True)
class MinimalResult:
    """A minimal problem solved through its base system.

    Attributes:
        system: the base system (Table I number).
        reduction: the Lemma-1 transformation.
        base: the base solver's result (solutions in the base problem's frames).
        solutions: all real solutions mapped back to the original problem's
            frames (``R_12``: robot-2-initial into robot-1-initial, ``t_12``:
            robot 2's initial position in robot 1's initial frame).
        family: for Systems 3 and 4, the circle of poses the measurements
            determine, in the original frames; else None.
    """

    system: int
    reduction: Reduction
    base: SolverResult
    solutions: tuple
    family: PoseFamily | None = None

    @property
    def status(self) -> str:
        """The base solver's status."""
        return self.base.status

    @property
    def feasible(self) -> tuple:
        """The solutions consistent with the measurements (every bearing pointing the measured way)."""
        return tuple(s for s in self.solutions if s.feasible)

    def to_json_dict(self, all_real: bool = False) -> dict:
        """``{"system": N, "solutions": [{"p": [x, y, z], "R": [[...], [...], [...]]}, ...]}``.

        Only the feasible solutions unless ``all_real``. For Systems 3 and 4
        the key ``"family"`` is added: ``{"R0", "p0", "axis", "point",
        "inconsistency"}``, the poses ``(Rot(axis, theta) R0, point +
        Rot(axis, theta) (p0 - point))`` for every angle ``theta``.
        """
        sols = self.solutions if all_real else self.feasible
        out = {"system": self.system, "solutions": [{"p": s.t_12.tolist(), "R": s.R_12.tolist()} for s in sols]}
        if self.family is not None:
            f = self.family
            out["family"] = {
                "R0": f.R0.tolist(),
                "p0": f.t0.tolist(),
                "axis": f.axis.tolist(),
                "point": f.point.tolist(),
                "inconsistency": float(f.inconsistency),
            }
        return out


def solve_minimal(problem: Problem) -> MinimalResult:
    """Solve a minimal problem of any of the 14 families.

    Reduces it to its base system (Lemma 1), solves that, maps every
    solution back.

    Args:
        problem: a problem with exactly 6 constraints.

    Returns:
        A :class:`MinimalResult`.

    Raises:
        NotMinimalError: when the measurements do not give 6 constraints.
    """
    red = reduce_problem(problem)
    base = SOLVERS[red.system.number].solve(red.base)
    sols = []
    for s in base.solutions:
        R, t = red.to_original(s.R_12, s.t_12)
        sols.append(Solution(R, np.asarray(t), s.feasible, s.distances))
    family = None if base.family is None else base.family.mapped(red.to_original)
    return MinimalResult(red.system.number, red, base, tuple(sols), family)


def solve_minimal_file(path: str | PathLike) -> MinimalResult:
    """:func:`solve_minimal` on a PROBLEM.json file (what ``markercl minimal`` runs)."""
    return solve_minimal(load_problem(path))
