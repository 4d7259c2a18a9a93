"""RANSAC over minimal subsets, then least squares on the inliers (Section VI, last paragraph).

Zhou & Roumeliotis close Section VI with: "the solutions of the minimal
problems should be used in conjunction with RANSAC to perform outlier
rejection followed by nonlinear least squares so as to improve the
estimation accuracy using all available measurements".

Two layers, PoseLib style:

* :func:`ransac` is written once against a small estimator interface
  (:class:`Estimator`): ``num_data``, ``sample_size``,
  ``generate_models(sample)``, ``residuals(model)``, ``refine(model,
  inliers)`` and optionally ``sample(rng)``. It scores models with MSAC
  (truncated quadratic), stops adaptively, then refines the best model on
  its inliers and re-scores while that lowers the score.
* :class:`PoseEstimator` plugs the minimal solvers in: its data are the
  single measurements ("atoms": one distance or one bearing at one step) of
  a :class:`~markercl.minimal.problem.Problem` with any number of them; a
  sample is a random minimal subset that one of the registered systems
  solves (after reduction, so any step can be the anchor and either robot
  can play robot 1); refinement is :func:`refine_pose`.

Residuals are errors divided by the noise scale: ``angle / sigma_b`` for a
bearing, ``|d_pred - d| / sigma_d`` for a distance; ``threshold`` is in
those units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from markercl.errors import GeometryError
from markercl.geometry import skew, so3_exp
from markercl.minimal.problem import Problem

__all__ = [
    "Estimator",
    "RansacOptions",
    "RansacResult",
    "ransac",
    "PoseEstimator",
    "RefineResult",
    "residuals_and_jacobian",
    "refine_pose",
    "RobustResult",
    "estimate_pose",
]


# --------------------------------------------------------------------------- generic RANSAC


class Estimator(Protocol):
    """What :func:`ransac` needs from a problem.

    ``residuals`` returns ``(num_data,)`` non-negative residuals in threshold
    units. ``sample(rng)`` (optional) returns the indices of one minimal
    sample, or None when it cannot draw one; without it :func:`ransac` draws
    ``sample_size`` distinct indices uniformly.
    """

    num_data: int
    sample_size: int

    def generate_models(self, sample: np.ndarray) -> Sequence[Any]: ...

    def residuals(self, model) -> np.ndarray: ...

    def refine(self, model, inliers: np.ndarray): ...


@dataclass(frozen=True)
class RansacOptions:
    """RANSAC settings.

    ``threshold``: inlier residual bound; ``success_prob``: for the adaptive
    stop; ``refine_rounds``: refits on the inliers of the best model;
    ``lo_factor``: the first refit takes the data within ``lo_factor *
    threshold`` (LO-RANSAC's iterative least squares, Lebeda et al. 2012).
    """

    threshold: float = 3.0
    max_iterations: int = 10000
    min_iterations: int = 20
    success_prob: float = 0.9999
    refine_rounds: int = 5
    lo_factor: float = 3.0


@dataclass(frozen=True)
class RansacResult:
    """Best model, its inliers ``(num_data,) bool``, MSAC score and counters.

    ``status``: ``"ok"`` or ``"no_model"`` (no sample gave a model).
    """

    model: Any
    inliers: np.ndarray
    score: float
    iterations: int
    n_models: int
    status: str = "ok"

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))


def _msac(res: np.ndarray, t: float) -> float:
    return float(np.sum(np.minimum(res * res, t * t)))


def _needed(w: float, k: int, p: float) -> float:
    if w >= 1.0:
        return 0.0
    good = w**k
    if good <= 0.0:
        return math.inf
    return math.log(1.0 - p) / math.log1p(-good)


def ransac(estimator: Estimator, rng: np.random.Generator, options: RansacOptions = RansacOptions()) -> RansacResult:
    """Generic MSAC-scored RANSAC with adaptive stopping and final refinement."""
    t = options.threshold
    best, best_score, best_res = None, math.inf, None
    needed, it, n_models = math.inf, 0, 0
    sampler = getattr(estimator, "sample", None)
    while it < options.max_iterations and (it < options.min_iterations or it < needed):
        it += 1
        if sampler is not None:
            sample = sampler(rng)
            if sample is None:
                continue
        else:
            sample = rng.choice(estimator.num_data, estimator.sample_size, replace=False)
        for model in estimator.generate_models(np.asarray(sample)):
            n_models += 1
            res = np.asarray(estimator.residuals(model), dtype=np.float64)
            score = _msac(res, t)
            if score < best_score:
                best, best_score, best_res = model, score, res
                w = np.count_nonzero(res <= t) / estimator.num_data
                needed = _needed(w, estimator.sample_size, options.success_prob)
    if best is None:
        return RansacResult(None, np.zeros(estimator.num_data, bool), math.inf, it, n_models, "no_model")
    # local optimisation: refit on the inliers, first those within lo_factor * threshold (so that data
    # the minimal model predicts too poorly, e.g. bearings at short range, can join), then within the
    # threshold until the inlier set settles; a refit is kept only when it lowers the MSAC score
    stages = ([options.lo_factor * t] if options.lo_factor > 1 else []) + [t] * options.refine_rounds
    last = None
    for thr in stages:
        inliers = best_res <= thr
        if thr == t and last is not None and np.array_equal(inliers, last):
            break
        cand = estimator.refine(best, inliers)
        if cand is not None:
            res = np.asarray(estimator.residuals(cand), dtype=np.float64)
            score = _msac(res, t)
            if score < best_score:
                best, best_score, best_res = cand, score, res
            elif thr == t:
                break
        if thr == t:
            last = inliers
    return RansacResult(best, best_res <= t, best_score, it, n_models)


# --------------------------------------------------------------------------- measurement model + LS


def _atom_arrays(problem: Problem, atoms=None):
    atoms = problem.atoms if atoms is None else atoms
    steps = np.array([problem.measurements[i].step for i, _ in atoms], dtype=int)
    kinds = np.array([k for _, k in atoms])
    vals = [getattr(problem.measurements[i], k) for i, k in atoms]
    return atoms, steps, kinds, vals


def residuals_and_jacobian(
    problem: Problem, R_12, t_12, sigma_b: float, sigma_d: float, atoms=None, jacobian: bool = True
):
    """Whitened residuals of the measurement equations and their Jacobian.

    A distance gives one residual ``(|r_k| - d) / sigma_d``, a bearing three,
    ``(b_pred - b) / sigma_b`` (predicted minus measured unit vector, step
    frame), with ``r_k = t_12 + R_12 p2_k - p1_k`` (``markercl.minimal.problem``).
    The Jacobian is with respect to ``(omega, delta_t)`` for the update
    ``R_12 <- exp([omega]x) R_12``, ``t_12 <- t_12 + delta_t``. Shapes:
    ``(M,)`` and ``(M, 6)``.
    """
    R = np.asarray(R_12, float)
    t = np.asarray(t_12, float)
    atoms, steps, kinds, vals = _atom_arrays(problem, atoms)
    Rq = problem.p2_k[steps] @ R.T  # (N, 3)
    r = t + Rq - problem.p1_k[steps]
    rho = np.linalg.norm(r, axis=1)
    n = r / rho[:, None]
    res, jac = [], []
    I3 = np.eye(3)
    for a, kind in enumerate(kinds):
        s = steps[a]
        if kind == "d":
            res.append(np.array([(rho[a] - vals[a]) / sigma_d]))
            if jacobian:
                dr = np.hstack([-skew(Rq[a]), I3])  # dr/d(omega, t)
                jac.append((n[a] @ dr)[None, :] / sigma_d)
            continue
        P = (I3 - np.outer(n[a], n[a])) / rho[a]  # dn/dr
        if kind == "b1":
            A = problem.R1_k[s].T
            res.append((A @ n[a] - vals[a]) / sigma_b)
            if jacobian:
                jac.append(np.hstack([A @ P @ -skew(Rq[a]), A @ P]) / sigma_b)
        else:
            A = -(problem.R2_k[s].T @ R.T)
            res.append((A @ n[a] - vals[a]) / sigma_b)
            if jacobian:
                jw = A @ (skew(n[a]) + P @ -skew(Rq[a]))
                jac.append(np.hstack([jw, A @ P]) / sigma_b)
    res = np.concatenate(res) if res else np.zeros(0)
    if not jacobian:
        return res
    return res, (np.vstack(jac) if jac else np.zeros((0, 6)))


@dataclass(frozen=True)
class RefineResult:
    """Least-squares pose, final cost ``0.5 |res|^2``, iterations, status (``"converged"``/``"max_iterations"``)."""

    R_12: np.ndarray
    t_12: np.ndarray
    cost: float
    iterations: int
    status: str
    gradient_norm: float


def refine_pose(
    problem: Problem, R_12, t_12, sigma_b: float, sigma_d: float, atoms=None, max_iterations: int = 50
) -> RefineResult:
    """Levenberg-Marquardt on SO(3) x R^3 over the given atoms (default all).

    Minimises ``0.5 |residuals|^2`` of :func:`residuals_and_jacobian` with a
    multiplicative rotation update, so the Jacobian is exact at every
    iterate. Pure numpy.
    """
    R = np.asarray(R_12, float).copy()
    t = np.asarray(t_12, float).copy()
    res, J = residuals_and_jacobian(problem, R, t, sigma_b, sigma_d, atoms)
    cost = 0.5 * float(res @ res)
    lam, status, it = 1e-4, "max_iterations", 0
    for it in range(1, max_iterations + 1):  # noqa: B007  (the count is returned after the loop)
        g = J.T @ res
        H = J.T @ J
        if np.max(np.abs(g), initial=0.0) <= 1e-13 * max(1.0, cost):
            status = "converged"
            break
        accepted = False
        while lam <= 1e12:
            try:
                delta = np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-300), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            Rn, tn = so3_exp(delta[:3]) @ R, t + delta[3:]
            resn = residuals_and_jacobian(problem, Rn, tn, sigma_b, sigma_d, atoms, jacobian=False)
            costn = 0.5 * float(resn @ resn)
            if costn < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:  # no step lowers the cost: at the minimum to working precision
            status = "converged"
            break
        decrease = cost - costn
        R, t, cost = Rn, tn, costn
        res, J = residuals_and_jacobian(problem, R, t, sigma_b, sigma_d, atoms)
        lam = max(lam / 10.0, 1e-12)
        if np.linalg.norm(delta) <= 1e-14 * (1.0 + np.linalg.norm(t)) or decrease <= 1e-15 * cost:
            status = "converged"
            break
    g = J.T @ res
    return RefineResult(R, t, cost, it, status, float(np.linalg.norm(g)))


# --------------------------------------------------------------------------- the pose estimator


class PoseEstimator:
    """:class:`Estimator` over the atoms of a problem, models from Systems 1, 2 and 5.

    Every registered system needs one step where both robots measure the
    bearing (the *anchor*); a sample takes an anchor's two bearings and
    then, chosen at random among what the data offer: one more bearing at
    another step (System 2), the anchor's distance and one more distance
    (System 1), or two more distances (System 5).
    """

    sample_size = 4  # the largest minimal sample (Systems 1 and 5): the adaptive stop stays conservative

    def __init__(self, problem: Problem, sigma_b: float, sigma_d: float, systems=(1, 2, 5)):
        if not (sigma_b > 0 and sigma_d > 0):
            raise ValueError("sigma_b and sigma_d must be positive")
        self.problem = problem
        self.sigma_b, self.sigma_d = float(sigma_b), float(sigma_d)
        self.atoms = problem.atoms
        self.num_data = len(self.atoms)
        self.systems = tuple(systems)
        idx = {a: j for j, a in enumerate(self.atoms)}
        self._idx = idx
        ms = problem.measurements
        self._anchors = [i for i, m in enumerate(ms) if m.b1 is not None and m.b2 is not None]
        self._d = [i for i, m in enumerate(ms) if m.d is not None]
        self._b = [(i, k) for i, m in enumerate(ms) for k in ("b1", "b2") if getattr(m, k) is not None]
        if not self._anchors:
            raise GeometryError(
                f"{problem.source + ': ' if problem.source else ''}no step has both bearings "
                f"(b1 and b2); Systems 1, 2 and 5 all need one"
            )
        _, self._steps, self._kinds, vals = _atom_arrays(problem)
        self._is_d = self._kinds == "d"
        self._dval = np.array([v if k == "d" else 0.0 for v, k in zip(vals, self._kinds)])
        self._bval = np.array([np.zeros(3) if k == "d" else v for v, k in zip(vals, self._kinds)])
        self._R1T = np.swapaxes(problem.R1_k[self._steps], 1, 2)
        self._R2T = np.swapaxes(problem.R2_k[self._steps], 1, 2)

    def sample(self, rng: np.random.Generator):
        a = self._anchors[rng.integers(len(self._anchors))]
        others_b = [x for x in self._b if x[0] != a]
        others_d = [i for i in self._d if i != a]
        options = []
        if 2 in self.systems and others_b:
            options.append(2)
        if 1 in self.systems and self.problem.measurements[a].d is not None and others_d:
            options.append(1)
        if 5 in self.systems and len(others_d) >= 2:
            options.append(5)
        if not options:
            return None
        system = options[rng.integers(len(options))]
        atoms = [(a, "b1"), (a, "b2")]
        if system == 2:
            atoms.append(others_b[rng.integers(len(others_b))])
        elif system == 1:
            atoms += [(a, "d"), (others_d[rng.integers(len(others_d))], "d")]
        else:
            atoms += [(i, "d") for i in rng.choice(others_d, 2, replace=False)]
        return np.array([self._idx[x] for x in atoms])

    def generate_models(self, sample):
        from markercl.minimal.solve import solve_minimal

        sub = self.problem.select([self.atoms[j] for j in sample])
        res = solve_minimal(sub)
        return [(s.R_12, s.t_12) for s in res.feasible]

    def residuals(self, model) -> np.ndarray:
        R, t = model
        r = t + self.problem.p2_k[self._steps] @ R.T - self.problem.p1_k[self._steps]
        rho = np.linalg.norm(r, axis=1)
        n = r / rho[:, None]
        pred1 = np.einsum("nij,nj->ni", self._R1T, n)
        pred2 = -np.einsum("nij,nj->ni", self._R2T, n @ R)
        pred = np.where((self._kinds == "b1")[:, None], pred1, pred2)
        cosang = np.einsum("ni,ni->n", pred, self._bval)
        sinang = np.linalg.norm(np.cross(pred, self._bval), axis=1)
        ang = np.arctan2(sinang, cosang)
        return np.where(self._is_d, np.abs(rho - self._dval) / self.sigma_d, ang / self.sigma_b)

    def refine(self, model, inliers):
        atoms = [a for a, keep in zip(self.atoms, inliers) if keep]
        if sum(1 if k == "d" else 2 for _, k in atoms) < 6:
            return None
        out = refine_pose(self.problem, model[0], model[1], self.sigma_b, self.sigma_d, atoms)
        return (out.R_12, out.t_12)


@dataclass(frozen=True)
class RobustResult:
    """RANSAC + least squares on a problem with many measurements.

    ``inliers`` is ``(n_atoms,) bool`` over ``atoms`` (``problem.atoms``);
    ``ransac`` the raw RANSAC result; ``refined`` the final least-squares fit
    on the inliers. ``status``: ``"ok"``, ``"no_model"`` (no sample gave a
    model) or ``"insufficient_support"`` (the best model's inliers give fewer
    than ``6 + min_extra_constraints`` constraints: a minimal sample always
    fits itself, so such a model is not confirmed by the data; the pose is
    then None, the model is still in ``ransac.model``).
    """

    R_12: np.ndarray | None
    t_12: np.ndarray | None
    inliers: np.ndarray
    atoms: tuple
    ransac: RansacResult
    refined: RefineResult | None = field(default=None)
    status: str = "ok"


def estimate_pose(
    problem: Problem,
    sigma_b: float,
    sigma_d: float,
    rng: np.random.Generator | None = None,
    options: RansacOptions = RansacOptions(),
    systems=(1, 2, 5),
    min_extra_constraints: int = 6,
) -> RobustResult:
    """Relative pose from any number of measurements: RANSAC over minimal subsets, then LS on inliers.

    ``sigma_b`` (rad) and ``sigma_d`` (m) scale the residuals; ``options.threshold``
    is in those units (default 3). The inliers must give at least
    ``6 + min_extra_constraints`` constraints (a distance 1, a bearing 2),
    else the status is ``"insufficient_support"``.
    """
    rng = np.random.default_rng() if rng is None else rng
    est = PoseEstimator(problem, sigma_b, sigma_d, systems)
    out = ransac(est, rng, options)
    if out.model is None:
        return RobustResult(None, None, out.inliers, est.atoms, out, None, "no_model")
    atoms = [a for a, keep in zip(est.atoms, out.inliers) if keep]
    support = sum(1 if k == "d" else 2 for _, k in atoms)
    if support < 6 + min_extra_constraints:
        return RobustResult(None, None, out.inliers, est.atoms, out, None, "insufficient_support")
    ref = refine_pose(problem, out.model[0], out.model[1], sigma_b, sigma_d, atoms)
    return RobustResult(ref.R_12, ref.t_12, out.inliers, est.atoms, out, ref)
