"""Lemma 1 as code: map any minimal combination to its base system and back.

Zhou & Roumeliotis, Lemma 1 and its proof (Section III; the proof is
garbled in the text, ``shared/papers/NOTES.md`` gives the reading used and
``tests/test_minimal_reduce.py`` checks it numerically).

Two operations turn a problem into an equivalent one:

1. **Swap the robots.** Robot 2 becomes robot 1: the pose lists change
   places and every ``b1`` becomes ``b2``. The transformed unknown is
   ``({}^2_1C, {}^2p_1)``, the inverse transform; the original solution is
   ``{}^1_2C = ({}^2_1C)^T``, ``{}^1p_2 = -{}^1_2C {}^2p_1``.
2. **Reorder the time steps.** Only the choice of the *first* step matters,
   because the unknown is the transform between the robots' poses at the
   first step. When step ``s`` becomes the first, both trajectories are
   re-expressed in the frames of step ``s`` (``T'_k = T_s^{-1} T_k``),
   bearings stay as they are (they are stored in the step frames), and the
   transformed unknown is ``T_{1_s 2_s} = T1_s^{-1} T_12 T2_s``. The original
   solution is ``T_12 = T1_s T_{1_s 2_s} T2_s^{-1}``; for s = the second step::

       {}^1_2C = {}^1_3C {}^3_4C ({}^2_4C)^T,
       {}^1p_2 = {}^1p_3 + {}^1_3C {}^3p_4 - {}^1_2C {}^2p_4.

A :class:`Reduction` records the swap and the step order, holds the problem
in base form (steps ``0..n-1`` carrying exactly the base system's
combination as Table I writes it) and maps solutions between the two.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from markercl.geometry import compose_poses, invert_pose
from markercl.minimal.problem import Measurement, NotMinimalError, Problem
from markercl.minimal.taxonomy import N_UNKNOWNS, WEIGHT, BaseSystem, classify, paper_notation, swap_robots

__all__ = ["Reduction", "transform_problem", "solution_from_transformed", "solution_to_transformed", "reduce_problem"]


def _swap_measurement(m: Measurement) -> Measurement:
    return Measurement(m.step, m.d, m.b2, m.b1)


def transform_problem(problem: Problem, swap: bool, order: Sequence[int]) -> Problem:
    """Apply Lemma 1: optionally swap the robots, then put the steps in ``order``.

    ``order`` lists the measured steps of ``problem`` (every one, once); step
    ``order[i]`` becomes step ``i`` of the result. Poses are re-expressed in
    the frames of step ``order[0]``; the result has ``len(order)`` steps.
    """
    order = tuple(int(s) for s in order)
    if sorted(order) != sorted(problem.steps):
        raise ValueError(f"order {order} must list the measured steps {problem.steps} once each")
    R1, p1, R2, p2 = problem.R1_k, problem.p1_k, problem.R2_k, problem.p2_k
    ms = {m.step: m for m in problem.measurements}
    if swap:
        R1, p1, R2, p2 = R2, p2, R1, p1
        ms = {s: _swap_measurement(m) for s, m in ms.items()}
    idx = np.array(order)
    s0 = order[0]

    def rebase(R, p):
        Ri, pi = invert_pose(R[s0], p[s0])
        Rn, pn = compose_poses(Ri, pi, R[idx], p[idx])
        Rn[0], pn[0] = np.eye(3), np.zeros(3)  # exact identity at the new first step
        return Rn, pn

    R1n, p1n = rebase(R1, p1)
    R2n, p2n = rebase(R2, p2)
    new = tuple(Measurement(i, ms[s].d, ms[s].b1, ms[s].b2) for i, s in enumerate(order))
    return Problem(R1n, p1n, R2n, p2n, new, problem.source)


def solution_from_transformed(
    problem: Problem, swap: bool, order: Sequence[int], R_t: ArrayLike, t_t: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Map a solution of ``transform_problem(problem, swap, order)`` back to ``problem``.

    ``(R_t, t_t)``: (3, 3), (3,). Returns the original ``(R_12, t_12)``.
    """
    R1, p1, R2, p2 = problem.R1_k, problem.p1_k, problem.R2_k, problem.p2_k
    if swap:
        R1, p1, R2, p2 = R2, p2, R1, p1
    s0 = int(order[0])
    # T' = T1_s0 T'' T2_s0^{-1}  (operation 2)
    R, t = compose_poses(R1[s0], p1[s0], R_t, t_t)
    R, t = compose_poses(R, t, *invert_pose(R2[s0], p2[s0]))
    if swap:  # T = T'^{-1}  (operation 1)
        R, t = invert_pose(R, t)
    return R, t


def solution_to_transformed(
    problem: Problem, swap: bool, order: Sequence[int], R_12: ArrayLike, t_12: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`solution_from_transformed` (used to check the mapping)."""
    R1, p1, R2, p2 = problem.R1_k, problem.p1_k, problem.R2_k, problem.p2_k
    R, t = np.asarray(R_12, float), np.asarray(t_12, float)
    if swap:
        R, t = invert_pose(R, t)
        R1, p1, R2, p2 = R2, p2, R1, p1
    s0 = int(order[0])
    R, t = compose_poses(*invert_pose(R1[s0], p1[s0]), R, t)
    return compose_poses(R, t, R2[s0], p2[s0])


@dataclass(frozen=True)
class Reduction:
    """A minimal problem, its base system and the Lemma-1 transformation between them.

    ``order[i]`` is the original step that became base step ``i``; ``swap``
    tells whether the robots were exchanged (applied first); ``how`` is
    ``"identical"``, ``"reorder"``, ``"swap"`` or ``"swap+reorder"``.
    """

    system: BaseSystem
    swap: bool
    order: tuple
    how: str
    original: Problem
    base: Problem

    def to_original(self, R_base: ArrayLike, t_base: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Map a base-system solution back to the original problem's ``(R_12, t_12)``."""
        return solution_from_transformed(self.original, self.swap, self.order, R_base, t_base)

    def to_base(self, R_12: ArrayLike, t_12: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Map an original-problem pose to the base problem's unknown."""
        return solution_to_transformed(self.original, self.swap, self.order, R_12, t_12)

    def describe(self) -> str:
        """One line, e.g. ``{b1; b3, b4} (steps [0, 4]) -> System 2 {b1, b2; b3}: steps in the order [4, 0]``."""
        s = (
            f"{paper_notation(self.original.combination)} (steps {list(self.original.steps)}) -> "
            f"System {self.system.number} {self.system.notation}"
        )
        ops = (["robots swapped"] if self.swap else []) + (
            [f"steps in the order {list(self.order)}"] if self.how.endswith("reorder") else []
        )
        return s + (": " + ", ".join(ops) if ops else "")


def _assign(combination, steps, target) -> tuple | None:
    """Steps in the order of ``target``'s step sets, earliest step first among equals."""
    pool = list(zip(steps, combination))
    order = []
    for want in target:
        for k, (s, have) in enumerate(pool):
            if have == want:
                order.append(s)
                del pool[k]
                break
        else:
            return None
    return tuple(order)


def _count_text(problem: Problem) -> str:
    nd = sum(1 for m in problem.measurements if m.d is not None)
    nb = sum((m.b1 is not None) + (m.b2 is not None) for m in problem.measurements)
    return f"{problem.n_constraints} constraints ({nd} distance(s) x {WEIGHT['d']} + {nb} bearing(s) x {WEIGHT['b1']})"


def reduce_problem(problem: Problem) -> Reduction:
    """Find the base system of a minimal problem and the Lemma-1 transformation to it.

    Raises :class:`NotMinimalError` (naming the problem's file and
    ``measurements``) when the measurements do not give exactly 6 constraints.
    Prefers no swap, then the identity order.
    """
    n = problem.n_constraints
    if n != N_UNKNOWNS:
        kind = "too few: under-determined" if n < N_UNKNOWNS else "too many: over-determined"
        hint = "" if n < N_UNKNOWNS else "; for more measurements use markercl.minimal.ransac.estimate_pose"
        raise NotMinimalError(
            problem.source,
            f"{_count_text(problem)}, {kind}; a minimal problem "
            f"needs exactly {N_UNKNOWNS} (a distance gives 1, a bearing 2){hint}",
            "measurements",
        )
    comb = problem.combination
    base = classify(comb)
    if base is None:  # cannot happen: every 6-constraint combination is in a class (tested)
        raise NotMinimalError(problem.source, f"{paper_notation(comb)} is in no base system", "measurements")
    for swap in (False, True):
        order = _assign(swap_robots(comb) if swap else comb, problem.steps, base.combination)
        if order is not None:
            break
    # only the step that becomes the first changes the unknown (Lemma 1's proof)
    reorder = order[0] != problem.steps[0] or order[0] != 0 or list(order) != sorted(order)
    how = ("swap" if swap else "") + ("+" if swap and reorder else "") + ("reorder" if reorder else "")
    how = how or "identical"
    transformed = transform_problem(problem, swap, order)
    return Reduction(base, swap, order, how, problem, transformed)
