"""Tests of the paper's closed forms, Systems 1, 2 and 5 (PoseLib manner), plus their singular cases.

Every other base system is tested by ``tests/test_minimal_systems.py``.

The random instances are the paper's simulation (Section VI): robots 1-2 m
apart at the start, 3-6 m of motion between measurement steps, random
orientations. Seeded; about 10 s in total.
"""

import math

import numpy as np
import pytest

from markercl.geometry import rotation_about_axis, rotation_aligning, rotation_distance
from markercl.minimal import SOLVERS, base_system, measurement_errors, solve_system1, solve_system2, solve_system5
from markercl.minimal.mutual import mutual_basis, rotation_euler, solve_alpha_linear
from markercl.minimal.ransac import refine_pose
from markercl.minimal.simulate import (
    Scenario,
    closest_solution,
    measure_combination,
    random_rotation,
    random_scenario,
    random_unit,
)
from tests.tolerances import MINIMAL_RESIDUAL, POSE_EXACT_M, POSE_EXACT_RAD

N_TRIALS = 5000  # per solver: 99.9% means at most 5 misses
SYSTEMS = [1, 2, 5]  # the paper's closed forms


def _instances(system, n, seed):
    rng = np.random.default_rng(seed)
    comb = base_system(system).combination
    for _ in range(n):
        sc = random_scenario(rng, len(comb))
        yield sc, measure_combination(sc, comb)


@pytest.mark.parametrize("system", SYSTEMS)
def test_truth_among_solutions_and_every_solution_satisfies_the_equations(system):
    entry = SOLVERS[system]
    misses, n_real = 0, []
    worst_feasible = worst_line = 0.0
    for sc, problem in _instances(system, N_TRIALS, seed=100 + system):
        res = entry.solve(problem)
        assert res.n_real <= entry.max_solutions
        n_real.append(res.n_real)
        best, err = closest_solution(res.solutions, sc)
        if best is None or not (err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M):
            misses += 1
        else:
            assert best.feasible  # the truth has positive distances
        for s in res.solutions:
            assert np.allclose(s.R_12 @ s.R_12.T, np.eye(3), atol=1e-12) and np.linalg.det(s.R_12) > 0
            if s.feasible:
                worst_feasible = max(worst_feasible, measurement_errors(problem, s.R_12, s.t_12).max())
            else:  # a real root with a negative distance: the bearings hold as lines
                worst_line = max(worst_line, measurement_errors(problem, s.R_12, s.t_12, up_to_sign=True).max())
    assert misses <= N_TRIALS // 1000, f"truth missed in {misses}/{N_TRIALS} trials"
    assert worst_feasible <= MINIMAL_RESIDUAL
    assert worst_line <= MINIMAL_RESIDUAL
    counts = np.bincount(n_real, minlength=5)
    if system in (1, 2):  # Lemmas 2-3 and Fig. 5: always two real solutions without noise
        assert counts[2] == N_TRIALS
    else:  # Lemma 4 and Fig. 5: 2 or 4 real, "about 25%" four
        assert counts[2] + counts[4] == N_TRIALS
        assert 0.20 < counts[4] / N_TRIALS < 0.30


def _scan_count_system5(problem, n=20000):
    """Independent count of the real solutions of eqs. 22-23 by scanning alpha.

    For each alpha of the family C(alpha), eq. 22 is a quadratic in d12 with
    roots d+-(alpha); eq. 23 along the curve they trace changes sign at each
    solution. Roots closer together than the grid step cancel out.
    """
    m0 = problem.measurements[0]
    b1, b2 = m0.b1, m0.b2
    basis = mutual_basis(b1, b2)
    r1, q1, d1 = problem.p1_k[1], problem.p2_k[1], problem.measurements[1].d
    r2, q2, d2 = problem.p1_k[2], problem.p2_k[2], problem.measurements[2].d
    alpha = np.linspace(-math.pi, math.pi, n, endpoint=False)
    c, s = np.cos(alpha)[:, None], np.sin(alpha)[:, None]

    def Cq(q):  # C(alpha) q = E Rx(alpha) Ry(beta0) E^T q for all alpha at once
        x = basis.Ry0 @ (basis.E.T @ q)
        local = np.hstack([np.full_like(c, x[0]), c * x[1] - s * x[2], s * x[1] + c * x[2]])
        return local @ basis.E.T

    w1 = Cq(q1) - r1
    w2 = Cq(q2) - r2
    # eq. 22: d^2 + 2 d b1.w1 + |w1|^2 - d1^2 = 0
    bb = w1 @ b1
    disc = bb * bb - (np.einsum("ni,ni->n", w1, w1) - d1 * d1)
    ok = disc >= 0
    both = ok & np.roll(ok, -1)
    g = {}
    count = 0
    for sign in (1.0, -1.0):
        d = -bb + sign * np.sqrt(np.maximum(disc, 0.0))
        v = d[:, None] * b1 + w2
        g[sign] = np.einsum("ni,ni->n", v, v) - d2 * d2
        count += int(np.count_nonzero(both & (np.sign(g[sign]) != np.sign(np.roll(g[sign], -1)))))
    # the curve of eq. 22 turns from one branch into the other where disc = 0: a sign
    # change across such a fold is a root too
    fold = ok & ~(np.roll(ok, -1) & np.roll(ok, 1))
    count += int(np.count_nonzero(fold & (np.sign(g[1.0]) != np.sign(g[-1.0]))))
    return count


def test_system5_returns_all_real_solutions_against_an_independent_scan():
    agree = total = 0
    for _sc, problem in _instances(5, 200, seed=7):
        res = SOLVERS[5].solve(problem)
        total += 1
        agree += _scan_count_system5(problem) == res.n_real
    assert agree == total, f"{total - agree} of {total} counts differ"


@pytest.mark.parametrize("system", SYSTEMS)
def test_noisy_solutions_are_the_zeros_of_the_noisy_equations(system):
    """With noise a minimal solver must return the exact zeros of the noisy equations.

    Levenberg-Marquardt started at the truth is an independent way to find
    the zero nearest the truth: whenever it reaches one, the solver must have
    returned it; when the solver finds no solution (Delta^2 < 0 or no real
    root: the noise pushed the problem past a tangency), LM must not reach a
    zero either.
    """
    rng = np.random.default_rng(55 + system)
    comb = base_system(system).combination
    sigma_b, sigma_d = 1e-3, 1e-2
    reached = 0
    for _ in range(50):
        sc = random_scenario(rng, len(comb))
        problem = measure_combination(sc, comb, rng=rng, sigma_b=sigma_b, sigma_d=sigma_d)
        res = SOLVERS[system].solve(problem)
        ref = refine_pose(problem, sc.R_12, sc.t_12, sigma_b, sigma_d)
        for s in res.feasible:
            assert measurement_errors(problem, s.R_12, s.t_12).max() <= MINIMAL_RESIDUAL
        if ref.cost < 1e-16:
            reached += 1
            near = [
                s
                for s in res.feasible
                if rotation_distance(s.R_12, ref.R_12) < 1e-8 and np.linalg.norm(s.t_12 - ref.t_12) < 1e-8
            ]
            assert len(near) == 1
        if not res.feasible:
            assert ref.cost > 1e-12
    assert reached >= 40


@pytest.mark.parametrize("system", SYSTEMS)
def test_error_is_first_order_in_the_noise(system):
    """Halving the same noise realisation halves the error (the solver is smooth at the truth)."""
    rng = np.random.default_rng(77 + system)
    comb = base_system(system).combination
    ratios = []
    for _ in range(30):
        sc = random_scenario(rng, len(comb))
        seed = int(rng.integers(1 << 30))
        errs = []
        for sigma in (1e-6, 2e-6):
            problem = measure_combination(sc, comb, rng=np.random.default_rng(seed), sigma_b=sigma, sigma_d=10 * sigma)
            best, err = closest_solution(SOLVERS[system].solve(problem).solutions, sc)
            errs.append(max(err))
        ratios.append(errs[1] / errs[0])
    assert np.median(np.abs(np.array(ratios) - 2.0)) < 0.01


# --------------------------------------------------------------------------- paper details


def test_second_branch_gamma_pi_gives_the_same_rotations_eq_21():
    rng = np.random.default_rng(3)
    for _ in range(20):
        sc = random_scenario(rng, 2)
        b1 = sc.t_12 / np.linalg.norm(sc.t_12)
        b2 = -sc.R_12.T @ b1
        basis = mutual_basis(b1, b2)
        v, q, a = random_unit(rng), random_unit(rng) * 3, float(rng.uniform(-0.5, 0.5))
        status, roots, _ = solve_alpha_linear(basis, v, q, a)
        if status != "ok":
            continue
        (c1, s1), (c2, s2) = roots
        a1, a2 = math.atan2(s1, c1), math.atan2(s2, c2)
        # eqs. 17-20: alpha3 = alpha2 - pi, alpha4 = alpha1 - pi with gamma = pi, beta = pi - beta0
        for a_first, a_second in ((a2, a2 - math.pi), (a1, a1 - math.pi)):
            C_first = rotation_euler(basis, a_first, basis.beta0, 0.0)
            C_second = rotation_euler(basis, a_second, math.pi - basis.beta0, math.pi)
            assert np.allclose(C_first, C_second, atol=1e-13)
            assert np.allclose(b1 + C_second @ b2, 0, atol=1e-13)  # eq. 7 holds on the second branch too


def _b2x_zero_scenario(rng, n_steps):
    """The truth arranged so that b1 . b2 = 0: the singular configuration of eq. 12."""
    sc = random_scenario(rng, n_steps)
    b1 = sc.t_12 / np.linalg.norm(sc.t_12)
    b2 = np.cross(b1, random_unit(rng))
    b2 /= np.linalg.norm(b2)
    C = rotation_about_axis(b1, rng.uniform(-np.pi, np.pi)) @ rotation_aligning(b2, -b1)
    return Scenario(sc.R1_k, sc.p1_k, sc.R2_k, sc.p2_k, C, sc.t_12)


@pytest.mark.parametrize("system", SYSTEMS)
def test_b2x_zero_is_reported_and_still_solved(system):
    rng = np.random.default_rng(11)
    comb = base_system(system).combination
    for _ in range(20):
        sc = _b2x_zero_scenario(rng, len(comb))
        problem = measure_combination(sc, comb)
        res = SOLVERS[system].solve(problem)
        assert abs(res.details["b2x"]) < 1e-12
        assert res.status == "b2x_zero"
        best, err = closest_solution(res.solutions, sc)
        assert err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M


def _s1_args(sc):
    b1 = sc.t_12 / np.linalg.norm(sc.t_12)
    b2 = -sc.R_12.T @ b1
    d34 = float(np.linalg.norm(sc.t_12 + sc.R_12 @ sc.p2_k[1] - sc.p1_k[1]))
    return dict(d12=float(np.linalg.norm(sc.t_12)), b1=b1, b2=b2, p1_3=sc.p1_k[1], p2_4=sc.p2_k[1], d34=d34)


def test_system1_delta_negative_when_the_distance_cannot_be_reached():
    rng = np.random.default_rng(5)
    sc = random_scenario(rng, 2)
    args = _s1_args(sc)
    # |p + C q - r| ranges over [| |p - r| - |q| |, |p - r| + |q|]; ask for more than the maximum
    args["d34"] = np.linalg.norm(args["d12"] * args["b1"] - args["p1_3"]) + np.linalg.norm(args["p2_4"]) + 0.5
    res = solve_system1(**args)
    assert res.status == "delta_negative" and res.solutions == ()
    assert res.details["Delta2"] < 0


def test_system1_alpha_free_when_robot_2_does_not_move():
    rng = np.random.default_rng(6)
    sc = random_scenario(rng, 2)
    args = _s1_args(sc)
    args["p2_4"] = np.zeros(3)
    res = solve_system1(**args)
    assert res.status == "alpha_free" and res.solutions == ()


def test_system2_bearings_parallel():
    rng = np.random.default_rng(8)
    sc = random_scenario(rng, 2)
    b1 = sc.t_12 / np.linalg.norm(sc.t_12)
    b2 = -sc.R_12.T @ b1
    # robot 1 backs away along b1 and robot 2 moves along b1 too: b3 = b1
    res = solve_system2(b1, b2, b1, -2.0 * b1, 3.0 * sc.R_12.T @ b1)
    assert res.status == "bearings_parallel" and res.solutions == ()


def test_system5_l_det_zero_for_straight_line_motion():
    rng = np.random.default_rng(9)
    sc = random_scenario(rng, 3)
    p1, p2 = sc.p1_k.copy(), sc.p2_k.copy()
    p1[2], p2[2] = 2.5 * p1[1], 1.7 * p2[1]  # both robots drive straight from their start
    sc = Scenario(sc.R1_k, p1, sc.R2_k, p2, sc.R_12, sc.t_12)
    res = SOLVERS[5].solve(measure_combination(sc, base_system(5).combination))
    assert res.status == "l_det_zero" and res.solutions == ()
    assert abs(res.details["det"]) <= 1e-12 * np.abs(res.details["L"]).max() ** 2 * 4


def test_system5_no_real_root():
    rng = np.random.default_rng(10)
    found = 0
    for _ in range(200):
        sc = random_scenario(rng, 3)
        b1 = sc.t_12 / np.linalg.norm(sc.t_12)
        b2 = -sc.R_12.T @ b1
        # distances far too short for the motion: no pose satisfies both
        res = solve_system5(b1, b2, sc.p1_k[1], sc.p2_k[1], 0.01, sc.p1_k[2], sc.p2_k[2], 0.01)
        if res.status == "no_real_root":
            found += 1
            assert res.solutions == () and np.all(np.abs(res.details["roots"].imag) > 0)
    assert found > 100


@pytest.mark.parametrize(
    "system, args",
    [
        (1, (1.0, [np.nan, 0, 1], [0, 0, 1], [1, 2, 3], [1, 0, 0], 4.0)),
        (2, ([1, 0, 0], [0, 0, 0], [0, 1, 0], [1, 2, 3], [1, 0, 0])),
        (5, ([1, 0, 0], [0, 1, 0], [1, 2, 3], [1, 0, 0], np.inf, [1, 2, 3], [1, 0, 0], 3.0)),
    ],
)
def test_invalid_input_is_a_status(system, args):
    f = {1: solve_system1, 2: solve_system2, 5: solve_system5}[system]
    res = f(*args)
    assert res.status == "invalid_input" and res.solutions == ()


def test_random_rotation_is_a_rotation():
    R = random_rotation(np.random.default_rng(0), 10)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1)


def test_registry_matches_the_taxonomy():
    from markercl.minimal import base_systems, solver_table

    assert sorted(SOLVERS) == list(range(1, 15))
    for n, e in SOLVERS.items():
        assert e.system == n and e.notation == base_system(n).notation
    table = solver_table()
    assert table.count("\n") == len(base_systems()) + 1 and "not supported" not in table
