"""Systems 11-14 by parameter homotopy from start solutions shipped with the package.

Systems 11 ``{b1; b3; d56; d78}``, 12 ``{b1; b4; d56; d78}``, 13 ``{b1; d34; d56;
d78; d9,10}`` and 14 (six distances, the forward kinematics of a general
Stewart-Gough platform) have no closed form in the paper (Section III: 14 was
solved numerically in [19], 11-13 were left open). Their measurement
equations (:mod:`markercl.minimal.formulation`) have 16, 16, 28 and 40 complex
solutions for generic data; ``scripts/zr_monodromy.py`` computed all of them
once, by monodromy, for one random complex instance per system, and
``markercl/minimal/data/zr_start.npz`` ships them (with the quaternion
chart). A problem is solved by moving those parameters to the problem's
(:func:`markercl.minimal.homotopy.solve_parameter_homotopy`), every path at
once; the endpoints are all the complex solutions of the problem.

Robustness: a path that fails (its step collapses near a near-singularity)
or that lands on another path's endpoint (path jumping) is tracked again
along another route (another ``gamma``), up to three times. Real endpoints
are polished by Newton's method on the measurement equations in real
arithmetic and kept only when the equations hold to
:data:`markercl.minimal.equations.RESIDUAL_TOL`
(:func:`markercl.minimal.equations.finalize`).
"""

from __future__ import annotations

from functools import cache
from importlib import resources

import numpy as np

from markercl.minimal._base import check_base_form
from markercl.minimal.equations import base_data, finalize
from markercl.minimal.formulation import Formulation, formulation
from markercl.minimal.homotopy import SUCCESS, TrackOptions, solve_parameter_homotopy
from markercl.minimal.problem import Problem
from markercl.minimal.result import SolverResult
from markercl.minimal.taxonomy import base_system

__all__ = ["HOMOTOPY_SYSTEMS", "start_system", "solve_by_homotopy", "system11", "system12", "system13", "system14"]

#: The base systems solved by homotopy, with their number of complex solutions (generic data).
HOMOTOPY_SYSTEMS = {11: 16, 12: 16, 13: 28, 14: 40}

#: The routes tried in turn: ``gamma`` of :func:`markercl.minimal.homotopy.track`.
GAMMAS = tuple(np.exp(1j * a) for a in (0.9, 2.3, -1.1, -2.6))
#: An endpoint is a candidate real solution when ``|Im C| <= REAL_TOL`` and ``|Im p| <= REAL_TOL (1 + |p|)``
#: (scaled units); Newton in real arithmetic then decides.
REAL_TOL = 1e-6
_OPTIONS = TrackOptions(predictor_tol=1e-4, h_max=0.5)


@cache
def _data() -> dict:
    with resources.files("markercl.minimal").joinpath("data/zr_start.npz").open("rb") as fh:
        with np.load(fh) as z:
            return {k: z[k] for k in z.files}


@cache
def start_system(number: int) -> tuple[Formulation, np.ndarray, np.ndarray]:
    """``(formulation, P0, X0)``: the shipped start instance of a homotopy system and all its solutions.

    Raises:
        KeyError: for a system without shipped start solutions.
    """
    if number not in HOMOTOPY_SYSTEMS:
        raise KeyError(f"System {number} is not solved by homotopy")
    z = _data()
    f = formulation(base_system(number).combination, z[f"s{number}_chart"])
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


def solve_by_homotopy(number: int, problem: Problem) -> SolverResult:
    """All real solutions of base system ``number`` (11-14) in base form.

    Args:
        number: the base system.
        problem: the problem in base form (:func:`markercl.minimal.reduce_problem`).

    Returns:
        A :class:`~markercl.minimal.result.SolverResult`; ``details`` holds
        ``n_complex`` (distinct endpoints reached), ``n_paths``, ``attempts``
        and the complex endpoints ``x``. Status ``"ok"``, ``"no_real_root"``
        (all solutions complex), ``"incomplete"`` (some paths failed even
        along other routes: the real solutions found are returned, others may
        be missing) or ``"invalid_input"``.
    """
    check_base_form(problem, number)
    data = base_data(problem)
    if not data.finite():
        return SolverResult(number, "invalid_input")
    f, P0, X0 = start_system(number)
    L = data.scale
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
    X = np.array(X0, dtype=complex)
    ok = np.zeros(N, dtype=bool)
    todo = np.arange(N)
    attempts = 0
    for gamma in GAMMAS:
        attempts += 1
        res = solve_parameter_homotopy(f.system, P0, X0[todo], P1, gamma, _OPTIONS)
        X[todo] = res.x
        ok[todo] = res.status == SUCCESS
        ok = _isolated(X, ok)
        todo = np.flatnonzero(~ok)
        if len(todo) == 0:
            break
    Xok = X[ok]
    C, p = f.pose(Xok, P1)  # the chart's z are complex even for a real rotation: test the pose
    real = (np.abs(C.imag).max(axis=(1, 2)) <= REAL_TOL) & (
        np.abs(p.imag).max(axis=1) <= REAL_TOL * (1.0 + np.abs(p).max(axis=1))
    )
    sols = finalize(data, np.real(C[real]), np.real(p[real]) * L)
    details = {"n_complex": int(ok.sum()), "n_paths": N, "attempts": attempts, "x": Xok}
    if ok.sum() < N:
        status = "incomplete"
    elif not sols:
        status = "no_real_root"
    else:
        status = "ok"
    return SolverResult(number, status, sols, details)


def system11(problem: Problem) -> SolverResult:
    """System 11 ``{b1; b3; d56; d78}`` in base form, by homotopy (16 complex solutions)."""
    return solve_by_homotopy(11, problem)


def system12(problem: Problem) -> SolverResult:
    """System 12 ``{b1; b4; d56; d78}`` in base form, by homotopy (16 complex solutions)."""
    return solve_by_homotopy(12, problem)


def system13(problem: Problem) -> SolverResult:
    """System 13 ``{b1; d34; d56; d78; d9,10}`` in base form, by homotopy (28 complex solutions)."""
    return solve_by_homotopy(13, problem)


def system14(problem: Problem) -> SolverResult:
    """System 14 (six distances) in base form, by homotopy (40 complex solutions)."""
    return solve_by_homotopy(14, problem)
