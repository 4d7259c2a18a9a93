"""Systems 11-13 by elimination templates, Systems 8-10 by three quadrics: the solvers and their fallbacks.

The common properties (truth among the solutions in base and in robot-swapped,
time-reordered forms, every solution fits the measurements, noisy solutions
are exact zeros) are tested for every system in ``test_minimal_systems.py``.
Here: the shipped template gives all complex solutions of its polynomial
system for generic complex parameters (what it was generated for, over
``Z/32003``); on real problems its real solutions and its number of complex
solutions agree with the homotopy's (two methods); and when the template's
or the eigenproblem's check fails, the next turn and then the homotopy answer
with the truth. Seeded.
"""

from __future__ import annotations

import numpy as np
import pytest

import markercl.minimal.system8_10 as s8_10
import markercl.minimal.system11_13 as s11_13
import markercl.minimal.template as template
from markercl.minimal import SOLVERS, base_system, measurement_errors
from markercl.minimal.homotopy_solvers import HOMOTOPY_SYSTEMS, solve_by_homotopy
from markercl.minimal.simulate import closest_solution, measure_combination, random_scenario
from markercl.minimal.template import TEMPLATE_SYSTEMS, load_template, solve_template, template_formulation
from tests.tolerances import MINIMAL_RESIDUAL, POSE_EXACT_M, POSE_EXACT_RAD

TEMPLATES = sorted(TEMPLATE_SYSTEMS)


def _problem(system: int, seed: int):
    comb = base_system(system).combination
    sc = random_scenario(np.random.default_rng(seed), len(comb))
    return sc, measure_combination(sc, comb)


def _truth_found_and_all_valid(problem, res, sc) -> bool:
    for s in res.solutions:
        assert measurement_errors(problem, s.R_12, s.t_12, up_to_sign=not s.feasible).max() <= MINIMAL_RESIDUAL
    best, err = closest_solution(res.solutions, sc)
    return best is not None and err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M


@pytest.mark.parametrize("system", TEMPLATES)
def test_template_gives_every_solution_for_generic_complex_parameters(system):
    f = template_formulation(system)
    t = load_template(system)
    assert t.shape[0] == t.nE + t.nR  # shipped square: one LU solve eliminates E
    rng = np.random.default_rng(1100 + system)
    for _ in range(5):
        P = rng.standard_normal(f.system.n_params) + 1j * rng.standard_normal(f.system.n_params)
        A = f.system.coefficients(P[None])[0]
        X, info = solve_template(system, A)
        assert info["complete"] and len(X) == TEMPLATE_SYSTEMS[system]
        # every point solves the equations (relative to the size of their terms)
        m = f.system.monomials(X)[:, : f.system.M]
        res = np.abs(m @ A.T) / (np.abs(m) @ np.abs(A).T)
        assert res.max() < 1e-12
        # besides the chart's spurious points (q^T q = 0), exactly the generic number of solutions
        qq = f.quaternion(X)
        spurious = np.abs(np.einsum("ni,ni->n", qq, qq)) < 1e-8 * np.einsum("ni,ni->n", np.abs(qq), np.abs(qq))
        assert (~spurious).sum() == HOMOTOPY_SYSTEMS[system]


@pytest.mark.parametrize("system", TEMPLATES)
def test_template_and_homotopy_agree_on_real_problems(system):
    for seed in (1, 2):
        sc, problem = _problem(system, 1200 + 10 * system + seed)
        res_t = SOLVERS[system].solve(problem)
        res_h = solve_by_homotopy(system, problem)
        assert res_t.details["method"] == "template" and res_h.status == "ok"
        assert res_t.details["n_complex"] == res_h.details["n_complex"] == HOMOTOPY_SYSTEMS[system]
        assert len(res_t.solutions) == len(res_h.solutions)
        for s in res_h.solutions:  # every homotopy solution is a template solution
            d = [max(np.abs(s.R_12 - u.R_12).max(), np.abs(s.t_12 - u.t_12).max()) for u in res_t.solutions]
            assert min(d) < 1e-9
        assert _truth_found_and_all_valid(problem, res_t, sc)


@pytest.mark.parametrize("system", TEMPLATES)
def test_second_turn_then_homotopy_when_the_template_check_fails(system, monkeypatch):
    sc, problem = _problem(system, 1300 + system)
    real = s11_13.solve_template
    calls = []

    def fail_first(number, A):
        calls.append(number)
        X, info = real(number, A)
        return X, dict(info, complete=info["complete"] and len(calls) > 1)

    monkeypatch.setattr(s11_13, "solve_template", fail_first)
    res = SOLVERS[system].solve(problem)
    assert res.details["method"] == "template" and res.details["turns"] == 2
    assert _truth_found_and_all_valid(problem, res, sc)

    monkeypatch.setattr(s11_13, "solve_template", lambda number, A: (np.zeros((0, 4), complex), {"complete": False}))
    res = SOLVERS[system].solve(problem)
    assert res.details["method"] == "homotopy" and res.status == "ok"
    assert _truth_found_and_all_valid(problem, res, sc)


def test_template_rejects_a_solution_count_short_of_the_generic_number(monkeypatch):
    """An eigen-step that lost a real solution (here: one dropped) is caught by the count, not trusted."""
    sc, problem = _problem(11, 1400)
    f = template_formulation(11)
    real = template.Template.solve

    def lose_one(self, A):
        X = real(self, A)
        qq = f.quaternion(X)
        keep = np.ones(len(X), dtype=bool)
        keep[np.argmax(np.abs(np.einsum("ni,ni->n", qq, qq)))] = False  # a point off q^T q = 0
        return X[keep]

    monkeypatch.setattr(template.Template, "solve", lose_one)
    res = SOLVERS[11].solve(problem)
    assert res.details["method"] == "homotopy"
    assert _truth_found_and_all_valid(problem, res, sc)


@pytest.mark.parametrize("system", [8, 9, 10])
def test_quadrics_fall_back_to_the_homotopy_when_their_points_miss(system, monkeypatch):
    sc, problem = _problem(system, 1500 + system)
    real = s8_10.intersect_three_quadrics

    def off(Qs):
        X, info = real(Qs)
        return X, dict(info, residual=info["residual"] + 1.0)

    monkeypatch.setattr(s8_10, "intersect_three_quadrics", off)
    res = SOLVERS[system].solve(problem)
    assert res.details["method"] == "homotopy" and res.status == "ok"
    assert _truth_found_and_all_valid(problem, res, sc)
