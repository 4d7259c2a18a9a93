"""Lemma 1 in numbers: every minimal combination reduces to its base system and maps back to the truth."""

import numpy as np
import pytest

from markercl.minimal import NotMinimalError, measurement_errors, reduce_problem, solve_minimal
from markercl.minimal.reduce import solution_from_transformed, solution_to_transformed, transform_problem
from markercl.minimal.simulate import closest_solution, measure, random_scenario
from markercl.minimal.taxonomy import N_UNKNOWNS, constraints, enumerate_ordered, paper_notation, parse_paper_notation
from tests.tolerances import MINIMAL_RESIDUAL, POSE_EXACT_M, POSE_EXACT_RAD

MINIMAL = [c for c in enumerate_ordered() if constraints(c) == N_UNKNOWNS]


def _placed(rng, comb, extra_steps=3):
    """A scenario and the combination measured at random, increasing, non-contiguous steps."""
    n_steps = len(comb) + extra_steps
    sc = random_scenario(rng, n_steps)
    steps = np.sort(rng.choice(n_steps, len(comb), replace=False))
    return sc, measure(sc, dict(zip(steps.tolist(), comb)))


def test_lemma_1_swap_formula():
    """Operation 1: C = (2_1C)^T, p = -C 2p1 (the proof, verbatim)."""
    rng = np.random.default_rng(1)
    sc, problem = _placed(rng, parse_paper_notation("{b1, b2; b3}"), 0)
    steps = problem.steps
    C21, p21 = sc.R_12.T, -sc.R_12.T @ sc.t_12  # the swapped problem's unknown
    R, t = solution_from_transformed(problem, True, steps, C21, p21)
    assert np.allclose(R, C21.T, atol=1e-14) and np.allclose(t, -R @ p21, atol=1e-14)
    assert np.allclose(R, sc.R_12, atol=1e-14) and np.allclose(t, sc.t_12, atol=1e-14)


def test_lemma_1_reorder_formula():
    """Operation 2 with the first two steps exchanged (NOTES.md reading of the garbled proof):
    1_2C = 1_3C 3_4C (2_4C)^T,  1p2 = 1p3 + 1_3C 3p4 - 1_2C 2p4."""
    rng = np.random.default_rng(2)
    sc = random_scenario(rng, 2)
    problem = measure(sc, {0: {"b1"}, 1: {"b1", "b2"}})
    C13, p13, C24, p24 = sc.R1_k[1], sc.p1_k[1], sc.R2_k[1], sc.p2_k[1]
    # the true transform between frames {3} and {4}
    C34 = C13.T @ sc.R_12 @ C24
    p34 = C13.T @ (sc.t_12 + sc.R_12 @ p24 - p13)
    C12 = C13 @ C34 @ C24.T
    p12 = p13 + C13 @ p34 - C12 @ p24
    assert np.allclose(C12, sc.R_12, atol=1e-13) and np.allclose(p12, sc.t_12, atol=1e-13)
    R, t = solution_from_transformed(problem, False, (1, 0), C34, p34)
    assert np.allclose(R, C12, atol=1e-13) and np.allclose(t, p12, atol=1e-13)


@pytest.mark.parametrize("swap", [False, True])
def test_transformed_problem_is_satisfied_by_the_transformed_truth(swap):
    """For random step orders: the truth, mapped, satisfies the transformed measurements; and back."""
    rng = np.random.default_rng(3 + swap)
    for _ in range(50):
        sc = random_scenario(rng, 6)
        problem = measure(sc, {k: ("d", "b1", "b2") for k in rng.choice(6, 4, replace=False).tolist()})
        order = tuple(rng.permutation(problem.steps).tolist())
        tp = transform_problem(problem, swap, order)
        assert tp.steps == tuple(range(4))
        assert np.allclose(tp.R1_k[0], np.eye(3)) and np.allclose(tp.p1_k[0], 0)
        R_t, t_t = solution_to_transformed(problem, swap, order, sc.R_12, sc.t_12)
        assert measurement_errors(tp, R_t, t_t).max() < MINIMAL_RESIDUAL
        R, t = solution_from_transformed(problem, swap, order, R_t, t_t)
        assert np.allclose(R, sc.R_12, atol=1e-13) and np.allclose(t, sc.t_12, atol=1e-13)


@pytest.mark.parametrize("k", range(len(MINIMAL)), ids=[paper_notation(c) for c in MINIMAL])
def test_every_minimal_combination_reduces_to_its_base_system(k):
    """All 88 ordered minimal combinations, at random steps: the base problem has the base system's
    exact form and the mapped truth satisfies it; solving through the base system and mapping back
    recovers the truth (Systems 3, 4: the mapped circle of poses holds it)."""
    comb = MINIMAL[k]
    rng = np.random.default_rng(1000 + k)
    for _ in range(4):
        sc, problem = _placed(rng, comb)
        red = reduce_problem(problem)
        assert red.base.combination == red.system.combination
        assert red.base.steps == tuple(range(len(comb)))
        R_b, t_b = red.to_base(sc.R_12, sc.t_12)
        assert measurement_errors(red.base, R_b, t_b).max() < MINIMAL_RESIDUAL
        result = solve_minimal(problem)
        if red.system.number in (3, 4):  # a circle of poses, mapped back: it holds the truth
            assert result.solutions == () and result.family is not None
            rot, pos = result.family.distance_to(sc.R_12, sc.t_12)
            assert rot <= 1e-8 and pos <= 1e-8, red.describe()
            continue
        best, err = closest_solution(result.feasible, sc)
        assert best is not None and err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M, red.describe()
        for s in result.feasible:
            assert measurement_errors(problem, s.R_12, s.t_12).max() < MINIMAL_RESIDUAL


@pytest.mark.parametrize(
    "pattern, system, swap, order, how",
    [
        ({0: {"b1", "b2"}, 1: {"b1"}}, 2, False, (0, 1), "identical"),
        ({0: {"b1"}, 1: {"b1", "b2"}}, 2, False, (1, 0), "reorder"),  # {b1; b3, b4}
        ({0: {"b1", "b2"}, 1: {"b2"}}, 2, True, (0, 1), "swap"),  # {b1, b2; b4}
        ({2: {"b2"}, 5: {"b1", "b2"}}, 2, True, (5, 2), "swap+reorder"),
        ({1: {"d"}, 3: {"b1", "b2", "d"}}, 1, False, (3, 1), "reorder"),
        ({0: {"d"}, 1: {"d"}, 2: {"b1", "b2"}}, 5, False, (2, 0, 1), "reorder"),
        ({1: {"b1", "b2"}, 2: {"d"}, 4: {"d"}}, 5, False, (1, 2, 4), "reorder"),  # first measured step is 1, not 0
    ],
)
def test_reduction_transformations(pattern, system, swap, order, how):
    rng = np.random.default_rng(4)
    sc = random_scenario(rng, 6)
    red = reduce_problem(measure(sc, pattern))
    assert (red.system.number, red.swap, red.order, red.how) == (system, swap, order, how)
    assert f"System {system}" in red.describe()


@pytest.mark.parametrize(
    "pattern, n",
    [
        ({0: {"b1", "b2"}, 1: {"d"}}, 5),
        ({0: {"b1", "b2", "d"}, 1: {"b1"}}, 7),
        ({0: {"b1", "b2", "d"}, 1: {"b1", "b2", "d"}}, 10),
    ],
)
def test_not_minimal_says_how_many_constraints(pattern, n):
    sc = random_scenario(np.random.default_rng(5), 3)
    with pytest.raises(NotMinimalError, match=rf"{n} constraints .*needs exactly 6"):
        reduce_problem(measure(sc, pattern))
