"""RANSAC (generic, with mock estimators) and RANSAC + least squares on noisy relative-pose data with outliers."""

import math

import numpy as np
import pytest

from markercl.errors import GeometryError
from markercl.geometry import so3_exp, so3_log
from markercl.minimal.problem import Measurement, Problem
from markercl.minimal.ransac import (
    PoseEstimator,
    RansacOptions,
    estimate_pose,
    ransac,
    refine_pose,
    residuals_and_jacobian,
)
from markercl.minimal.simulate import (
    measure,
    pose_error,
    predicted_covariance,
    random_scenario,
    random_unit,
    with_outliers,
)
from tests.tolerances import JACOBIAN_REL, POSE_EXACT_M, POSE_EXACT_RAD

# --------------------------------------------------------------------------- generic RANSAC, mock estimators


class LineEstimator:
    """2D line fitting: model (n, c) with n.x = c, |n| = 1."""

    sample_size = 2

    def __init__(self, pts, sigma):
        self.pts, self.sigma = pts, sigma
        self.num_data = len(pts)
        self.calls = 0

    def generate_models(self, sample):
        self.calls += 1
        a, b = self.pts[sample]
        d = b - a
        if np.linalg.norm(d) == 0:
            return []
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        return [(n, n @ a)]

    def residuals(self, model):
        n, c = model
        return np.abs(self.pts @ n - c) / self.sigma

    def refine(self, model, inliers):
        p = self.pts[inliers]
        m = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - m)
        n = vt[-1]
        return (n, n @ m)


def _line_data(rng, n_in=70, n_out=30, sigma=0.01):
    x = rng.uniform(-5, 5, n_in)
    inl = np.column_stack([x, 2 * x + 1]) + rng.normal(0, sigma, (n_in, 2))
    out = rng.uniform(-10, 10, (n_out, 2))
    pts = np.vstack([inl, out])
    truth = np.zeros(len(pts), bool)
    truth[:n_in] = True
    return pts, truth


def test_ransac_with_a_mock_line_estimator_finds_the_inliers():
    rng = np.random.default_rng(0)
    pts, truth = _line_data(rng)
    est = LineEstimator(pts, 0.01)
    out = ransac(est, rng, RansacOptions(threshold=4.0))
    assert out.status == "ok"
    n, c = out.model
    n_true = np.array([-2.0, 1.0]) / math.sqrt(5)
    assert abs(abs(n @ n_true) - 1) < 1e-5 and abs(abs(c) - 1 / math.sqrt(5)) < 1e-2
    # every true inlier is found; an outlier only when it happens to lie on the line
    on_line = np.abs(pts @ n_true - 1 / math.sqrt(5)) / 0.01 <= 4.0
    assert np.all(out.inliers[truth])
    assert np.array_equal(out.inliers, truth | on_line)


def test_ransac_stops_adaptively():
    rng = np.random.default_rng(1)
    pts, _ = _line_data(rng, n_in=50, n_out=0)
    est = LineEstimator(pts, 0.01)
    out = ransac(est, rng, RansacOptions(threshold=5.0, min_iterations=7))
    assert out.iterations == 7 and est.calls == 7  # all inliers: the minimum is enough
    pts, _ = _line_data(rng, n_in=30, n_out=70)
    est = LineEstimator(pts, 0.01)
    out = ransac(est, rng, RansacOptions(threshold=4.0, min_iterations=1, success_prob=0.99))
    w = 0.3
    expected = math.log(1 - 0.99) / math.log(1 - w**2)  # ~ 49
    assert expected * 0.5 < out.iterations < expected * 2


class NoModels:
    sample_size, num_data = 3, 10

    def generate_models(self, sample):
        return []

    def residuals(self, model):
        raise AssertionError("never called")

    def refine(self, model, inliers):
        raise AssertionError("never called")


def test_ransac_without_any_model():
    out = ransac(NoModels(), np.random.default_rng(2), RansacOptions(max_iterations=30))
    assert out.status == "no_model" and out.model is None and out.iterations == 30 and not out.inliers.any()


class CustomSampler(LineEstimator):
    """Uses its own sampler, which sometimes cannot draw."""

    def __init__(self, *a):
        super().__init__(*a)
        self.drawn = 0

    def sample(self, rng):
        self.drawn += 1
        if self.drawn % 2:
            return None
        return rng.choice(self.num_data, 2, replace=False)


def test_ransac_uses_the_estimators_sampler():
    rng = np.random.default_rng(3)
    pts, truth = _line_data(rng)
    est = CustomSampler(pts, 0.01)
    out = ransac(est, rng, RansacOptions(threshold=4.0, min_iterations=40))
    assert est.drawn == out.iterations and est.calls == out.iterations // 2
    assert np.all(out.inliers[truth])


# --------------------------------------------------------------------------- least squares


def _full_problem(rng, n_steps=8):
    sc = random_scenario(rng, n_steps)
    return sc, measure(sc, {k: ("d", "b1", "b2") for k in range(n_steps)})


def test_residual_and_gradient_vanish_at_the_truth():
    rng = np.random.default_rng(4)
    sc, problem = _full_problem(rng)
    r, J = residuals_and_jacobian(problem, sc.R_12, sc.t_12, 0.01, 0.1)
    assert np.abs(r).max() < 1e-11
    assert np.abs(J.T @ r).max() < 1e-9


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(5)
    sc, problem = _full_problem(rng)
    R = so3_exp(rng.normal(size=3) * 0.2) @ sc.R_12
    t = sc.t_12 + rng.normal(size=3) * 0.3
    r, J = residuals_and_jacobian(problem, R, t, 0.01, 0.1)
    h = 1e-6
    Jn = np.empty_like(J)
    for i in range(6):
        d = np.zeros(6)
        d[i] = h
        rp = residuals_and_jacobian(problem, so3_exp(d[:3]) @ R, t + d[3:], 0.01, 0.1, jacobian=False)
        rm = residuals_and_jacobian(problem, so3_exp(-d[:3]) @ R, t - d[3:], 0.01, 0.1, jacobian=False)
        Jn[:, i] = (rp - rm) / (2 * h)
    assert np.abs(J - Jn).max() <= JACOBIAN_REL * np.abs(J).max()


def test_refinement_converges_to_the_truth_noise_free():
    rng = np.random.default_rng(6)
    sc, problem = _full_problem(rng)
    R0 = so3_exp(rng.normal(size=3) * 0.2) @ sc.R_12
    out = refine_pose(problem, R0, sc.t_12 + rng.normal(size=3) * 0.3, 0.01, 0.1)
    assert out.status == "converged"
    e = pose_error(out.R_12, out.t_12, sc)
    assert e[0] <= POSE_EXACT_RAD and e[1] <= POSE_EXACT_M


# --------------------------------------------------------------------------- RANSAC + LS on the relative pose


@pytest.mark.parametrize("seed", range(6))
def test_ransac_and_least_squares_on_noisy_data_with_outliers(seed):
    rng = np.random.default_rng(100 + seed)
    sigma_b, sigma_d = 0.002, 0.02
    sc = random_scenario(rng, 20)
    clean = measure(sc, {k: ("d", "b1", "b2") for k in range(20)}, rng=rng, sigma_b=sigma_b, sigma_d=sigma_d)
    problem, bad = with_outliers(rng, clean, 0.25)
    out = estimate_pose(problem, sigma_b, sigma_d, rng=rng, options=RansacOptions(threshold=3.0))
    assert out.status == "ok" and out.refined.status == "converged"
    # the inliers: the atoms within the threshold of the final estimate; no outlier that disagrees with
    # the truth; nearly all good atoms (one can miss when the estimate predicts it less well than the truth)
    est = PoseEstimator(problem, sigma_b, sigma_d)
    assert np.array_equal(out.inliers, est.residuals((out.R_12, out.t_12)) <= 3.0)
    agrees = est.residuals((sc.R_12, sc.t_12)) <= 3.0
    assert not np.any(out.inliers & bad & ~agrees)
    assert np.count_nonzero(out.inliers & ~bad) >= 0.97 * np.count_nonzero(~bad & agrees)
    # the estimate is the least-squares optimum on those inliers (oracle: LM from the truth)
    atoms = [a for a, keep in zip(problem.atoms, out.inliers) if keep]
    oracle = refine_pose(problem, sc.R_12, sc.t_12, sigma_b, sigma_d, atoms)
    assert np.abs(out.R_12 - oracle.R_12).max() < 1e-7 and np.abs(out.t_12 - oracle.t_12).max() < 1e-7
    # and its error is what the noise predicts: Mahalanobis^2 below the 99.9% chi^2(6) quantile
    cov = predicted_covariance(problem, sc.R_12, sc.t_12, sigma_b, sigma_d, atoms)
    err = np.concatenate([so3_log(out.R_12 @ sc.R_12.T), out.t_12 - sc.t_12])
    assert err @ np.linalg.solve(cov, err) < 22.46


def test_estimator_refuses_data_without_an_allowed_system():
    rng = np.random.default_rng(7)
    sc = random_scenario(rng, 6)
    problem = measure(sc, {k: ("d", "b1") for k in range(6)})
    with pytest.raises(GeometryError, match="no minimal subset .*allowed: 1, 2, 5"):
        estimate_pose(problem, 0.01, 0.1, rng=rng, systems=(1, 2, 5))
    # distance + bearing at one step only: Systems 3 and 4 are never sampled, nothing else fits
    problem = measure(sc, {0: ("d", "b1"), 1: ("d", "b1")})
    with pytest.raises(GeometryError, match="Systems 3 and 4 only fix the pose up to a rotation"):
        PoseEstimator(problem, 0.01, 0.1)


@pytest.mark.parametrize(
    "pattern, systems",
    [
        (("d", "b1"), (8,)),  # no mutual bearing: System 8, three of robot 1's bearings (3 atoms; System 6 needs 4)
        (("b1",), (8,)),  # robot 1's bearings only: System 8, three quadrics (3 atoms)
        (("d",), (14,)),  # distances only: System 14 (Stewart-Gough) by homotopy, 6 atoms
    ],
)
def test_ransac_uses_the_new_systems_when_the_data_need_them(pattern, systems):
    rng = np.random.default_rng(9)
    sigma_b, sigma_d = 0.002, 0.02
    n_steps = 12 if pattern != ("d",) else 14  # the inliers must give 6 + 6 constraints
    sc = random_scenario(rng, n_steps)
    clean = measure(sc, {k: pattern for k in range(n_steps)}, rng=rng, sigma_b=sigma_b, sigma_d=sigma_d)
    problem, bad = with_outliers(rng, clean, 0.15 if pattern != ("d",) else 0.0)
    est = PoseEstimator(problem, sigma_b, sigma_d)
    assert est.systems == systems
    out = estimate_pose(problem, sigma_b, sigma_d, rng=rng, options=RansacOptions(max_iterations=200))
    assert out.status == "ok"
    agrees = est.residuals((sc.R_12, sc.t_12)) <= 3.0
    assert not np.any(out.inliers & bad & ~agrees)
    atoms = [a for a, keep in zip(problem.atoms, out.inliers) if keep]
    cov = predicted_covariance(problem, sc.R_12, sc.t_12, sigma_b, sigma_d, atoms)
    err = np.concatenate([so3_log(out.R_12 @ sc.R_12.T), out.t_12 - sc.t_12])
    assert err @ np.linalg.solve(cov, err) < 22.46  # 99.9 % quantile of chi^2(6)


def test_a_model_only_its_own_sample_supports_is_not_returned():
    """Every b1 an outlier: each minimal sample fits itself exactly, but nothing else confirms it."""
    rng = np.random.default_rng(8)
    sc = random_scenario(rng, 8)
    clean = measure(sc, {k: ("d", "b1", "b2") for k in range(8)}, rng=rng, sigma_b=0.002, sigma_d=0.02)
    ms = [Measurement(m.step, m.d, random_unit(rng), m.b2) for m in clean.measurements]
    problem = Problem(clean.R1_k, clean.p1_k, clean.R2_k, clean.p2_k, tuple(ms))
    out = estimate_pose(problem, 0.002, 0.02, rng=rng, options=RansacOptions(max_iterations=300))
    assert out.status == "insufficient_support" and out.R_12 is None
    assert out.ransac.model is not None and out.ransac.iterations == 300
