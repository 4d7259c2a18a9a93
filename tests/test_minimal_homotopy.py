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

import numpy as np
import pytest

import markercl.minimal.homotopy_solvers as hs
from markercl.minimal import measurement_errors
from markercl.minimal.equations import base_data
from markercl.minimal.homotopy import SUCCESS, TrackOptions, _Homotopy, solve_parameter_homotopy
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
