"""The batched parameter-homotopy tracker (markercl.minimal.homotopy) on System 14, its hardest user.

The tracker's evaluation of ``H``, ``H_x`` and ``H_t`` is checked against the
compiled system and finite differences; the tracking options the solvers use
(a loose corrector along the path, Newton to full precision at ``t = 1``)
against the tight reference options on seeded random instances: every path
must arrive, at distinct endpoints that solve the target system, with the same
real solutions and the truth among them. Seeded; a few seconds.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

import markercl.minimal.homotopy_solvers as hs
from markercl.minimal import measurement_errors
from markercl.minimal.equations import base_data
from markercl.minimal.homotopy import DIVERGED, SUCCESS, TrackOptions, _Homotopy, solve_parameter_homotopy
from markercl.minimal.simulate import closest_solution, measure_combination, random_scenario
from markercl.minimal.taxonomy import base_system
from tests.tolerances import MINIMAL_RESIDUAL, POSE_EXACT_M, POSE_EXACT_RAD


def _instance(seed: int):
    comb = base_system(14).combination
    sc = random_scenario(np.random.default_rng([7, seed]), len(comb))
    problem = measure_combination(sc, comb)
    f, P0, X0 = hs.start_system(14)
    data = base_data(problem)
    L = data.scale
    inst = f.instance_data(u0=data.u[0], p=None, s=data.s / L, q=data.q / L, d=data.d / L, u=data.u, w=data.w)
    return sc, problem, f, P0, X0, f.parameters(inst).astype(complex)


def test_evaluation_matches_the_system_and_finite_differences():
    _, _, f, P0, X0, P1 = _instance(0)
    S = f.system
    gamma = np.exp(0.9j)
    H = _Homotopy(S, S.line_coefficients(P0, P1), gamma)
    rng = np.random.default_rng(1)
    x = X0 + 0.1 * (rng.standard_normal(X0.shape) + 1j * rng.standard_normal(X0.shape))
    t = rng.random(len(x))
    F, J, Ht = H.evaluate(x, t)
    s = t / (t + gamma * (1 - t))
    A = S.coefficients(P0[None] + s[:, None] * (P1 - P0)[None])  # (N, n, M) at each path's own s
    F_ref = np.einsum("nem,nm->ne", A, S.monomials(x)[:, : S.M])
    assert np.abs(F - F_ref).max() <= 1e-12 * np.abs(F_ref).max()
    e = 1e-6
    for i in range(S.n):
        dx = np.zeros(S.n, complex)
        dx[i] = e
        Fp, _, _ = H.evaluate(x + dx, t)
        Fm, _, _ = H.evaluate(x - dx, t)
        assert np.abs((Fp - Fm) / (2 * e) - J[:, :, i]).max() <= 1e-6 * np.abs(J).max()
    Fp, _, _ = H.evaluate(x, t + e)
    Fm, _, _ = H.evaluate(x, t - e)
    assert np.abs((Fp - Fm) / (2 * e) - Ht).max() <= 1e-6 * np.abs(Ht).max()


@pytest.mark.parametrize("seed", range(4))
def test_solver_options_find_every_path_and_the_reference_real_solutions(seed, monkeypatch):
    sc, problem, f, P0, X0, P1 = _instance(seed)
    gamma = hs.GAMMAS[0]
    fast = solve_parameter_homotopy(f.system, P0, X0, P1, gamma, hs._OPTIONS)
    assert np.all(fast.status == SUCCESS)
    H = _Homotopy(f.system, f.system.line_coefficients(P0, P1), gamma)
    F, J, _ = H.evaluate(fast.x, np.ones(len(fast.x)))
    assert np.abs(F).max() <= 1e-10 * (1 + np.abs(fast.x).max())
    D = np.linalg.norm(fast.x[:, None] - fast.x[None], axis=2) + np.eye(len(fast.x))
    assert D.min() > 1e-6  # 40 distinct endpoints: no path jumped onto another

    res_fast = hs.solve_by_homotopy(14, problem)
    reference = dataclasses.replace(hs._OPTIONS, corrector_tol=TrackOptions().corrector_tol)  # the former default
    monkeypatch.setattr(hs, "_OPTIONS", reference)
    res_ref = hs.solve_by_homotopy(14, problem)
    assert res_fast.status == res_ref.status == "ok"
    assert len(res_fast.solutions) == len(res_ref.solutions)
    for a in res_ref.solutions:  # every real solution of the reference is found, to machine precision
        d = [np.abs(a.R_12 - b.R_12).max() + np.abs(a.t_12 - b.t_12).max() for b in res_fast.solutions]
        assert min(d) <= 1e-9
    for s in res_fast.solutions:
        assert measurement_errors(problem, s.R_12, s.t_12, up_to_sign=not s.feasible).max() <= MINIMAL_RESIDUAL
    best, err = closest_solution(res_fast.solutions, sc)
    assert best is not None and err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M


# --------------------------------------------------------------------------- the compiled tracker


def _both(f, P0, X0, P1, gamma, options):
    pytest.importorskip("numba")
    a = solve_parameter_homotopy(f.system, P0, X0, P1, gamma, options, backend="numpy")
    b = solve_parameter_homotopy(f.system, P0, X0, P1, gamma, options, backend="numba")
    return a, b


@pytest.mark.parametrize("seed", range(3))
def test_compiled_tracker_takes_the_steps_of_the_numpy_tracker(seed):
    """Same algorithm path by path: same statuses, steps, endpoints to rounding.

    The step control decides on computed errors, so a rounding-level difference (the compiled sums
    are ordered differently) can flip a decision at a threshold now and then: a few paths may take a
    step or two more or less along the tight retry options, never along the solver's.
    """
    _, _, f, P0, X0, P1 = _instance(10 + seed)
    gamma = hs.GAMMAS[seed % len(hs.GAMMAS)]
    for options, exact in ((hs._OPTIONS, True), (hs._RETRY_OPTIONS[0], False)):
        a, b = _both(f, P0, X0, P1, gamma, options)
        np.testing.assert_array_equal(a.status, b.status)
        assert np.all(b.status == SUCCESS)
        if exact:
            np.testing.assert_array_equal(a.steps, b.steps)
            assert a.iterations == b.iterations
        else:
            assert np.mean(a.steps == b.steps) >= 0.9
            assert np.abs(a.steps - b.steps).max() <= 0.05 * a.steps.max()
        np.testing.assert_allclose(b.t, a.t, rtol=0, atol=1e-9)
        assert np.abs(a.x - b.x).max() <= 1e-9 * (1 + np.abs(a.x).max())
        H = _Homotopy(f.system, f.system.line_coefficients(P0, P1), gamma)
        F, _, _ = H.evaluate(b.x, np.ones(len(b.x)))
        assert np.abs(F).max() <= 1e-10 * (1 + np.abs(b.x).max())


def test_compiled_tracker_fails_and_diverges_where_the_numpy_tracker_does():
    """Paths cut short (few steps allowed) or stopped at a small |x| bound: the same statuses and stops."""
    _, _, f, P0, X0, P1 = _instance(20)
    gamma = hs.GAMMAS[1]
    short = dataclasses.replace(hs._OPTIONS, max_steps=30)
    a, b = _both(f, P0, X0, P1, gamma, short)
    assert np.any(a.status != SUCCESS) and np.any(a.status == SUCCESS)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_allclose(b.t, a.t, rtol=0, atol=1e-9)  # steps summed in a different rounding
    bound = dataclasses.replace(hs._OPTIONS, x_max=float(np.median(np.abs(X0).max(axis=1))))
    a, b = _both(f, P0, X0, P1, gamma, bound)
    assert np.any(a.status == DIVERGED)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.steps, b.steps)


@pytest.mark.parametrize("seed", range(2))
def test_solver_gives_the_same_solutions_with_either_tracker(seed, monkeypatch):
    pytest.importorskip("numba")
    import markercl.minimal.homotopy as hm

    sc, problem, *_ = _instance(30 + seed)
    monkeypatch.setattr(hm, "BACKEND", "numba")
    fast = hs.solve_by_homotopy(14, problem)
    monkeypatch.setattr(hm, "BACKEND", "numpy")
    ref = hs.solve_by_homotopy(14, problem)
    assert fast.status == ref.status == "ok"
    assert len(fast.solutions) == len(ref.solutions) >= 1
    for a in ref.solutions:  # the same real solutions (the order may differ)
        d = [np.abs(a.R_12 - b.R_12).max() + np.abs(a.t_12 - b.t_12).max() for b in fast.solutions]
        assert min(d) <= 1e-9
    best, err = closest_solution(fast.solutions, sc)
    assert best is not None and err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M


def test_without_numba_the_numpy_tracker_solves():
    """numba missing (its import blocked) or switched off: the numpy tracker, same answers."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import markercl.minimal.homotopy as hm\n"
        "assert hm.BACKEND == 'numpy' and hm._numba_track is None, hm.BACKEND\n"
        "from tests.test_minimal_homotopy import _instance\n"
        "import markercl.minimal.homotopy_solvers as hs\n"
        "sc, problem, *_ = _instance(0)\n"
        "res = hs.solve_by_homotopy(14, problem)\n"
        "assert res.status == 'ok' and res.solutions, res.status\n"
        "try:\n"
        "    hm.track(hs.start_system(14)[0].system, hm.np.zeros((3, 7, 54)), hm.np.zeros((1, 7)), backend='numba')\n"
        "except ValueError as e:\n"
        "    assert 'numba' in str(e)\n"
        "else:\n"
        "    raise AssertionError('no error')\n"
        "print('ok')\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    env = dict(os.environ, MARKERCL_NUMBA="0")
    probe = "import markercl.minimal.homotopy as hm; print(hm.BACKEND)"
    out = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "numpy", out.stderr


def test_a_near_double_root_is_returned_by_the_endgame():
    """System 14 with the truth 1.6e-5 from another real solution (Jacobian sigma_min / sigma_max 2.6e-7).

    Trial 81 of chunk 1800009 of ``scripts/zr_check.py``: the two paths reaching the pair stall at
    ``t = 1 - 1e-7`` along every route; the endgame's Newton stalls at ~1e-9 (eps / sigma_min), and
    before it accepted that, the solver returned no solution at all. The truth is now among the
    solutions to the accuracy such a root allows in double precision (1.1e-9 m measured).
    """
    from markercl.minimal import solve_minimal
    from markercl.minimal.simulate import measure
    from markercl.minimal.taxonomy import swap_robots

    number = 14
    rng = np.random.default_rng([1800009, number])
    comb = base_system(number).combination
    for _ in range(82):  # scripts/zr_check.py's draws: the form, then the scenario
        c = swap_robots(comb) if rng.random() < 0.5 else comb
        c = [c[i] for i in rng.permutation(len(c))]
        steps = np.sort(rng.choice(len(c) + 2, len(c), replace=False))
        sc = random_scenario(rng, len(c) + 2)
    problem = measure(sc, dict(zip(steps.tolist(), c)))
    res = solve_minimal(problem)
    assert res.status == "ok" and len(res.solutions) == 2
    for s in res.solutions:
        assert measurement_errors(problem, s.R_12, s.t_12, up_to_sign=not s.feasible).max() <= MINIMAL_RESIDUAL
    best, err = closest_solution(res.solutions, sc)
    near_double = 1e-8  # ten times the 1.1e-9 m measured: the root's conditioning, not the solver, limits it
    assert best is not None and err[0] <= near_double and err[1] <= near_double
