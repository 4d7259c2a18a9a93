"""Zhou-Roumeliotis minimal problems: relative pose from ranges and bearings over time.

X. S. Zhou and S. I. Roumeliotis, "Determining the robot-to-robot 3D
relative pose using combinations of range and bearing measurements: 14
minimal problems and closed-form solutions to three of them". Pure numpy
(scipy only inside :func:`markercl.minimal.ransac.refine_pose`).

* :mod:`.taxonomy` derives the 14 base systems (Fig. 2, Lemma 1, Table I);
* :mod:`.problem` holds a problem (ego-motion + measurements, PROBLEM.json);
* :mod:`.reduce` maps any minimal combination to its base system and back;
* :mod:`.system1`, :mod:`.system2`, :mod:`.system5` are the closed forms;
* :mod:`.ransac` does RANSAC over minimal subsets + least squares on inliers.

Conventions: ``docs/conventions.md`` (Zhou-Roumeliotis paragraph) and
``docs/minimal.md``. A solution ``(R_12, t_12)`` is robot 2's initial frame
in robot 1's initial frame (the paper's ``(C, p)``).

Solver registry (PoseLib style): :data:`SOLVERS` maps a base-system number to
a :class:`SolverEntry`; every entry's ``solve`` has the same call shape,
``solve(problem_in_base_form) -> SolverResult``, and returns all real
solutions. Base systems without an entry raise ``NotSupportedError``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from markercl.minimal.problem import (
    Measurement,
    NotMinimalError,
    Problem,
    ProblemError,
    load_problem,
    make_problem,
    measurement_errors,
    predict,
    problem_from_dict,
    problem_to_dict,
    save_problem,
)
from markercl.minimal.reduce import Reduction, reduce_problem, transform_problem
from markercl.minimal.result import STATUSES, Solution, SolverResult
from markercl.minimal.system1 import solve_system1, system1
from markercl.minimal.system2 import solve_system2, system2
from markercl.minimal.system5 import solve_system5, system5
from markercl.minimal.taxonomy import BaseSystem, base_system, base_systems, classify, paper_notation


@dataclass(frozen=True)
class SolverEntry:
    """One row of the solver table."""

    system: int
    notation: str  # Table I, paper notation
    minimal_data: str  # in words
    max_solutions: int
    reference: str
    solve: Callable  # (Problem in base form) -> SolverResult


_PAPER = "Zhou & Roumeliotis, 14 minimal problems"

#: The registered closed-form solvers, by base-system number.
SOLVERS: dict[int, SolverEntry] = {
    1: SolverEntry(
        1,
        base_system(1).notation,
        "mutual bearings + distance at one step, distance at another",
        2,
        f"{_PAPER}, Sec. IV-A, IV-C, eqs. 1-2, 7-21, Lemma 2",
        system1,
    ),
    2: SolverEntry(
        2,
        base_system(2).notation,
        "mutual bearings at one step, one robot's bearing at another",
        2,
        f"{_PAPER}, Sec. IV-B, IV-C, eqs. 1, 3-21, Lemma 3",
        system2,
    ),
    5: SolverEntry(
        5,
        base_system(5).notation,
        "mutual bearings at one step, distances at two others",
        4,
        f"{_PAPER}, Sec. V, eqs. 22-29, Lemma 4",
        system5,
    ),
}


def solver_table() -> str:
    """The solver table as Markdown: every base system, with or without a solver."""
    rows = [
        "| System | measurements (Table I) | minimal data | max. solutions | reference |",
        "|---:|---|---|---:|---|",
    ]
    for s in base_systems():
        e = SOLVERS.get(s.number)
        if e is None:
            rows.append(f"| {s.number} | `{s.notation}` | - | - | not supported yet |")
        else:
            rows.append(f"| {s.number} | `{s.notation}` | {e.minimal_data} | {e.max_solutions} | {e.reference} |")
    return "\n".join(rows)


from markercl.minimal.ransac import RansacOptions, RansacResult, RobustResult, estimate_pose, ransac, refine_pose  # noqa: E402
from markercl.minimal.solve import MinimalResult, solve_minimal, solve_minimal_file  # noqa: E402

__all__ = [
    "SOLVERS",
    "SolverEntry",
    "solver_table",
    "Problem",
    "Measurement",
    "ProblemError",
    "NotMinimalError",
    "load_problem",
    "save_problem",
    "make_problem",
    "problem_from_dict",
    "problem_to_dict",
    "predict",
    "measurement_errors",
    "BaseSystem",
    "base_systems",
    "base_system",
    "classify",
    "paper_notation",
    "Reduction",
    "reduce_problem",
    "transform_problem",
    "Solution",
    "SolverResult",
    "STATUSES",
    "solve_system1",
    "solve_system2",
    "solve_system5",
    "system1",
    "system2",
    "system5",
    "MinimalResult",
    "solve_minimal",
    "solve_minimal_file",
    "ransac",
    "RansacOptions",
    "RansacResult",
    "estimate_pose",
    "refine_pose",
    "RobustResult",
]
