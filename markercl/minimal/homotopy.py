"""Parameter homotopy continuation: a path tracker, compiled (numba) or batched in numpy.

Used by the solvers of the systems without a closed form (Systems 11-14,
:mod:`markercl.minimal.homotopy_solvers`) and, offline, by
``scripts/zr_monodromy.py``, which computes their start solutions by
monodromy. Nothing here is specific to the Zhou-Roumeliotis problems.

A parameter homotopy moves the parameters of a square polynomial system
``F(x; P) = 0`` from a generic complex start ``P0``, whose solutions are known,
to the target ``P1``. Along the way the parameters are

    P(t) = P0 + s(t) (P1 - P0),    s(t) = t / (t + gamma (1 - t)),    t in [0, 1]

with a random complex ``gamma`` (the "gamma trick": for any ``gamma`` off the
real axis, the complex curve ``s(t)`` meets the discriminant locus of the
family with probability zero, so every start solution is joined to a target
solution, and every isolated target solution is reached by some path; a
different ``gamma`` is a different route).

Tracking (:func:`track`): per path, an adaptive step in ``t``; a fourth-order
Runge-Kutta predictor on the Davidenko equation ``F_x x' = -F_t``; Newton's
method as corrector, whose first correction estimates the predictor's error
and sets the next step (the 5th root of the ratio to a tolerance, halving on
a failure); at ``t = 1`` Newton on the target system to full precision. A
path fails when its step falls below ``h_min`` (it met a near-singularity),
and diverges when ``|x|`` exceeds ``x_max`` (a solution at infinity, which a
non-generic target can have). Each path keeps its own ``t`` and step.

Two implementations of the same tracker (``backend`` of :func:`track`): the
compiled one of :mod:`markercl.minimal._track_numba` (numba, the ``fast``
extra; path by path, System 14's 40 paths in about 20 ms), used when numba is
installed, and the numpy one (all paths advance together in batched array
operations; about 3 times slower, the cost being numpy's per-call overhead
for arrays of a few tens of rows). They take the same steps and reach the
same endpoints to rounding (tests/test_minimal_homotopy.py).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from markercl.minimal.polysys import CompiledSystem

__all__ = [
    "TrackOptions",
    "TrackResult",
    "track",
    "BACKEND",
    "solve_parameter_homotopy",
    "newton",
    "monodromy",
    "MonodromyResult",
    "RUNNING",
    "SUCCESS",
    "FAILED",
    "DIVERGED",
]

RUNNING, SUCCESS, FAILED, DIVERGED = 0, 1, 2, 3

try:  # the optional compiled tracker (the ``fast`` extra)
    from markercl.minimal._track_numba import track_paths as _numba_track
except ImportError:  # pragma: no cover - without numba
    _numba_track = None

#: The default backend of :func:`track`: ``"numba"`` when numba is installed (and the environment
#: variable ``MARKERCL_NUMBA`` is not ``0``), else ``"numpy"``.
BACKEND = "numba" if _numba_track is not None and os.environ.get("MARKERCL_NUMBA", "1") != "0" else "numpy"


@dataclass(frozen=True)
class TrackOptions:
    """Settings of :func:`track` (unknowns are assumed scaled to order 1).

    Attributes:
        h0: first step in ``t``.
        h_max: largest step.
        h_min: a path whose step falls below this has failed.
        predictor_tol: the wanted predictor error (the first Newton
            correction), relative to ``1 + |x|``.
        corrector_tol: a corrector has converged when its last update is below
            this, relative to ``1 + |x|``.
        stall_tol: a corrector whose updates stop contracting has still
            converged (to the precision the point allows) when they are below
            this, relative to ``1 + |x|``.
        max_corrector: Newton iterations per step.
        final_tol: Newton tolerance at ``t = 1``.
        max_final: Newton iterations at ``t = 1``.
        x_max: ``|x|`` beyond which a path has diverged.
        max_steps: attempted steps per path before it is declared failed.
    """

    h0: float = 0.05
    h_max: float = 0.25
    h_min: float = 1e-7
    predictor_tol: float = 1e-5
    corrector_tol: float = 1e-9
    stall_tol: float = 1e-7
    max_corrector: int = 3
    final_tol: float = 1e-13
    max_final: int = 8
    x_max: float = 1e7
    max_steps: int = 2000


@dataclass(frozen=True)
class TrackResult:
    """Endpoints ``x (N, n)`` complex, ``status (N,)`` (SUCCESS / FAILED / DIVERGED), steps taken ``(N,)``.

    ``t (N,)``: where each path stopped (1 for the successful ones).
    """

    x: np.ndarray
    status: np.ndarray
    steps: np.ndarray
    iterations: int
    t: np.ndarray | None = None


class _Homotopy:
    """``H(x, t) = sum_j s(t)^j A_j m(x)`` with ``s(t) = t / (t + gamma (1 - t))``.

    ``F = A(s) m`` and ``H_x = B(s) m`` with ``B`` the coefficients of the
    Jacobian in the same monomials (``dm_k/dx_i = e_ki m_{k - e_i}``): one
    batched product per block gives the coefficients of ``F`` (and so of
    ``H_t``) and of ``H_x`` in powers of ``s``.
    """

    def __init__(self, system: CompiledSystem, A: np.ndarray, gamma: complex):
        self.system = system
        D1, n, M = A.shape
        self.D = D1 - 1
        self.n = n
        # B[j, e, i, k'] = sum_k A[j, e, k] e_ki [k' = k - e_i]
        B = np.zeros((D1, n, n, M + 1), dtype=complex)
        idx, sc = system._d_idx, system._d_scale  # (M, n)
        for i in range(n):
            np.add.at(B[:, :, i, :], (slice(None), slice(None), idx[:, i]), A * sc[:, i])
        # F and dH/ds = sum_j j s^(j-1) A_j m from one product with [m, s m, ..., s^D m] (every monomial);
        # the Jacobian from one with the same powers times the monomials of lower degree only (the
        # first kJ, sorted by degree): half the arithmetic of a single product for a cubic system
        B = B[..., :M].reshape(D1, n * n, M)
        self.B = B
        used = np.flatnonzero(np.any(B != 0, axis=(0, 1)))
        self.kJ = int(used.max()) + 1 if len(used) else 1
        AD = np.zeros_like(A)  # AD[j] = (j + 1) A[j + 1]: the coefficients of dF/ds
        AD[:-1] = np.arange(1, D1)[:, None, None] * A[1:]
        self.AFD = np.ascontiguousarray(np.concatenate([A, AD], axis=1).transpose(0, 2, 1).reshape(D1 * M, 2 * n))
        self.BJ = np.ascontiguousarray(B[:, :, : self.kJ].transpose(0, 2, 1).reshape(D1 * self.kJ, n * n))
        self.gamma = complex(gamma)
        self.A = A

    def sparse(self) -> tuple[np.ndarray, ...]:
        """The homotopy for the compiled tracker: ``(parent, var, fc, fpos, jsrc, jscale, jpos, kJ)``.

        ``m[k] = m[parent[k]] x[var[k]]`` (``k >= 1``, in order) builds the
        monomials; the non-zero terms ``r`` of ``F`` have the coefficients
        ``c_r(s) = sum_j fc[j, r] s^j`` at the flat places ``fpos_r = e M + k``
        of the ``(n, M)`` coefficient matrix; the terms of ``H_x`` (flat
        index ``q = e n + i`` times ``kJ`` plus the monomial) are terms
        ``jsrc`` of ``F`` differentiated, ``c_{jsrc} jscale``, at ``jpos``.
        """
        sys_, n = self.system, self.n
        parent = np.zeros(sys_.M, dtype=np.int64)
        var = np.zeros(sys_.M, dtype=np.int64)
        for dest, parents, vars_ in sys_._layers:
            ks = np.arange(sys_.M)[dest]
            if parents is None:  # m[k] = x_k = m[0] x_k
                parent[ks], var[ks] = 0, np.arange(n)
            else:
                parent[ks], var[ks] = parents, vars_
        fe, fk = np.nonzero(np.any(self.A != 0, axis=0))  # row-major: sorted by row
        fc = np.ascontiguousarray(self.A[:, fe, fk])
        je, jk = np.nonzero(np.any(self.B != 0, axis=0))
        # each Jacobian term is one term of F differentiated: c_J = c_F[jsrc] * jscale
        # (dm_k/dx_i = E_ki m[d_idx[k, i]]): the term (e, k) of F gives the terms (e n + i, d_idx[k, i])
        e_, i_ = np.divmod(je, n)
        dmap = np.full((n, sys_.M + 1), -1, dtype=np.int64)  # dmap[i, k'] = k with d_idx[k, i] = k'
        for i in range(n):
            ks = np.flatnonzero(sys_._d_scale[:, i] > 0)
            dmap[i, sys_._d_idx[ks, i]] = ks
        k_ = dmap[i_, jk]
        term = np.full((n, sys_.M), -1, dtype=np.int64)
        term[fe, fk] = np.arange(len(fe))
        jsrc = term[e_, k_]
        jscale = sys_._d_scale[k_, i_]
        fpos = (fe * sys_.M + fk).astype(np.int64)  # places in the dense (n, M) and (n n, kJ) arrays
        jpos = (je * self.kJ + jk).astype(np.int64)
        return parent, var, fc, fpos, jsrc.astype(np.int64), jscale, jpos, self.kJ

    def evaluate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``F (N, n)``, ``J (N, n, n)``, ``H_t (N, n)`` at points ``x (N, n)``, times ``t (N,)``.

        Two products, ``[m, s m, s^2 m, ...] [A_j; ...]`` (``F`` and ``dF/ds``
        side by side) and the same with the monomials of lower degree and the
        ``B_j`` (``H_x``): a dozen array operations in all (for a few tens of
        paths the cost is numpy's per-call overhead and these two products).
        """
        sys_ = self.system
        N, n, M, kJ = x.shape[0], self.n, sys_.M, self.kJ
        den = (self.gamma + (1.0 - self.gamma) * t)[:, None]  # s = t / (t + gamma (1 - t))
        s = t[:, None] / den
        m = sys_.monomials(x)[:, :M]
        powers = [m]
        for _ in range(self.D):
            powers.append(powers[-1] * s)
        FD = np.concatenate(powers, axis=1) @ self.AFD  # (F, dF/ds)
        J = np.concatenate([p[:, :kJ] for p in powers], axis=1) @ self.BJ
        return FD[:, :n], J.reshape(N, n, n), FD[:, n:] * (self.gamma / (den * den))


try:  # numpy's own batched LAPACK solver without the per-call checks of np.linalg.solve (a third faster)
    from numpy.linalg import _umath_linalg

    def _raw_solve(J, B):
        return _umath_linalg.solve(J, B, signature="DD->D")

    _raw_solve(np.eye(2, dtype=complex)[None], np.ones((1, 2, 1), complex))
except Exception:  # pragma: no cover - another numpy layout
    _raw_solve = None


def _solve(J, b):
    """Batched ``J^{-1} b`` for ``b (N, n)`` or ``(N, n, k)``; a singular matrix gives nan/inf (its path stops)."""
    vec = b.ndim == 2
    B = b[..., None] if vec else b
    if J.dtype != complex:
        J = J.astype(complex)
    if B.dtype != complex:
        B = B.astype(complex)
    if _raw_solve is not None:
        with np.errstate(all="ignore"):
            out = _raw_solve(J, B)
    else:
        try:
            out = np.linalg.solve(J, B)
        except np.linalg.LinAlgError:
            out = np.empty_like(B)
            for i in range(len(B)):
                try:
                    out[i] = np.linalg.solve(J[i], B[i])
                except np.linalg.LinAlgError:
                    out[i] = np.inf
    return out[..., 0] if vec else out


def _norm(v):
    return np.sqrt(np.sum(v.real**2 + v.imag**2, axis=-1))


def track(
    system: CompiledSystem,
    A: np.ndarray,
    x0: np.ndarray,
    gamma: complex = 1.0,
    options: TrackOptions = TrackOptions(),
    backend: str | None = None,
) -> TrackResult:
    """Track the paths of ``H(x, t) = sum_j s(t)^j A_j m(x)`` from ``t = 0`` (solutions ``x0``) to ``t = 1``.

    Predictor: classical fourth-order Runge-Kutta on ``x' = -H_x^{-1} H_t``
    (its first stage, the tangent at the current point, comes from the last
    corrector iteration: one solve with two right-hand sides).
    Corrector: Newton at the new ``t``, at most ``max_corrector`` iterations,
    which must contract; its first correction is the predictor's error and
    sets the next step (``h <- h (tol / err)^(1/5)``, within a factor 1/4..2).
    All paths are advanced together (finished ones are masked): for the few
    tens of paths of a minimal problem the cost is numpy's per-call overhead,
    not arithmetic.

    Args:
        system: the compiled system (monomials, unknowns).
        A: ``(D + 1, n, M)`` complex, the coefficient matrix as a polynomial in
            ``s`` (:meth:`CompiledSystem.line_coefficients`).
        x0: ``(N, n)`` complex start solutions (solutions at ``s = 0``).
        gamma: the complex constant of ``s(t)``; 1 gives ``s = t``.
        options: step control.
        backend: ``"numba"`` (the compiled tracker of
            :mod:`markercl.minimal._track_numba`, the same algorithm path by
            path, ~20 times faster), ``"numpy"`` (all paths at once in numpy)
            or None: :data:`BACKEND` (numba when it is installed, the ``fast``
            extra, unless ``MARKERCL_NUMBA=0`` is set).

    Returns:
        A :class:`TrackResult`; endpoints of failed or diverged paths are where they stopped.

    Raises:
        ValueError: for an unknown backend, or ``"numba"`` without numba.
    """
    H = _Homotopy(system, np.asarray(A, dtype=complex), gamma)
    backend = BACKEND if backend is None else backend
    if backend == "numba":
        if _numba_track is None:
            raise ValueError("the numba backend needs numba (pip install 'markercl[fast]')")
        return _track_compiled(H, np.asarray(x0, dtype=complex), options)
    if backend != "numpy":
        raise ValueError(f"unknown backend {backend!r} (numba or numpy)")
    return _track_numpy(H, x0, options)


def _track_compiled(H: _Homotopy, x0: np.ndarray, o: TrackOptions) -> TrackResult:
    X, status, steps, T = _numba_track(
        np.ascontiguousarray(x0),
        H.gamma,
        *H.sparse(),
        float(o.h0),
        float(o.h_max),
        float(o.h_min),
        float(o.predictor_tol),
        float(o.corrector_tol),
        float(o.stall_tol),
        int(o.max_corrector),
        float(o.final_tol),
        int(o.max_final),
        float(o.x_max),
        int(o.max_steps),
    )
    return TrackResult(X, status, steps, int(steps.max()) if len(steps) else 0, T)


def _track_numpy(H: _Homotopy, x0: np.ndarray, o: TrackOptions) -> TrackResult:
    """:func:`track` in numpy: every path at once (finished ones are dropped as they accumulate)."""
    X = np.array(x0, dtype=complex)
    N, n = X.shape
    status = np.zeros(N, dtype=np.int64)
    steps = np.zeros(N, dtype=np.int64)
    T = np.zeros(N)
    iterations = 0
    with np.errstate(all="ignore"):
        # the working set: the paths still running, compacted when half of them have stopped
        W = np.arange(N)
        x, t, h = X.copy(), np.zeros(N), np.full(N, o.h0)
        _, J, Ht = H.evaluate(x, t)
        v = -_solve(J, Ht)  # the tangent at the current point (RK4's first stage)
        st = np.zeros(N, dtype=np.int64)
        nst = np.zeros(N, dtype=np.int64)
        while True:
            run = st == RUNNING
            nrun = int(np.count_nonzero(run))
            if nrun == 0:
                break
            if nrun <= len(W) // 2:
                X[W], status[W], steps[W], T[W] = x, st, nst, t
                keep = np.flatnonzero(run)
                W, x, t, h, v, st, nst = W[keep], x[keep], t[keep], h[keep], v[keep], st[keep], nst[keep]
                run = np.ones(len(W), dtype=bool)
            iterations += 1
            nst += run
            t1 = np.where(run, np.minimum(t + h, 1.0), t)
            dt = t1 - t
            hh = dt[:, None]
            tm = t + 0.5 * dt
            k1 = v
            _, J, Ht = H.evaluate(x + 0.5 * hh * k1, tm)
            k2 = -_solve(J, Ht)
            _, J, Ht = H.evaluate(x + 0.5 * hh * k2, tm)
            k3 = -_solve(J, Ht)
            _, J, Ht = H.evaluate(x + hh * k3, t1)
            k4 = -_solve(J, Ht)
            xp = x + hh / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            scale = 1.0 + _norm(xp)
            ok = run & np.isfinite(xp).all(axis=1)
            xc = np.where(ok[:, None], xp, x)
            conv = ~ok
            last = np.full(len(W), np.inf)
            first = None
            vc = v
            for it in range(o.max_corrector):
                F, J, Ht = H.evaluate(xc, t1)
                sol = _solve(J, -np.stack([F, Ht], axis=-1))
                dx = sol[..., 0]
                nd = _norm(dx)
                if it == 0:
                    first = nd
                todo = ok & ~conv
                if it > 0:
                    # a corrector that does not contract is off the path, unless it stalls at the
                    # precision floor (far from the origin rounding limits the corrections)
                    stalled = todo & ~(nd <= 0.5 * last)
                    floor = stalled & (last <= o.stall_tol * scale)
                    conv |= floor
                    ok &= ~(stalled & ~floor)
                    todo &= ~floor
                good = np.isfinite(nd)
                ok &= good | conv
                upd = ok & todo
                xc = np.where(upd[:, None], xc + dx, xc)
                vc = np.where(upd[:, None], sol[..., 1], vc)
                last = np.where(upd, nd, last)
                conv |= upd & (nd <= o.corrector_tol * scale)
                if conv.all():
                    break
            ok &= conv & run
            err = first / (o.predictor_tol * scale)
            factor = np.clip(0.9 * np.maximum(err, 1e-300) ** -0.2, 0.25, 2.0)
            factor = np.where(np.isfinite(factor), factor, 0.25)
            rej = run & ~ok
            x = np.where(ok[:, None], xc, x)
            v = np.where(ok[:, None], vc, v)
            t = np.where(ok, t1, t)
            h = np.where(ok, np.minimum(dt * factor, o.h_max), np.where(rej, dt * np.minimum(0.5, factor), h))
            st[ok & (t >= 1.0)] = SUCCESS
            st[ok & (_norm(x) > o.x_max)] = DIVERGED
            st[rej & (h < o.h_min)] = FAILED
            st[(st == RUNNING) & (nst >= o.max_steps)] = FAILED
        X[W], status[W], steps[W], T[W] = x, st, nst, t
        # Newton at t = 1 on the target system
        fin = np.flatnonzero(status == SUCCESS)
        if len(fin):
            X[fin], conv = newton(H, X[fin], np.ones(len(fin)), o.final_tol, o.max_final)
            status[fin[~conv]] = FAILED
    return TrackResult(X, status, steps, iterations, T)


def newton(H: _Homotopy, x: np.ndarray, t: np.ndarray, tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """Newton on ``H(., t)`` from ``x (N, n)``; returns ``(x, converged (N,))``."""
    x = x.copy()
    conv = np.zeros(len(x), dtype=bool)
    last = np.full(len(x), np.inf)
    for _ in range(max_iter):
        F, J, _ = H.evaluate(x, t)
        dx = -_solve(J, F)
        nd = _norm(dx)
        good = np.isfinite(nd)
        x = x + np.where(good[:, None], dx, 0.0)
        scale = 1.0 + _norm(x)
        conv = good & (nd <= tol * scale)
        if np.all(conv | ~good | (nd >= last)):
            break
        last = nd
    # accept a slightly looser tolerance when Newton stalls at rounding level
    conv |= np.isfinite(nd) & (nd <= 1e3 * tol * scale)
    return x, conv


def solve_parameter_homotopy(
    system: CompiledSystem,
    P0: np.ndarray,
    X0: np.ndarray,
    P1: np.ndarray,
    gamma: complex,
    options: TrackOptions = TrackOptions(),
    backend: str | None = None,
) -> TrackResult:
    """All paths from the start solutions ``X0`` at parameters ``P0`` to the target ``P1`` (:func:`track`)."""
    A = system.line_coefficients(np.asarray(P0, complex), np.asarray(P1, complex))
    return track(system, A, X0, gamma, options, backend)


# --------------------------------------------------------------------------- monodromy (offline)


@dataclass(frozen=True)
class MonodromyResult:
    """Solutions ``X (N, n)`` at ``P0``, and the history: solutions known after each loop."""

    X: np.ndarray
    history: list
    loops: int


def _distinct(X, tol=1e-8):
    """Indices of the distinct rows of ``X`` (relative tolerance)."""
    keep = []
    for i in range(len(X)):
        if all(np.linalg.norm(X[i] - X[j]) > tol * (1 + np.linalg.norm(X[i])) for j in keep):
            keep.append(i)
    return keep


def monodromy(
    system: CompiledSystem,
    P0: np.ndarray,
    x0: np.ndarray,
    rng: np.random.Generator,
    stop_after: int = 20,
    max_loops: int = 500,
    options: TrackOptions = TrackOptions(),
    param_scale: float = 1.0,
) -> MonodromyResult:
    """Solutions of ``F(x; P0) = 0`` by monodromy, from one known solution ``x0``.

    Each loop goes ``P0 -> Pa -> Pb -> P0`` along straight segments through two
    random complex parameter points and moves every known solution around it;
    endpoints not yet known are added. The monodromy group of an irreducible
    family acts transitively on the solutions, so the loops find every
    solution of the component of ``x0``; the search stops after
    ``stop_after`` consecutive loops without a new solution.
    """
    X = np.array(x0, dtype=complex).reshape(1, -1)
    history = [1]
    quiet = 0
    loops = 0
    n_p = len(P0)
    while quiet < stop_after and loops < max_loops:
        loops += 1
        Pa = param_scale * (rng.standard_normal(n_p) + 1j * rng.standard_normal(n_p)) / np.sqrt(2)
        Pb = param_scale * (rng.standard_normal(n_p) + 1j * rng.standard_normal(n_p)) / np.sqrt(2)
        Y = X
        alive = np.ones(len(Y), dtype=bool)
        for Ps, Pe in ((P0, Pa), (Pa, Pb), (Pb, P0)):
            res = solve_parameter_homotopy(system, Ps, Y, Pe, 1.0, options)
            alive &= res.status == SUCCESS
            Y = res.x
        new = 0
        for y in Y[alive]:
            if np.all(np.linalg.norm(X - y, axis=1) > 1e-7 * (1 + np.linalg.norm(y))):
                X = np.vstack([X, y])
                new += 1
        quiet = 0 if new else quiet + 1
        history.append(len(X))
    return MonodromyResult(X, history, loops)
