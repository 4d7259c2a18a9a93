"""Result types shared by the minimal solvers.

Convention (``docs/conventions.md``, Zhou-Roumeliotis paragraph): a solution
``(R_12, t_12)`` is robot 2's initial frame in robot 1's initial frame,
the paper's ``(C, p) = ({}^1_2 C, {}^1 p_2)``: ``X_1 = R_12 @ X_2 + t_12``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from markercl.geometry import so3_log

__all__ = ["Solution", "SolverResult", "PoseFamily", "STATUSES"]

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

    Attributes:
        R_12: (3, 3) rotation, robot-2-initial vectors into robot-1-initial (the paper's C).
        t_12: (3,) robot 2's initial position in robot 1's initial frame (the paper's p).
        feasible: the implied distances are all positive, i.e. the solution
            satisfies the measurement equations with the bearings pointing the
            measured way. A real root with a negative distance satisfies the
            paper's polynomial equations (the bearings as lines) but not the
            measurements; the paper counts it among the real solutions (Fig. 5).
        distances: the distances the solver computed on the way (e.g. ``d12``,
            ``d34`` for System 2), in the order of the system's time steps.
    """

    R_12: np.ndarray
    t_12: np.ndarray
    feasible: bool = True
    distances: tuple = ()


@dataclass(frozen=True)
class PoseFamily:
    """A one-parameter family of poses: robot 2's frame turned about a line fixed in robot 1's frame.

    ``pose(theta) = (Rot(axis, theta) R0, point + Rot(axis, theta) (t0 - point))``:
    the rotation by ``theta`` about the line through ``point`` with direction
    ``axis`` (unit), both in robot 1's initial frame, applied to ``(R0, t0)``.
    What Systems 3 and 4 determine (:mod:`markercl.minimal.system3_4`).

    Attributes:
        R0: (3, 3) one member's rotation.
        t0: (3,) its translation.
        axis: (3,) unit direction of the line, frame {1}.
        point: (3,) a point of the line, frame {1}.
        inconsistency: for Systems 3, 4 the length mismatch ``|a| - |v|`` (metres)
            of the two vectors that ``C`` must map onto each other: 0 for
            noise-free data; with noise no pose satisfies the measurements
            exactly and the family fits all but this one.
    """

    R0: np.ndarray
    t0: np.ndarray
    axis: np.ndarray
    point: np.ndarray
    inconsistency: float = 0.0

    def pose(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """The member at angle ``theta`` (radians): ``(R_12 (3, 3), t_12 (3,))``."""
        n = self.axis
        K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
        R = np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)
        return R @ self.R0, self.point + R @ (self.t0 - self.point)

    def mapped(self, fn: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]) -> PoseFamily:
        """The family after a rigid change of frames ``fn(R, t) -> (R', t')`` (e.g. Lemma 1's mapping).

        The image of a family of rotations about a line is again one; its line
        is recovered from the images of two members (angles 0 and pi/2).
        """
        R0, t0 = fn(*self.pose(0.0))
        R1, t1 = fn(*self.pose(0.5 * math.pi))
        dR = R1 @ R0.T
        w = so3_log(dR)
        axis = w / np.linalg.norm(w)
        point = np.linalg.lstsq(np.eye(3) - dR, t1 - dR @ t0, rcond=None)[0]
        point = point - (point @ axis) * axis + (t0 @ axis) * axis  # the point nearest t0 along the line
        return PoseFamily(np.asarray(R0), np.asarray(t0), axis, point, self.inconsistency)

    def distance_to(self, R: np.ndarray, t: np.ndarray) -> tuple[float, float]:
        """``(rotation error (rad), position error (m))`` of the member nearest a pose ``(R, t)``.

        "Nearest" minimises ``|R(theta) - R|_F^2 + |t(theta) - t|^2``, which is
        ``const - (alpha + beta cos(theta) + gamma sin(theta))`` for a rotation
        about a line: three evaluations give ``beta, gamma``, the minimum is at
        ``theta = atan2(gamma, beta)``.
        """
        R, t = np.asarray(R, float), np.asarray(t, float)

        def f(theta):
            Rm, tm = self.pose(theta)
            return -(float(np.sum((Rm - R) ** 2)) + float(np.sum((tm - t) ** 2)))

        f0, f1, f2 = f(0.0), f(0.5 * math.pi), f(math.pi)
        alpha = 0.5 * (f0 + f2)
        theta = math.atan2(f1 - alpha, 0.5 * (f0 - f2))
        Rm, tm = self.pose(theta)
        fro = float(np.linalg.norm(Rm - R))
        return 2.0 * math.asin(min(1.0, fro / (2.0 * math.sqrt(2.0)))), float(np.linalg.norm(tm - t))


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
    family: PoseFamily | None = None

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"unknown status {self.status!r}")

    @property
    def n_real(self) -> int:
        """Number of real solutions returned."""
        return len(self.solutions)

    @property
    def feasible(self) -> tuple:
        """The solutions whose feasibility flag is set (positive distances, bearings in front)."""
        return tuple(s for s in self.solutions if s.feasible)

    @property
    def message(self) -> str:
        """The status in words."""
        return STATUSES[self.status]
