"""Systems 8-14 by parameter homotopy from start solutions shipped with the package.

Systems 8 ``{b1; b3; b5}``, 9 ``{b1; b3; b6}``, 10 ``{d12, b1; d34; d56; d78}``,
11 ``{b1; b3; d56; d78}``, 12 ``{b1; b4; d56; d78}``, 13 ``{b1; d34; d56; d78;
d9,10}`` and 14 (six distances, the forward kinematics of a general
Stewart-Gough platform) have no closed form in the paper (Section III: 8-10
are deferred to the technical report [24], 14 was solved numerically in [19],
11-13 were left open). Their measurement equations
(:mod:`markercl.minimal.formulation`) have 8, 8, 8, 16, 16, 28 and 40 complex
solutions for generic data; ``scripts/zr_monodromy.py`` computed all of them
once, by monodromy, for one random complex instance per system, and
``markercl/minimal/data/zr_start.npz`` ships them (with the quaternion
chart). A problem is solved by moving those parameters to the problem's
(:func:`markercl.minimal.homotopy.solve_parameter_homotopy`), every path at
once; the endpoints are all the complex solutions of the problem.

Robustness: along one route (one ``gamma``) start and target solutions
correspond one to one. A path that fails (its step collapses near a
near-singularity) or that lands on another path's endpoint (path jumping
near two close solutions) is tracked again along the same route with a
100 and then 10^4 times smaller predictor error; if that does not resolve
it, every path takes another route (up to three). A path still failing that
stopped beyond ``t = 0.8`` gets Newton's method on the problem from where it
stopped (an endgame for nearly singular solutions). Every endpoint reached
is a candidate. Real endpoints
are polished by Newton's method on the measurement equations in real
arithmetic and kept only when the equations hold to
:data:`markercl.minimal.equations.RESIDUAL_TOL`
(:func:`markercl.minimal.equations.finalize`).

System 14 is solved here (:func:`system14`); Systems 8-13 have their own solvers
(:mod:`markercl.minimal.system8_10`, :mod:`markercl.minimal.system11_13`), which call
:func:`solve_by_homotopy` as their fallback.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from markercl.minimal._base import check_base_form, shipped_arrays
from markercl.minimal.equations import base_data, finalize
from markercl.minimal.formulation import Formulation, formulation
from markercl.minimal.homotopy import SUCCESS, TrackOptions, _Homotopy, newton, solve_parameter_homotopy
from markercl.minimal.problem import Problem
from markercl.minimal.result import SolverResult
from markercl.minimal.taxonomy import base_system

__all__ = [
    "HOMOTOPY_SYSTEMS",
    "start_system",
    "solve_by_homotopy",
    "system14",
]

#: The base systems solved by homotopy, with their number of complex solutions (generic data).
HOMOTOPY_SYSTEMS = {8: 8, 9: 8, 10: 8, 11: 16, 12: 16, 13: 28, 14: 40}

#: The routes tried in turn: ``gamma`` of :func:`markercl.minimal.homotopy.track`.
GAMMAS = tuple(np.exp(1j * a) for a in (0.9, 2.3, -1.1))
#: An endpoint is a candidate real solution when ``|Im C| <= REAL_TOL`` and ``|Im p| <= REAL_TOL (1 + |p|)``
#: (scaled units); Newton in real arithmetic then decides.
REAL_TOL = 1e-6
#: Newton's last update (relative to ``1 + |x|``) below which an endgame endpoint is a candidate
ENDGAME_TOL = 1e-8
_OPTIONS = TrackOptions(predictor_tol=1e-3, h_max=0.5, corrector_tol=1e-4)
#: paths that failed or coincided are tracked again along the same route, more closely (close
#: solutions of the target need small steps to stay apart)
_RETRY_OPTIONS = (
    TrackOptions(predictor_tol=1e-5, h_max=0.1, h0=0.01),
    TrackOptions(predictor_tol=1e-7, h_max=0.05, h0=0.002),
)


@cache
def start_system(number: int) -> tuple[Formulation, np.ndarray, np.ndarray]:
    """``(formulation, P0, X0)``: the shipped start instance of a homotopy system and all its solutions.

    Raises:
        KeyError: for a system without shipped start solutions.
    """
    if number not in HOMOTOPY_SYSTEMS:
        raise KeyError(f"System {number} is not solved by homotopy")
    z = shipped_arrays("zr_start.npz")
    patch = z.get(f"s{number}_patch")
    f = formulation(base_system(number).combination, z[f"s{number}_chart"], patch)
    return f, z[f"s{number}_P0"], z[f"s{number}_X0"]


def _isolated(X: np.ndarray, ok: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """``ok`` without the endpoints that coincide with another successful one.

    Two paths ending at the same point means one of them jumped to the
    other's path; which one is not known, so both are tracked again.
    """
    idx = np.flatnonzero(ok)
    if len(idx) < 2:
        return ok.copy()
    Y = X[idx]
    scale = 1.0 + np.linalg.norm(Y, axis=1)
    close = np.linalg.norm(Y[:, None, :] - Y[None, :, :], axis=2) <= tol * scale[:, None]
    np.fill_diagonal(close, False)
    out = ok.copy()
    out[idx[close.any(axis=1)]] = False
    return out


def _n_distinct(X: np.ndarray, tol: float = 1e-6) -> int:
    """Number of distinct rows of ``X`` (relative tolerance): greedy, in order, as a loop over rows would count."""
    if len(X) == 0:
        return 0
    scale = 1.0 + np.linalg.norm(X, axis=1)
    close = np.linalg.norm(X[:, None, :] - X[None, :, :], axis=2) <= tol * scale[:, None]
    kept: list[int] = []
    for i in range(len(X)):
        if not any(close[i, j] for j in kept):
            kept.append(i)
    return len(kept)


def solve_by_homotopy(number: int, problem: Problem) -> SolverResult:
    """All real solutions of base system ``number`` (11-14) in base form.

    Args:
        number: the base system.
        problem: the problem in base form (:func:`markercl.minimal.reduce_problem`).

    Returns:
        A :class:`~markercl.minimal.result.SolverResult`; ``details`` holds
        ``n_complex`` (distinct endpoints reached), ``n_paths``, ``attempts``,
        ``failed_paths`` and the complex endpoints ``x``. Status ``"ok"``,
        ``"no_real_root"`` (all solutions complex), ``"incomplete"`` (some
        paths failed along every route: the real solutions found are
        returned, others may be missing) or ``"invalid_input"``.
    """
    check_base_form(problem, number)
    data = base_data(problem)
    if not data.finite():
        return SolverResult(number, "invalid_input")
    f, P0, X0 = start_system(number)
    L = data.scale
    if not np.abs(data.q).max() > 1e-9 * L:
        # robot 2 never moved: C enters only through robot 2's bearings (two constraints at most in
        # these systems), so a rotation is free
        return SolverResult(number, "rotation_free", (), {"reason": "robot 2 did not move (all 2p_j = 0)"})
    inst = f.instance_data(
        u0=data.u[0],
        p=data.d[0] * data.u[0] / L if f.first == "p" else None,
        s=data.s / L,
        q=data.q / L,
        d=data.d / L,
        u=data.u,
        w=data.w,
    )
    P1 = f.parameters(inst).astype(complex)
    N = len(X0)
    best = None
    attempts = 0
    for gamma in GAMMAS[:3]:
        # one route for every path: along it, start solutions and target solutions correspond one to
        # one, so a path that failed or met another path's endpoint is tracked again along the SAME
        # route, more closely; only if that does not resolve it, all paths take another route
        X = np.array(X0, dtype=complex)
        ok = np.zeros(N, dtype=bool)
        tstop = np.zeros(N)
        todo = np.arange(N)
        for options in (_OPTIONS,) + _RETRY_OPTIONS:
            attempts += 1
            res = solve_parameter_homotopy(f.system, P0, X0[todo], P1, gamma, options)
            X[todo] = res.x
            tstop[todo] = res.t
            ok[todo] = res.status == SUCCESS
            todo = np.flatnonzero(~_isolated(X, ok))
            if len(todo) == 0:
                break
        score = N - len(todo)
        if best is None or score > best[0]:
            best = (score, X, ok, tstop, gamma)
        if len(todo) == 0:
            break
    _, X, ok, tstop, gamma = best
    if not ok.all():
        # endgame for paths that stopped close to the end (near a nearly singular solution, e.g. two
        # real solutions about to merge): Newton on the target from where they stopped. At a
        # near-double root Newton's updates stall at about eps / sigma_min (1e-9 for a Jacobian with
        # sigma_min / sigma_max ~ 1e-7), above the 1e-10 of a regular endpoint: accept ENDGAME_TOL
        # (the real polish and its residual check decide what is returned)
        late = np.flatnonzero(~ok & (tstop > 0.8))
        if len(late):
            H = _Homotopy(f.system, f.system.line_coefficients(P0, P1), gamma)
            xe, conv = newton(H, X[late], np.ones(len(late)), ENDGAME_TOL / 1e3, 30)
            X[late[conv]] = xe[conv]
            ok[late[conv]] = True
    # every endpoint reached is a candidate, coinciding ones too: two close solutions of the target
    # (a near-double root) coincide to the tolerance along every route, and one may be the truth
    Xok = X[ok]
    C, p = f.pose(Xok, P1)  # the chart's z are complex even for a real rotation: test the pose
    real = (np.abs(C.imag).max(axis=(1, 2)) <= REAL_TOL) & (
        np.abs(p.imag).max(axis=1) <= REAL_TOL * (1.0 + np.abs(p).max(axis=1))
    )
    sols = finalize(data, np.real(C[real]), np.real(p[real]) * L)
    details = {
        "n_complex": _n_distinct(Xok),
        "n_paths": N,
        "attempts": attempts,
        "failed_paths": int(N - ok.sum()),
        "x": Xok,
    }
    if not ok.all():
        status = "incomplete"
    elif not sols:
        status = "no_real_root"
    else:
        status = "ok"
    return SolverResult(number, status, sols, details)


def system14(problem: Problem) -> SolverResult:
    """System 14 (six distances) in base form, by homotopy (40 complex solutions)."""
    return solve_by_homotopy(14, problem)
