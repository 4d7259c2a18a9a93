"""Random instances of the Zhou-Roumeliotis problem (the simulation of Section VI).

The robots start 1-2 m apart and move 3-6 m between measurement steps, with
random orientations at every step and a random initial relative orientation.
Bearing noise is uniform in a cone of half-angle ``sigma_b`` around the true
bearing (uniform over the cone's solid angle); distance noise is Gaussian
with standard deviation ``sigma_d`` (the paper uses ``sigma_d = 10 sigma_b``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from markercl.geometry import matrix_from_quat_xyzw
from markercl.minimal.problem import Measurement, Problem

__all__ = [
    "Scenario",
    "random_rotation",
    "random_unit",
    "random_scenario",
    "perturb_in_cone",
    "measure",
    "measure_combination",
    "pose_error",
    "closest_solution",
    "with_outliers",
    "predicted_covariance",
]


@dataclass(frozen=True)
class Scenario:
    """Ground truth: both trajectories (each in its own initial frame) and ``(R_12, t_12)``.

    Shapes: ``R1_k (K, 3, 3)``, ``p1_k (K, 3)``, ``R2_k``, ``p2_k`` likewise;
    ``R_12 (3, 3)``, ``t_12 (3,)``.
    """

    R1_k: np.ndarray
    p1_k: np.ndarray
    R2_k: np.ndarray
    p2_k: np.ndarray
    R_12: np.ndarray
    t_12: np.ndarray

    @property
    def n_steps(self) -> int:
        """Number of time steps."""
        return len(self.R1_k)


def random_unit(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Uniform unit vectors, ``(3,)`` or ``(n, 3)``."""
    v = rng.standard_normal(3 if n is None else (n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_rotation(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Uniform (Haar) random rotations, ``(3, 3)`` or ``(n, 3, 3)``."""
    q = rng.standard_normal(4 if n is None else (n, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return matrix_from_quat_xyzw(q)


def random_scenario(
    rng: np.random.Generator,
    n_steps: int,
    start_distance: tuple[float, float] = (1.0, 2.0),
    step_length: tuple[float, float] = (3.0, 6.0),
) -> Scenario:
    """Random trajectories of ``n_steps`` steps (step 0 = the initial frames)."""

    def trajectory():
        R = np.empty((n_steps, 3, 3))
        p = np.zeros((n_steps, 3))
        R[0] = np.eye(3)
        if n_steps > 1:
            R[1:] = random_rotation(rng, n_steps - 1)
            steps = random_unit(rng, n_steps - 1) * rng.uniform(*step_length, size=(n_steps - 1, 1))
            p[1:] = np.cumsum(steps, axis=0)
        return R, p

    R1, p1 = trajectory()
    R2, p2 = trajectory()
    R_12 = random_rotation(rng)
    t_12 = random_unit(rng) * rng.uniform(*start_distance)
    return Scenario(R1, p1, R2, p2, R_12, t_12)


def perturb_in_cone(rng: np.random.Generator, b: ArrayLike, sigma: float) -> np.ndarray:
    """A unit vector uniform over the cone of half-angle ``sigma`` (rad) around unit ``b`` (3,)."""
    b = np.asarray(b, float)
    if sigma <= 0:
        return b.copy()
    cos_t = rng.uniform(np.cos(sigma), 1.0)  # uniform over the solid angle of the cap
    sin_t = np.sqrt(max(0.0, 1.0 - cos_t * cos_t))
    phi = rng.uniform(0.0, 2.0 * np.pi)
    helper = np.array([1.0, 0.0, 0.0]) if abs(b[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(b, helper)
    u /= np.linalg.norm(u)
    w = np.cross(b, u)
    out = cos_t * b + sin_t * (np.cos(phi) * u + np.sin(phi) * w)
    return out / np.linalg.norm(out)


def measure(
    sc: Scenario, pattern: dict, rng: np.random.Generator | None = None, sigma_b: float = 0.0, sigma_d: float = 0.0
) -> Problem:
    """The problem whose measurements are ``pattern = {step: kinds}`` (kinds from "d", "b1", "b2").

    Noise-free unless ``sigma_b`` / ``sigma_d`` are given (then ``rng`` is needed).
    Distances stay positive (a Gaussian draw below 1 mm is clipped there).
    """
    ms = []
    for step in sorted(pattern):
        kinds = set(pattern[step])
        r = sc.t_12 + sc.R_12 @ sc.p2_k[step] - sc.p1_k[step]
        dist = float(np.linalg.norm(r))
        u = r / dist
        kw = {}
        if "d" in kinds:
            kw["d"] = max(1e-3, dist + (rng.normal(0.0, sigma_d) if sigma_d > 0 else 0.0))
        if "b1" in kinds:
            b = sc.R1_k[step].T @ u
            kw["b1"] = perturb_in_cone(rng, b, sigma_b) if sigma_b > 0 else b
        if "b2" in kinds:
            b = -(sc.R2_k[step].T @ (sc.R_12.T @ u))
            kw["b2"] = perturb_in_cone(rng, b, sigma_b) if sigma_b > 0 else b
        ms.append(Measurement(step, **kw))
    return Problem(sc.R1_k, sc.p1_k, sc.R2_k, sc.p2_k, tuple(ms))


def measure_combination(
    sc: Scenario, combination: Sequence[frozenset], steps: Sequence[int] | None = None, **kw: Any
) -> Problem:
    """:func:`measure` for a combination (tuple of step sets) placed at ``steps`` (default 0, 1, ...)."""
    steps = range(len(combination)) if steps is None else steps
    return measure(sc, dict(zip(steps, combination)), **kw)


def pose_error(R_12: ArrayLike, t_12: ArrayLike, sc: Scenario) -> tuple[float, float]:
    """``(rotation error (rad), position error (m))`` of a pose against the truth.

    The rotation error is the angle of ``R_true R_est^T``, i.e. ``|delta theta|`` of
    the paper's eqs. 30-31 (exact rather than small-angle).
    """
    # |R_a - R_b|_F = 2 sqrt(2) sin(theta / 2): exact, and accurate for tiny angles
    f = float(np.linalg.norm(np.asarray(R_12) - sc.R_12))
    theta = 2.0 * math.asin(min(1.0, f / (2.0 * math.sqrt(2.0))))
    return theta, float(np.linalg.norm(np.asarray(t_12) - sc.t_12))


def closest_solution(solutions: Iterable[Any], sc: Scenario) -> tuple[Any, tuple[float, float] | None]:
    """The solution closest to the truth (footnote 6 of the paper), or None; ``-> (solution, (rot, pos))``.

    "Closest" is the larger of the rotation error (rad) and position error (m).
    """
    best, best_err = None, None
    for s in solutions:
        e = pose_error(s.R_12, s.t_12, sc)
        if best is None or max(e) < max(best_err):
            best, best_err = s, e
    return best, best_err


def with_outliers(rng: np.random.Generator, problem: Problem, fraction: float) -> tuple[Problem, np.ndarray]:
    """Replace a random ``fraction`` of the single measurements by outliers.

    An outlier distance is uniform in [0.5, 30] m, an outlier bearing a
    uniform random unit vector. Returns ``(problem, mask)`` with ``mask``
    ``(n_atoms,) bool`` over ``problem.atoms``, True for the outliers.
    """
    atoms = problem.atoms
    bad = rng.random(len(atoms)) < fraction
    ms = [dict(step=m.step, d=m.d, b1=m.b1, b2=m.b2) for m in problem.measurements]
    for (i, k), is_bad in zip(atoms, bad):
        if is_bad:
            ms[i][k] = float(rng.uniform(0.5, 30.0)) if k == "d" else random_unit(rng)
    out = Problem(
        problem.R1_k, problem.p1_k, problem.R2_k, problem.p2_k, tuple(Measurement(**m) for m in ms), problem.source
    )
    return out, bad


def predicted_covariance(
    problem: Problem,
    R_12: ArrayLike,
    t_12: ArrayLike,
    sigma_b: float,
    sigma_d: float,
    atoms: Sequence[tuple[int, str]],
) -> np.ndarray:
    """Covariance ``(6, 6)`` of the least-squares pose under this module's noise model.

    First-order (sandwich) propagation through :func:`markercl.minimal.ransac.refine_pose`'s
    whitened residuals: a bearing uniform in a cone of half-angle ``sigma_b``
    has, whitened, variance 1/4 in each tangent direction (uniform on a disc of
    radius 1), a Gaussian distance variance 1. Order ``(omega, t)``, with the
    rotation error ``omega = log(R_est R_true^T)``.
    """
    from markercl.minimal.ransac import residuals_and_jacobian

    r, J = residuals_and_jacobian(problem, R_12, t_12, sigma_b, sigma_d, atoms)
    S = np.zeros((len(r), len(r)))
    o = 0
    for i, k in atoms:
        if k == "d":
            S[o, o] = 1.0
            o += 1
        else:
            b = getattr(problem.measurements[i], k)
            S[o : o + 3, o : o + 3] = 0.25 * (np.eye(3) - np.outer(b, b))
            o += 3
    Hinv = np.linalg.inv(J.T @ J)
    return Hinv @ J.T @ S @ J @ Hinv
