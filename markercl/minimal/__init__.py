"""Zhou-Roumeliotis minimal problems: relative pose from ranges and bearings over time.

X. S. Zhou and S. I. Roumeliotis, "Determining the robot-to-robot 3D
relative pose using combinations of range and bearing measurements: 14
minimal problems and closed-form solutions to three of them". Runtime
dependencies: numpy only (refinement included, :func:`refine_pose` is our
own Levenberg-Marquardt).

* :mod:`.taxonomy` derives the 14 base systems (Fig. 2, Lemma 1, Table I);
* :mod:`.problem` holds a problem (ego-motion + measurements, PROBLEM.json);
* :mod:`.reduce` maps any minimal combination to its base system and back;
* :mod:`.system1`, :mod:`.system2`, :mod:`.system5` are the paper's closed
  forms, :mod:`.system6_7` ours for Systems 6 and 7;
* :mod:`.system3_4`: Systems 3 and 4 determine the pose only up to a
  rotation about a line (a :class:`PoseFamily`), never isolated poses;
* :mod:`.homotopy_solvers`: Systems 8-14 by parameter homotopy
  (:mod:`.homotopy`, :mod:`.formulation`) from start solutions computed once
  by monodromy (``scripts/zr_monodromy.py``) and shipped in ``data/``;
* :mod:`.ransac` does RANSAC over minimal subsets + least squares on inliers.

Conventions: ``docs/conventions.md`` (Zhou-Roumeliotis paragraph) and
``docs/minimal.md``. A solution ``(R_12, t_12)`` is robot 2's initial frame
in robot 1's initial frame (the paper's ``(C, p)``).

Solver registry (PoseLib style): :data:`SOLVERS` maps every base-system
number to a :class:`SolverEntry`; every entry's ``solve`` has the same call
shape, ``solve(problem_in_base_form) -> SolverResult``, and returns all real
solutions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from markercl.minimal.homotopy_solvers import system14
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
from markercl.minimal.result import STATUSES, PoseFamily, Solution, SolverResult
from markercl.minimal.system1 import solve_system1, system1
from markercl.minimal.system2 import solve_system2, system2
from markercl.minimal.system3_4 import system3, system4
from markercl.minimal.system5 import solve_system5, system5
from markercl.minimal.system6_7 import system6, system7
from markercl.minimal.system8_10 import system8, system9, system10
from markercl.minimal.system11_13 import system11, system12, system13
from markercl.minimal.taxonomy import BaseSystem, base_system, base_systems, classify, paper_notation


@dataclass(frozen=True)
class SolverEntry:
    """One row of the solver table.

    Attributes:
        system: base-system number (Table I).
        notation: Table I, paper notation.
        minimal_data: the measurements in words.
        max_solutions: number of complex solutions for generic data (the real
            ones are at most as many); None for Systems 3, 4 (a circle of poses).
        method: ``"closed form"``, ``"eigenproblem"`` (three quadrics, one
            small eigenvalue problem), ``"template"`` (an elimination template
            and an action matrix, generated offline) or ``"family"``; the
            eigenproblem and template solvers fall back to parameter homotopy
            (:mod:`markercl.minimal.homotopy_solvers`) when their check fails.
        reference: where the equations come from.
        solve: ``(Problem in base form) -> SolverResult``.
    """

    system: int
    notation: str
    minimal_data: str
    max_solutions: int | None
    method: str
    reference: str
    solve: Callable[[Problem], SolverResult]


_PAPER = "Zhou & Roumeliotis, 14 minimal problems"


def _entry(n: int, words: str, count: int | None, method: str, ref: str, fn) -> SolverEntry:
    return SolverEntry(n, base_system(n).notation, words, count, method, f"{_PAPER}, {ref}", fn)


#: The registered solvers, by base-system number: all 14.
SOLVERS: dict[int, SolverEntry] = {
    1: _entry(
        1,
        "mutual bearings + distance at one step, distance at another",
        2,
        "closed form",
        "Sec. IV-A, IV-C, eqs. 1-2, 7-21, Lemma 2",
        system1,
    ),
    2: _entry(
        2,
        "mutual bearings at one step, one robot's bearing at another",
        2,
        "closed form",
        "Sec. IV-B, IV-C, eqs. 1, 3-21, Lemma 3",
        system2,
    ),
    3: _entry(
        3,
        "robot 1's distance + bearing at two steps",
        None,
        "family",
        "Table I; rank-5 Jacobian (markercl.minimal.system3_4)",
        system3,
    ),
    4: _entry(
        4,
        "distance + robot 1's bearing at one step, distance + robot 2's bearing at another",
        None,
        "family",
        "Table I; rank-5 Jacobian (markercl.minimal.system3_4)",
        system4,
    ),
    5: _entry(
        5,
        "mutual bearings at one step, distances at two others",
        4,
        "closed form",
        "Sec. V, eqs. 22-29, Lemma 4",
        system5,
    ),
    6: _entry(
        6,
        "distance + robot 1's bearing, robot 1's bearing, distance",
        4,
        "closed form",
        "Table I; eqs. 2-3, 14-16 (markercl.minimal.system6_7)",
        system6,
    ),
    7: _entry(
        7,
        "distance + robot 1's bearing, robot 2's bearing, distance",
        4,
        "closed form",
        "Table I; eqs. 2-3, 14-16 (markercl.minimal.system6_7)",
        system7,
    ),
    8: _entry(
        8,
        "robot 1's bearing at three steps",
        8,
        "eigenproblem",
        "Table I; eq. 3 pattern: three congruence quadrics (markercl.minimal.system8_10)",
        system8,
    ),
    9: _entry(
        9,
        "robot 1's bearing at two steps, robot 2's at a third",
        8,
        "eigenproblem",
        "Table I; eqs. 3-4 pattern: three congruence quadrics (markercl.minimal.system8_10)",
        system9,
    ),
    10: _entry(
        10,
        "distance + robot 1's bearing, then distances at three steps",
        8,
        "eigenproblem",
        "Table I; eq. 2: three quadrics in the quaternion (markercl.minimal.system8_10)",
        system10,
    ),
    11: _entry(
        11,
        "robot 1's bearing at two steps, distances at two",
        16,
        "template",
        "Table I; eqs. 2-3 pattern (markercl.minimal.template)",
        system11,
    ),
    12: _entry(
        12,
        "robot 1's bearing, robot 2's bearing, distances at two steps",
        16,
        "template",
        "Table I; eqs. 2-3 pattern (markercl.minimal.template)",
        system12,
    ),
    13: _entry(
        13,
        "robot 1's bearing, distances at four steps",
        28,
        "template",
        "Table I; eq. 2 pattern (markercl.minimal.template)",
        system13,
    ),
    14: _entry(
        14,
        "distances at six steps (Stewart-Gough forward kinematics)",
        40,
        "homotopy",
        "Table I; [19], [21] (markercl.minimal.homotopy_solvers)",
        system14,
    ),
}


def solver_table() -> str:
    """The solver table as Markdown: every base system, its method and number of complex solutions."""
    rows = [
        "| System | measurements (Table I) | minimal data | complex solutions | method | reference |",
        "|---:|---|---|---:|---|---|",
    ]
    for s in base_systems():
        e = SOLVERS[s.number]
        count = "circle" if e.max_solutions is None else str(e.max_solutions)
        rows.append(f"| {s.number} | `{s.notation}` | {e.minimal_data} | {count} | {e.method} | {e.reference} |")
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
    "PoseFamily",
    "STATUSES",
    "solve_system1",
    "solve_system2",
    "solve_system5",
    "system1",
    "system2",
    "system3",
    "system4",
    "system5",
    "system6",
    "system7",
    "system8",
    "system9",
    "system10",
    "system11",
    "system12",
    "system13",
    "system14",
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
