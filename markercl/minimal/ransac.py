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
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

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

    def generate_models(self, sample: np.ndarray) -> Sequence[Any]:
        """The models (possibly several, possibly none) that a minimal sample of data indices fits."""
        ...

    def residuals(self, model: Any) -> np.ndarray:
        """``(num_data,)`` residual of every datum under ``model``, in units of its noise."""
        ...

    def refine(self, model: Any, inliers: np.ndarray) -> Any:
        """``model`` refined on the data flagged in ``inliers``, or ``None`` when they do not determine it."""
        ...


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
        """How many data are inliers of the best model."""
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
    problem: Problem,
    R_12: ArrayLike,
    t_12: ArrayLike,
    sigma_b: float,
    sigma_d: float,
    atoms: Sequence[tuple[int, str]] | None = None,
    jacobian: bool = True,
) -> tuple[np.ndarray, np.ndarray] | np.ndarray:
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
    problem: Problem,
    R_12: ArrayLike,
    t_12: ArrayLike,
    sigma_b: float,
    sigma_d: float,
    atoms: Sequence[tuple[int, str]] | None = None,
    max_iterations: int = 50,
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


def _realise(comb, kinds, rng=None):
    """Distinct measurement indices whose step sets contain the step sets of ``comb``, or None.

    Depth-first search over the steps (in random order when ``rng`` is given).
    """
    order = list(range(len(kinds)))
    used: list[int] = []

    def dfs(j):
        if j == len(comb):
            return True
        cand = [i for i in order if i not in used and comb[j] <= kinds[i]]
        if rng is not None:
            cand = [cand[k] for k in rng.permutation(len(cand))]
        for i in cand:
            used.append(i)
            if dfs(j + 1):
                return True
            used.pop()
        return False

    return list(used) if dfs(0) else None


class PoseEstimator:
    """:class:`Estimator` over the atoms of a problem; models from the minimal solvers.

    A sample is a minimal subset of the atoms that forms one of the allowed
    base systems (its step sets placed at distinct steps, either robot as
    robot 1, any order: the reduction handles the rest). With ``systems=None``
    the choice is automatic: the systems the data offer that are not solved
    by homotopy alone (closed forms 1, 2, 5-7, eigenproblems 8-10, templates
    11-13), else the homotopy's System 14; among those, the ones with the
    fewest atoms (an all-inlier sample is likelier), then the fewest
    solutions. Systems 3 and 4 never give an isolated pose and are never
    sampled. With explicit ``systems`` every one the data offer is sampled,
    uniformly.
    """

    def __init__(self, problem: Problem, sigma_b: float, sigma_d: float, systems: Collection[int] | None = None):
        from markercl.minimal import SOLVERS, base_system
        from markercl.minimal.taxonomy import swap_robots

        if not (sigma_b > 0 and sigma_d > 0):
            raise ValueError("sigma_b and sigma_d must be positive")
        self.problem = problem
        self.sigma_b, self.sigma_d = float(sigma_b), float(sigma_d)
        self.atoms = problem.atoms
        self.num_data = len(self.atoms)
        auto = systems is None
        allowed = [n for n in (sorted(SOLVERS) if auto else systems) if SOLVERS[n].max_solutions is not None]
        self._idx = {a: j for j, a in enumerate(self.atoms)}
        self._kinds = [m.kinds for m in problem.measurements]
        templates = []
        for n in allowed:
            comb = base_system(n).combination
            for c in {comb, swap_robots(comb)}:
                if _realise(c, self._kinds) is not None:
                    templates.append((n, c))
        if not templates:
            names = ", ".join(str(n) for n in allowed)
            raise GeometryError(
                f"{problem.source + ': ' if problem.source else ''}no minimal subset of these measurements forms "
                f"a solvable base system (allowed: {names}); Systems 3 and 4 only fix the pose up to a rotation"
            )
        size = {t: sum(len(s) for s in t[1]) for t in templates}
        if auto:
            closed = [t for t in templates if SOLVERS[t[0]].method != "homotopy"]
            pool = closed or templates
            best = min((size[t], SOLVERS[t[0]].max_solutions) for t in pool)
            templates = [t for t in pool if (size[t], SOLVERS[t[0]].max_solutions) == best]
        self.templates = tuple(templates)
        self.systems = tuple(sorted({n for n, _ in templates}))
        # the adaptive stop uses the largest sample drawn: conservative
        self.sample_size = max(size[t] for t in templates)
        _, self._steps, self._kinds_arr, vals = _atom_arrays(problem)
        self._is_d = self._kinds_arr == "d"
        self._dval = np.array([v if k == "d" else 0.0 for v, k in zip(vals, self._kinds_arr)])
        self._bval = np.array([np.zeros(3) if k == "d" else v for v, k in zip(vals, self._kinds_arr)])
        self._R1T = np.swapaxes(problem.R1_k[self._steps], 1, 2)
        self._R2T = np.swapaxes(problem.R2_k[self._steps], 1, 2)
        by_system: dict = {}
        for t in self.templates:
            by_system.setdefault(t[0], []).append(t)
        self._by_system = [by_system[n] for n in sorted(by_system)]

    def sample(self, rng: np.random.Generator) -> np.ndarray | None:
        """Indices of a random minimal sample (a system first, uniformly, then a placement of it)."""
        group = self._by_system[rng.integers(len(self._by_system))]
        _, comb = group[rng.integers(len(group))]
        steps = _realise(comb, self._kinds, rng)
        if steps is None:
            return None
        atoms = [(i, k) for i, ks in zip(steps, comb) for k in sorted(ks)]
        return np.array([self._idx[a] for a in atoms])

    def generate_models(self, sample: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """The feasible poses ``(R_12, t_12)`` of the minimal problem made of the sampled measurements."""
        from markercl.minimal.solve import solve_minimal

        sub = self.problem.select([self.atoms[j] for j in sample])
        res = solve_minimal(sub)
        return [(s.R_12, s.t_12) for s in res.feasible]

    def residuals(self, model: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Each measurement's error under ``model``: distance error / sigma_d, bearing angle / sigma_b."""
        R, t = model
        r = t + self.problem.p2_k[self._steps] @ R.T - self.problem.p1_k[self._steps]
        rho = np.linalg.norm(r, axis=1)
        n = r / rho[:, None]
        pred1 = np.einsum("nij,nj->ni", self._R1T, n)
        pred2 = -np.einsum("nij,nj->ni", self._R2T, n @ R)
        pred = np.where((self._kinds_arr == "b1")[:, None], pred1, pred2)
        cosang = np.einsum("ni,ni->n", pred, self._bval)
        sinang = np.linalg.norm(np.cross(pred, self._bval), axis=1)
        ang = np.arctan2(sinang, cosang)
        return np.where(self._is_d, np.abs(rho - self._dval) / self.sigma_d, ang / self.sigma_b)

    def refine(self, model: tuple[np.ndarray, np.ndarray], inliers: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``model`` refined on the inlier measurements (``None`` when they hold fewer than 6 constraints)."""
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
    systems: Sequence[int] | None = None,
    min_extra_constraints: int = 6,
) -> RobustResult:
    """Relative pose from any number of measurements: RANSAC over minimal subsets, then LS on inliers.

    Args:
        problem: any number of measurements (at least one minimal subset
            forming a solvable system).
        sigma_b: bearing noise scale (rad); residuals are divided by it.
        sigma_d: distance noise scale (m).
        rng: random generator (default: a fresh one).
        options: RANSAC settings; ``options.threshold`` is in noise units (default 3).
        systems: the base systems to sample (see :class:`PoseEstimator`);
            None chooses automatically.
        min_extra_constraints: the inliers must give at least ``6 +
            min_extra_constraints`` constraints (a distance 1, a bearing 2),
            else the status is ``"insufficient_support"``.

    Returns:
        A :class:`RobustResult`.

    Raises:
        GeometryError: when no minimal subset forms an allowed solvable system.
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
