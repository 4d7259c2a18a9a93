"""Result types shared by the minimal solvers.

Convention (``docs/conventions.md``, Zhou-Roumeliotis paragraph): a solution
``(R_12, t_12)`` is robot 2's initial frame in robot 1's initial frame,
the paper's ``(C, p) = ({}^1_2 C, {}^1 p_2)``: ``X_1 = R_12 @ X_2 + t_12``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Solution", "SolverResult", "STATUSES"]

#: Every status a solver can report, with its meaning (docs/minimal.md repeats this table).
STATUSES = {
    "ok": "solutions found (possibly none feasible, see Solution.feasible)",
    "b2x_zero": "b_2x = 0 (b1 perpendicular to b2): eq. 12 leaves gamma free; gamma = 0 is used, "
    "which by eq. 21 loses no solution, so the solutions are still returned",
    "delta_negative": "Systems 1, 2: Delta^2 < 0 in eq. 15: the line of eq. 14 misses the unit circle, "
    "no real solution",
    "alpha_free": "Systems 1, 2: l1 = l2 = 0 in eq. 14: eq. 8 does not involve alpha "
    "(a continuum of solutions or none); nothing returned",
    "bearings_parallel": "System 2: b1 parallel to b3, eqs. 5-6 vanish; nothing returned",
    "no_real_root": "no real solution: every solution of the polynomial equations is complex "
    "(System 5: the quartic in d12 has no real root)",
    "incomplete": "homotopy: some paths failed along every route tried; the real solutions found are "
    "returned, others may be missing",
    "underdetermined": "Systems 3, 4: the measurements fix the pose only up to a rotation about a line "
    "(the Jacobian of the 6 equations has rank 5 for all data); no isolated solution",
    "rotation_free": "a free rotation: the equations do not involve one rotation angle "
    "(e.g. a robot did not move between two steps); nothing returned",
    "l_det_zero": "System 5: l11 l22 - l12 l21 = 0, eq. 26 cannot be formed; nothing returned",
    "invalid_input": "non-finite or zero-length input vectors",
}


@dataclass(frozen=True)
class Solution:
    """One real solution of a minimal problem.

    Attributes
    ----------
    R_12 : (3, 3) rotation, robot-2-initial vectors into robot-1-initial (the paper's C).
    t_12 : (3,) robot 2's initial position in robot 1's initial frame (the paper's p).
    feasible : the implied distances are all positive, i.e. the solution
        satisfies the measurement equations with the bearings pointing the
        measured way. A real root with a negative distance satisfies the
        paper's polynomial equations (the bearings as lines) but not the
        measurements; the paper counts it among the real solutions (Fig. 5).
    distances : the distances the solver computed on the way (e.g. ``d12``,
        ``d34`` for System 2), in the order of the system's time steps.
    """

    R_12: np.ndarray
    t_12: np.ndarray
    feasible: bool = True
    distances: tuple = ()


@dataclass(frozen=True)
class SolverResult:
    """What a minimal solver returns: every real solution, a status, intermediates.

    ``n_real`` counts the real solutions of the paper's equations (the
    quantity of Fig. 5), ``solutions`` holds them all, feasible or not;
    ``feasible`` the ones consistent with the measurements.
    ``details`` carries the intermediate products (basis ``E``, ``beta0``,
    the ``l`` coefficients, ``Delta^2``, the quartic, ...) for inspection.
    """

    system: int
    status: str
    solutions: tuple = ()
    details: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"unknown status {self.status!r}")

    @property
    def n_real(self) -> int:
        return len(self.solutions)

    @property
    def feasible(self) -> tuple:
        return tuple(s for s in self.solutions if s.feasible)

    @property
    def message(self) -> str:
        return STATUSES[self.status]
