"""Helpers shared by the solver adapters: check a base-form problem, read its data, load shipped arrays."""

from __future__ import annotations

from functools import cache
from importlib import resources

import numpy as np
from numpy.typing import ArrayLike

from markercl.minimal.problem import Problem, ProblemError
from markercl.minimal.taxonomy import base_system, paper_notation


def check_base_form(problem: Problem, system: int) -> None:
    """Raise unless ``problem`` is exactly base system ``system`` at steps 0, 1, ...

    Use :func:`markercl.minimal.reduce.reduce_problem` (or
    :func:`markercl.minimal.solve_minimal`) for any other minimal combination.
    """
    want = base_system(system).combination
    if problem.steps != tuple(range(len(want))) or problem.combination != want:
        raise ProblemError(
            problem.source,
            f"expected System {system} {paper_notation(want)} at steps "
            f"0..{len(want) - 1}, got {paper_notation(problem.combination)} at steps "
            f"{list(problem.steps)}; reduce it first (markercl.minimal.reduce_problem)",
            "measurements",
        )


def bearing1_initial(problem: Problem, i: int) -> np.ndarray:
    """Robot 1's bearing of measurement ``i`` in robot 1's initial frame: ``b_i := {}^1_iC {}^ib_j``."""
    m = problem.measurements[i]
    return problem.R1_k[m.step] @ m.b1


def bearing2_initial(problem: Problem, i: int) -> np.ndarray:
    """Robot 2's bearing of measurement ``i`` in robot 2's initial frame: ``b_j := {}^2_jC {}^jb_i``."""
    m = problem.measurements[i]
    return problem.R2_k[m.step] @ m.b2


def finite(*xs: ArrayLike) -> bool:
    """Whether every entry of every argument (scalars or arrays) is finite."""
    return bool(np.isfinite(np.concatenate([np.ravel(np.asarray(x, dtype=np.float64)) for x in xs])).all())


@cache
def shipped_arrays(name: str) -> dict[str, np.ndarray]:
    """The arrays of ``markercl/minimal/data/<name>`` (an ``.npz`` shipped with the package), by key,
    read once per process."""
    with resources.files("markercl.minimal").joinpath(f"data/{name}").open("rb") as fh:
        with np.load(fh) as z:
            return {k: z[k] for k in z.files}
