"""Every base system of Table I, tested the same way (PoseLib manner), plus Systems 3 and 4.

One parametrised test per property runs every solver: on random instances of
the paper's simulation (Section VI: 1-2 m apart at the start, 3-6 m of motion
between steps, random orientations), in base form and in random robot-swapped,
time-reordered forms at non-contiguous steps (through ``solve_minimal``), the
truth must be among the solutions, every returned solution must satisfy the
measurements, the count must not exceed the number of complex solutions.
Systems 1, 2, 5 have 5000 instances each in ``test_minimal_solvers.py``; here
the instance counts are kept small for System 14, the one solved by homotopy
(0.2-0.5 s each); the eigenproblems (8-10) and templates (11-13) cost about
10 ms (the study over many instances per system is ``scripts/zr_check.py``;
the template-specific checks and fallbacks are in
``test_minimal_templates.py``). Seeded.
"""

from __future__ import annotations

import numpy as np
import pytest

from markercl.minimal import SOLVERS, base_system, measurement_errors, solve_minimal
from markercl.minimal.equations import base_data, equations
from markercl.minimal.homotopy import _Homotopy
from markercl.minimal.homotopy_solvers import HOMOTOPY_SYSTEMS, start_system
from markercl.minimal.problem import Measurement, Problem
from markercl.minimal.ransac import refine_pose, residuals_and_jacobian
from markercl.minimal.simulate import Scenario, closest_solution, measure, measure_combination, random_scenario
from markercl.minimal.taxonomy import swap_robots
from tests.tolerances import MINIMAL_RESIDUAL, POSE_EXACT_M, POSE_EXACT_RAD

SOLVED = [n for n in range(1, 15) if n not in (3, 4)]
#: instances per system in base form (closed forms, eigenproblems and templates are cheap, System 14's homotopy not)
N_BASE = {1: 200, 2: 200, 5: 200, 6: 300, 7: 300, 8: 40, 9: 40, 10: 40, 11: 60, 12: 60, 13: 60, 14: 12}


def _check_solutions(problem, res_solutions, sc, entry):
    """Truth found (returns bool), every solution valid (asserted)."""
    assert entry.max_solutions is None or len(res_solutions) <= entry.max_solutions
    for s in res_solutions:
        R = s.R_12
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
        err = measurement_errors(problem, R, s.t_12, up_to_sign=not s.feasible).max()
        assert err <= MINIMAL_RESIDUAL, (err, s.feasible)
    best, err = closest_solution(res_solutions, sc)
    found = best is not None and err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M
    if found:
        assert best.feasible  # the truth has every bearing pointing the measured way
    return found


@pytest.mark.parametrize("system", SOLVED)
def test_base_form_truth_found_and_every_solution_valid(system):
    entry = SOLVERS[system]
    comb = base_system(system).combination
    rng = np.random.default_rng(300 + system)
    n = N_BASE[system]
    misses = []
    for i in range(n):
        sc = random_scenario(rng, len(comb))
        problem = measure_combination(sc, comb)
        res = entry.solve(problem)
        assert res.status in ("ok", "b2x_zero"), (i, res.status)
        if not _check_solutions(problem, res.solutions, sc, entry):
            misses.append(i)
    assert not misses, f"truth missed in {len(misses)}/{n}: {misses}"


def _random_form(rng, comb, extra_steps=2):
    """The base combination swapped (half the time), its steps permuted, placed at random increasing steps."""
    if rng.random() < 0.5:
        comb = swap_robots(comb)
    comb = [comb[i] for i in rng.permutation(len(comb))]
    n_steps = len(comb) + extra_steps
    steps = np.sort(rng.choice(n_steps, len(comb), replace=False))
    return dict(zip(steps.tolist(), comb)), n_steps


@pytest.mark.parametrize("system", SOLVED)
def test_swapped_and_reordered_forms_through_solve_minimal(system):
    entry = SOLVERS[system]
    comb = base_system(system).combination
    rng = np.random.default_rng(400 + system)
    n = max(6, N_BASE[system] // 4)
    misses = []
    for i in range(n):
        pattern, n_steps = _random_form(rng, comb)
        sc = random_scenario(rng, n_steps)
        problem = measure(sc, pattern)
        res = solve_minimal(problem)
        assert res.system == system
        if not _check_solutions(problem, res.solutions, sc, entry):
            misses.append((i, res.reduction.describe()))
    assert not misses, misses


@pytest.mark.parametrize("system", SOLVED)
def test_noisy_solutions_are_exact_zeros_and_errors_first_order(system):
    """With noise: every solution solves the noisy equations; the one nearest the truth is the zero that
    Levenberg-Marquardt from the truth reaches; halving the noise halves its error."""
    comb = base_system(system).combination
    rng = np.random.default_rng(500 + system)
    ratios = []
    reached = 0
    n = 12 if SOLVERS[system].method == "closed form" else 6
    for _ in range(n):
        sc = random_scenario(rng, len(comb))
        seed = int(rng.integers(1 << 30))
        errs = []
        for sigma in (1e-6, 2e-6):
            problem = measure_combination(sc, comb, rng=np.random.default_rng(seed), sigma_b=sigma, sigma_d=10 * sigma)
            res = SOLVERS[system].solve(problem)
            for s in res.feasible:
                assert measurement_errors(problem, s.R_12, s.t_12).max() <= MINIMAL_RESIDUAL
            best, err = closest_solution(res.solutions, sc)
            assert best is not None
            errs.append(max(err))
            if sigma == 1e-6:
                ref = refine_pose(problem, sc.R_12, sc.t_12, sigma, 10 * sigma)
                if ref.cost < 1e-16:
                    reached += 1
                    assert np.abs(best.R_12 - ref.R_12).max() < 1e-8 and np.abs(best.t_12 - ref.t_12).max() < 1e-8
        ratios.append(errs[1] / errs[0])
    assert reached >= n - 1
    assert np.median(np.abs(np.array(ratios) - 2.0)) < 0.01


# --------------------------------------------------------------------------- Systems 3 and 4


@pytest.mark.parametrize("system", [3, 4])
def test_systems_3_and_4_have_a_rank_5_jacobian_for_all_data(system):
    comb = base_system(system).combination
    rng = np.random.default_rng(600 + system)
    for _ in range(50):
        sc = random_scenario(rng, len(comb))
        problem = measure_combination(sc, comb)
        _, J = residuals_and_jacobian(problem, sc.R_12, sc.t_12, 1.0, 1.0)
        sv = np.linalg.svd(J, compute_uv=False)
        assert sv[4] > 1e-6 * sv[0] and sv[5] < 1e-12 * sv[0]  # exactly one direction is free


@pytest.mark.parametrize("system", [3, 4])
def test_systems_3_and_4_family_holds_the_truth_and_fits_every_measurement(system):
    comb = base_system(system).combination
    rng = np.random.default_rng(700 + system)
    for _ in range(15):
        sc = random_scenario(rng, len(comb))
        problem = measure_combination(sc, comb)
        res = SOLVERS[system].solve(problem)
        assert res.status == "underdetermined" and res.solutions == ()
        fam = res.family
        assert abs(fam.inconsistency) < 1e-12
        rot, pos = fam.distance_to(sc.R_12, sc.t_12)
        assert rot < 1e-9 and pos < 1e-9
        for theta in rng.uniform(-np.pi, np.pi, 5):
            R, t = fam.pose(theta)
            assert measurement_errors(problem, R, t).max() < MINIMAL_RESIDUAL
        # noise breaks the length identity: no pose fits all six measurements
        noisy = measure_combination(sc, comb, rng=rng, sigma_b=1e-3, sigma_d=1e-2)
        assert abs(SOLVERS[system].solve(noisy).family.inconsistency) > 1e-6


# --------------------------------------------------------------------------- singular configurations


def _moved(sc: Scenario, robot: int, step: int, where):
    p1, p2 = sc.p1_k.copy(), sc.p2_k.copy()
    (p1 if robot == 1 else p2)[step] = where
    return Scenario(sc.R1_k, p1, sc.R2_k, p2, sc.R_12, sc.t_12)


@pytest.mark.parametrize("system", [6, 7])
def test_systems_6_7_rotation_free_when_the_second_step_constrains_nothing(system):
    rng = np.random.default_rng(8)
    sc = random_scenario(rng, 3)
    if system == 6:  # robot 2 did not move: C 2p4 = a says nothing about C
        sc = _moved(sc, 2, 1, np.zeros(3))
    else:  # robot 1 is where robot 2 started: a = 1p3 - p = 0
        sc = _moved(sc, 1, 1, sc.t_12.copy())
    problem = measure_combination(sc, base_system(system).combination)
    res = SOLVERS[system].solve(problem)
    assert res.status == "rotation_free" and res.solutions == ()


@pytest.mark.parametrize("system", [6, 7])
def test_systems_6_7_no_real_root_when_the_lengths_cannot_match(system):
    rng = np.random.default_rng(9)
    found = 0
    for _ in range(100):
        sc = random_scenario(rng, 3)
        problem = measure_combination(sc, base_system(system).combination)
        ms = list(problem.measurements)
        ms[2] = Measurement(ms[2].step, d=1e3)  # far beyond reach at the third step
        res = SOLVERS[system].solve(Problem(problem.R1_k, problem.p1_k, problem.R2_k, problem.p2_k, tuple(ms)))
        found += res.status == "no_real_root" and res.solutions == ()
    assert found == 100


@pytest.mark.parametrize("system", sorted(HOMOTOPY_SYSTEMS))
def test_homotopy_systems_rotation_free_when_robot_2_never_moves(system):
    comb = base_system(system).combination
    sc = random_scenario(np.random.default_rng(10), len(comb))
    sc = Scenario(sc.R1_k, sc.p1_k, sc.R2_k, np.zeros_like(sc.p2_k), sc.R_12, sc.t_12)
    res = SOLVERS[system].solve(measure_combination(sc, comb))
    assert res.status == "rotation_free" and res.solutions == ()


# --------------------------------------------------------------------------- the shipped start systems


@pytest.mark.parametrize("system", sorted(HOMOTOPY_SYSTEMS))
def test_shipped_start_solutions_are_distinct_nonsingular_solutions(system):
    f, P0, X0 = start_system(system)
    assert X0.shape == (HOMOTOPY_SYSTEMS[system], f.system.n)
    H = _Homotopy(f.system, f.system.coefficients(P0[None]), 1.0)
    F, J, _ = H.evaluate(X0, np.zeros(len(X0)))
    assert np.abs(F).max() < 1e-10
    assert np.linalg.cond(J).max() < 1e8
    D = np.linalg.norm(X0[:, None] - X0[None], axis=2) + np.eye(len(X0))
    assert D.min() > 1e-3


@pytest.mark.parametrize("system", SOLVED)
def test_polish_equations_vanish_at_the_truth(system):
    comb = base_system(system).combination
    sc = random_scenario(np.random.default_rng(system), len(comb))
    data = base_data(measure_combination(sc, comb))
    g, G = equations(data, sc.R_12[None], sc.t_12[None])
    assert g.shape == (1, 6) and np.abs(g).max() < 1e-14
    assert np.linalg.matrix_rank(G[0], tol=1e-9 * np.abs(G).max()) == 6
