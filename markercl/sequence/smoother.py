"""A fixed-lag smoother of the relative trajectory, on ``scipy.optimize.least_squares``.

The window holds the last ``lag + 1`` nodes (:mod:`markercl.sequence.model`), their LED pixel
observations, the motion prior between them, and a Gaussian prior on the oldest node that
summarises everything before the window. Each new frame adds a node and the whole window is
solved again (a sparse nonlinear least-squares problem: ``least_squares(method="trf")`` with the
analytic Jacobian as a ``scipy.sparse`` matrix, and a robust loss on the pixel residuals only).
When the window is longer than ``lag + 1`` nodes, the oldest node is emitted, with its marginal
covariance from the window's information matrix, and marginalised: the factors that touch it
(its prior, its pixels, its motion factor to the next node) are linearised at the current
estimate and their Gaussian on the next node (the Schur complement of a 24 x 24 information
matrix) becomes that node's prior. Memory and time per frame are bounded by the window.

Robust loss: Cauchy, ``rho(s) = c^2 log(1 + s / c^2)`` on each whitened pixel residual
component, ``c = robust_scale`` (3 standard deviations by default): a residual of 1 sigma keeps
90 % of its weight, a wrong blob 30 sigma away about 1 %. It is applied by iteratively
reweighted least squares (a few ``least_squares`` solves per frame with the weights of the
previous one, until they settle): ``least_squares``' own callable ``loss`` on the pixel rows
converged too slowly from a track's first, less accurate poses (measured while choosing).

This smoother is the fallback when GTSAM is not installed, and the reference the GTSAM one is
measured against (``scripts/study_sequence.py --backends``): same model, same answers, several
times slower (docs/sequence.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse
from scipy.optimize import least_squares

from markercl.geometry import so3_exp, so3_log
from markercl.rig import Rig
from markercl.sequence.model import (
    NODE_DIM,
    led_residuals,
    motion_residuals,
    retract,
    right_jacobian_inv,
)

__all__ = ["Observation", "SmoothedNode", "FixedLagSmoother", "DEFAULT_INITIAL_SIGMA"]

#: standard deviations of the prior on a new track's first node: rotation (rad), position (m),
#: angular velocity (rad/s), linear velocity (m/s); its pose comes from the per-pair solver
DEFAULT_INITIAL_SIGMA = (0.5, 1.0, 2.0, 3.0)
XTOL = FTOL = 1e-4  # least_squares' tolerances (relative step, relative cost change)
MAX_REWEIGHTS = 5  # robust reweighting rounds per frame at most
SETTLED = 0.05  # a weight (square root) that changes less than this ends the reweighting
INLIER_SIGMAS = 4.0  # an LED pixel whose whitened residual norm is within this counts as used


@dataclass(frozen=True)
class Observation:
    """One LED pixel: ``camera`` 0 (rig A's image, B's LED) or 1 (rig B's image, A's LED), ``marker``
    0 (L) or 1 (R), ``uv`` raw pixels, ``sigma`` px, ``time`` the image's own time (seconds)."""

    camera: int
    marker: int
    uv: np.ndarray
    sigma: float
    time: float


@dataclass
class SmoothedNode:
    """A node leaving the window: its key, time, state, covariance and its pixels' fit.

    ``covariance`` (12, 12) over ``[dtheta (right, B's frame), dp, dw, dv]``; ``inlier`` (M,)
    bool per observation (whitened residual norm within :data:`INLIER_SIGMAS`);
    ``residual_px`` the RMS pixel residual of the inliers.
    """

    key: object
    time: float
    R: np.ndarray
    p: np.ndarray
    w: np.ndarray
    v: np.ndarray
    covariance: np.ndarray
    observations: list[Observation]
    inlier: np.ndarray
    residual_px: float | None

    @property
    def n_inliers(self) -> int:
        """The number of LED observations the robust loss kept as inliers."""
        return int(np.sum(self.inlier))

    def pose_covariance_left(self) -> np.ndarray:
        """``(6, 6)`` covariance of ``(dtheta, dt)`` with a left rotation perturbation in A's frame
        (``R <- Exp(dtheta) R``), the per-pair solver's convention (:mod:`markercl.solver.refinement`)."""
        T = np.zeros((6, 6))
        T[:3, :3] = self.R
        T[3:, 3:] = np.eye(3)
        return T @ self.covariance[:6, :6] @ T.T


@dataclass
class _Prior:
    A: np.ndarray  # (12, 12)
    b: np.ndarray  # (12,)
    R: np.ndarray
    p: np.ndarray
    w: np.ndarray
    v: np.ndarray


@dataclass
class FixedLagSmoother:
    """The relative trajectory of one track (module docstring).

    Args:
        rig_a, rig_b: the rigs (cameras and LED positions).
        q_rot, q_pos: motion prior strength (:func:`markercl.sequence.model.motion_residuals`).
        lag: nodes kept after a node before it is emitted (its pose then uses ``lag`` later frames).
        robust_scale: Cauchy scale ``c`` in standard deviations of the pixel noise.
        initial_sigma: see :data:`DEFAULT_INITIAL_SIGMA`.
        max_nfev: least-squares evaluations per frame at most.
    """

    rig_a: Rig
    rig_b: Rig
    q_rot: float
    q_pos: float
    lag: int = 10
    robust_scale: float = 3.0
    initial_sigma: tuple = DEFAULT_INITIAL_SIGMA
    max_nfev: int = 20
    tr_solver: str = "lsmr"
    keys: list = field(default_factory=list)
    times: list = field(default_factory=list)
    obs: list = field(default_factory=list)
    nfev: int = 0  # evaluations so far (for the benchmarks)

    def __post_init__(self):
        self.R = np.zeros((0, 3, 3))
        self.p = np.zeros((0, 3))
        self.w = np.zeros((0, 3))
        self.v = np.zeros((0, 3))
        self.prior: _Prior | None = None
        self._H_factor = None
        self._n_at_factor = 0
        # the LEDs each camera sees: A's images show B's LEDs, B's images show A's
        self._markers = (np.asarray(self.rig_b.markers), np.asarray(self.rig_a.markers))

    # ------------------------------------------------------------ the window
    def __len__(self) -> int:
        return len(self.keys)

    @property
    def last_time(self) -> float | None:
        """The time of the newest node, seconds; None before the first."""
        return self.times[-1] if self.times else None

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(R_ab, t_ab)`` at time ``t`` from the newest node (constant velocity)."""
        d = t - self.times[-1]
        return self.R[-1] @ so3_exp(d * self.w[-1]), self.p[-1] + d * self.v[-1]

    def predicted_pixels(self, camera: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Predicted pixels ``(2, 2)`` of both LEDs in ``camera``'s image at time ``t`` and their
        covariances ``(2, 2, 2)`` (px^2) from the newest node's marginal and the motion prior."""
        k = len(self) - 1
        d = t - self.times[-1]
        pts = self._markers[camera]
        node = np.full(2, k)
        cam = self.rig_a.camera if camera == 0 else self.rig_b.camera
        pred, J = led_residuals(
            self.R, self.p, self.w, self.v, node, np.full(2, d), camera, pts, np.zeros((2, 2)), np.ones(2), cam, True
        )
        C = self._node_covariance(k)
        # motion noise over d on top of the node's uncertainty (position and rotation parts)
        Q = np.zeros((12, 12))
        ad = abs(d)
        Q[0:3, 0:3] = np.eye(3) * self.q_rot * ad**3 / 3
        Q[3:6, 3:6] = np.eye(3) * self.q_pos * ad**3 / 3
        C = C + Q
        return pred, J @ C @ np.swapaxes(J, 1, 2)

    def add(
        self,
        key: object,
        time: float,
        observations: list[Observation],
        pose: tuple[np.ndarray, np.ndarray] | None = None,
        velocity: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> list[SmoothedNode]:
        """Add a frame (a node at ``time``) with its LED pixels, solve the window, and return the
        nodes that leave it (at most one).

        Args:
            key: anything that names the frame (given back in :class:`SmoothedNode`).
            time: the node's time, seconds; later than the previous node's.
            observations: its LED pixels (each at its image's own time).
            pose: a starting pose (the per-pair solver's); the first node of a track needs one,
                later nodes start from the motion model's prediction when ``pose`` is ``None``.
            velocity: ``(w, v)`` the centre of the first node's velocity prior (default zero).

        Raises:
            ValueError: ``time`` not after the previous node; a first node without ``pose``.
        """
        if self.times and not time > self.times[-1]:
            raise ValueError(f"node time {time!r} is not after the previous node's {self.times[-1]!r}")
        if not self.times:
            if pose is None:
                raise ValueError("the first node of a track needs a starting pose")
            R0, p0 = np.asarray(pose[0], dtype=np.float64), np.asarray(pose[1], dtype=np.float64)
            w0, v0 = (np.zeros(3), np.zeros(3)) if velocity is None else (np.asarray(x, float) for x in velocity)
            s = np.repeat(np.asarray(self.initial_sigma, dtype=np.float64), 3)
            self.prior = _Prior(A=np.diag(1.0 / s), b=np.zeros(12), R=R0, p=p0, w=w0, v=v0)
        else:
            # a young track starts a node from the per-pair pose, an established one from its prediction
            R0, p0 = self.predict(time)
            w0, v0 = self.w[-1], self.v[-1]
            if pose is not None and len(self) < 3:
                R0, p0 = np.asarray(pose[0], dtype=np.float64), np.asarray(pose[1], dtype=np.float64)
        self.R = np.concatenate([self.R, R0[None]])
        self.p = np.concatenate([self.p, p0[None]])
        self.w = np.concatenate([self.w, np.asarray(w0, dtype=np.float64)[None]])
        self.v = np.concatenate([self.v, np.asarray(v0, dtype=np.float64)[None]])
        self.keys.append(key)
        self.times.append(float(time))
        self.obs.append(list(observations))
        self._solve()
        out = []
        while len(self) > self.lag + 1:
            out.append(self._emit_and_marginalize_first())
        return out

    def flush(self) -> list[SmoothedNode]:
        """Emit every node of the window (the track ends); the smoother is empty afterwards."""
        out = []
        if len(self):
            self._ensure_factor()
            for k in range(len(self)):
                out.append(self._smoothed(k))
        self.keys, self.times, self.obs = [], [], []
        self.__post_init__()
        return out

    # ------------------------------------------------------------ the problem
    def _flat_obs(self):
        """Observations of the window by camera: ``(node, time offset, points, uv, sigma, index)``
        arrays, ``index`` the observation's place in its node's list."""
        per = []
        for cam in (0, 1):
            node, dtime, mk, uv, sg, idx = [], [], [], [], [], []
            for k, ol in enumerate(self.obs):
                for j, o in enumerate(ol):
                    if o.camera == cam:
                        node.append(k)
                        dtime.append(o.time - self.times[k])
                        mk.append(o.marker)
                        uv.append(o.uv)
                        sg.append(o.sigma)
                        idx.append(j)
            n = len(node)
            per.append(
                (
                    np.asarray(node, dtype=np.int64),
                    np.asarray(dtime, dtype=np.float64),
                    self._markers[cam][np.asarray(mk, dtype=np.int64)] if n else np.zeros((0, 3)),
                    np.asarray(uv, dtype=np.float64).reshape(n, 2),
                    np.asarray(sg, dtype=np.float64),
                    np.asarray(idx, dtype=np.int64),
                )
            )
        return per

    def _evaluate(self, state, flat, jacobian: bool):
        """Residuals (prior 12, motion 12 per pair, pixels 2 per observation) and, with ``jacobian``,
        the Jacobian's values in the order of :meth:`_structure`."""
        R, p, w, v = state
        K = R.shape[0]
        pr = self.prior
        dphi = so3_log(pr.R.T @ R[0])
        e0 = np.concatenate([dphi, p[0] - pr.p, w[0] - pr.w, v[0] - pr.v])
        parts = [pr.A @ e0 + pr.b]
        vals = []
        if jacobian:
            D = np.eye(12)
            D[0:3, 0:3] = right_jacobian_inv(dphi)
            vals.append((pr.A @ D).ravel())
        if K > 1:
            dt = np.diff(np.asarray(self.times))
            res = motion_residuals(R, p, w, v, dt, self.q_rot, self.q_pos, jacobian=jacobian)
            parts.append((res[0] if jacobian else res).ravel())
            if jacobian:
                vals.append(np.concatenate([res[1][0], res[1][1]], axis=2).ravel())
        meas_start = 12 * K
        for cam, (node, dtime, pts, uv, sg, _idx) in enumerate(flat):
            if node.size == 0:
                continue
            c = self.rig_a.camera if cam == 0 else self.rig_b.camera
            res = led_residuals(R, p, w, v, node, dtime, cam, pts, uv, sg, c, jacobian=jacobian)
            r = res[0] if jacobian else res
            parts.append(np.where(np.isfinite(r), r, 1e3).ravel())  # an LED the pose puts out of its domain
            if jacobian:
                vals.append(np.nan_to_num(res[1]).ravel())
        f = np.concatenate(parts)
        if not jacobian:
            return f, meas_start
        return f, meas_start, np.concatenate(vals)

    def _structure(self, flat):
        """The Jacobian's sparsity (a CSR template) and the permutation from :meth:`_evaluate`'s
        value order to CSR order; fixed while the window does not change."""
        K = len(self)
        rows, cols = [], []
        rr, cc = np.meshgrid(np.arange(12), np.arange(12), indexing="ij")
        rows.append(rr.ravel())
        cols.append(cc.ravel())
        if K > 1:
            n = K - 1
            r = 12 + 12 * np.arange(n)[:, None, None] + np.arange(12)[None, :, None]
            c = 12 * np.arange(n)[:, None, None] + np.arange(24)[None, None, :]
            rows.append(np.broadcast_to(r, (n, 12, 24)).ravel())
            cols.append(np.broadcast_to(c, (n, 12, 24)).ravel())
        row0 = 12 * K
        for node, *_rest in flat:
            m = node.size
            if m == 0:
                continue
            r = row0 + 2 * np.arange(m)[:, None, None] + np.arange(2)[None, :, None]
            c = 12 * node[:, None, None] + np.arange(12)[None, None, :]
            rows.append(np.broadcast_to(r, (m, 2, 12)).ravel())
            cols.append(np.broadcast_to(c, (m, 2, 12)).ravel())
            row0 += 2 * m
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        order = np.lexsort((cols, rows))
        indptr = np.searchsorted(rows[order], np.arange(row0 + 1))
        return (row0, 12 * K), order, cols[order], indptr

    def _jacobian(self, structure, vals) -> scipy.sparse.csr_matrix:
        shape, order, indices, indptr = structure
        return scipy.sparse.csr_matrix((vals[order], indices, indptr), shape=shape)

    def _weights(self, f: np.ndarray, meas_start: int) -> np.ndarray:
        """Square roots of the Cauchy weights ``rho'(r^2) = 1 / (1 + r^2 / c^2)`` (1 for the priors)."""
        s = np.ones(f.size)
        s[meas_start:] = 1.0 / np.sqrt(1.0 + f[meas_start:] ** 2 / self.robust_scale**2)
        return s

    def _solve(self) -> None:
        """The window's robust estimate: iteratively reweighted least squares, each step a
        ``least_squares`` solve of the weighted problem (sparse Jacobian), until the weights settle."""
        flat = self._flat_obs()
        structure = self._structure(flat)
        K = len(self)
        f, meas_start = self._evaluate((self.R, self.p, self.w, self.v), flat, False)
        sw = self._weights(f, meas_start)
        for _ in range(MAX_REWEIGHTS):
            base = (self.R, self.p, self.w, self.v)
            cache = {}

            def fun(x, base=base, sw=sw, cache=cache):
                f, _ms, vals = self._evaluate(retract(*base, x), flat, True)
                cache["x"], cache["vals"] = x.copy(), vals
                return sw * f

            def jac(x, fun=fun, cache=cache, sw=sw):
                if "x" not in cache or not np.array_equal(cache["x"], x):
                    fun(x)
                J = self._jacobian(structure, cache["vals"])
                J = scipy.sparse.diags(sw) @ J
                return J.toarray() if self.tr_solver == "exact" else J

            res = least_squares(
                fun,
                np.zeros(NODE_DIM * K),
                jac=jac,
                method="trf",
                tr_solver=self.tr_solver,
                x_scale="jac",
                xtol=XTOL,
                ftol=FTOL,
                max_nfev=self.max_nfev,
            )
            self.nfev += res.nfev
            self.R, self.p, self.w, self.v = retract(*base, res.x)
            f, _ = self._evaluate((self.R, self.p, self.w, self.v), flat, False)
            sw_new = self._weights(f, meas_start)
            settled = np.max(np.abs(sw_new - sw)) < SETTLED
            sw = sw_new
            if settled:
                break
        self._H_factor = None  # the information matrix is rebuilt at the new estimate on demand

    # ------------------------------------------------------------ covariance and marginalisation
    def _weighted_system(self):
        """Residuals and Jacobian at the estimate, the pixel rows scaled by the square root of
        their Cauchy weight (iteratively reweighted least squares)."""
        flat = self._flat_obs()
        f, ms, vals = self._evaluate((self.R, self.p, self.w, self.v), flat, True)
        return f, self._weights(f, ms), self._jacobian(self._structure(flat), vals), ms, flat

    def _ensure_factor(self) -> None:
        if self._H_factor is not None and self._n_at_factor == len(self):
            return
        f, s, J, ms, flat = self._weighted_system()
        Jw = scipy.sparse.diags(s) @ J
        H = (Jw.T @ Jw).toarray()
        H = 0.5 * (H + H.T)
        self._H_factor = scipy.linalg.cho_factor(H + 1e-12 * np.trace(H) / H.shape[0] * np.eye(H.shape[0]))
        self._n_at_factor = len(self)
        self._sys = (f, s, J, ms, flat)

    def _node_covariance(self, k: int) -> np.ndarray:
        self._ensure_factor()
        n = 12 * len(self)
        E = np.zeros((n, 12))
        E[12 * k : 12 * k + 12] = np.eye(12)
        C = scipy.linalg.cho_solve(self._H_factor, E)[12 * k : 12 * k + 12]
        return 0.5 * (C + C.T)

    def _obs_fit(self, k: int):
        """Inlier flags and RMS pixel residual of node ``k``'s observations."""
        f, s, J, ms, flat = self._sys
        norms = np.zeros(len(self.obs[k]))
        row = ms
        for node, *_rest, idx in flat:
            for i in np.flatnonzero(node == k):
                norms[idx[i]] = np.linalg.norm(f[row + 2 * i : row + 2 * i + 2])
            row += 2 * node.size
        inl = norms <= INLIER_SIGMAS
        sig = np.array([o.sigma for o in self.obs[k]])
        rms = float(np.sqrt(np.mean((norms[inl] * sig[inl]) ** 2 / 2))) if inl.any() else None
        return inl, rms

    def _smoothed(self, k: int) -> SmoothedNode:
        inl, rms = self._obs_fit(k)
        return SmoothedNode(
            key=self.keys[k],
            time=self.times[k],
            R=self.R[k].copy(),
            p=self.p[k].copy(),
            w=self.w[k].copy(),
            v=self.v[k].copy(),
            covariance=self._node_covariance(k),
            observations=self.obs[k],
            inlier=inl,
            residual_px=rms,
        )

    def _emit_and_marginalize_first(self) -> SmoothedNode:
        self._ensure_factor()
        node = self._smoothed(0)
        f, s, J, ms, flat = self._sys
        # the rows that touch node 0: its prior (0:12), its motion factor to node 1 (12:24), its pixels
        pix_rows = []
        row = ms
        for node_idx, *_rest in flat:
            for i in np.flatnonzero(node_idx == 0):
                pix_rows += [row + 2 * i, row + 2 * i + 1]
            row += 2 * node_idx.size
        rows = np.concatenate([np.arange(24), np.asarray(pix_rows, dtype=np.int64)])
        Js = (scipy.sparse.diags(s[rows]) @ J[rows][:, :24]).toarray()
        rs = s[rows] * f[rows]
        H = Js.T @ Js
        g = Js.T @ rs
        H00, H01, H11 = H[:12, :12], H[:12, 12:], H[12:, 12:]
        c00 = scipy.linalg.cho_factor(H00 + 1e-12 * np.trace(H00) / 12 * np.eye(12))
        Hn = H11 - H01.T @ scipy.linalg.cho_solve(c00, H01)
        gn = g[12:] - H01.T @ scipy.linalg.cho_solve(c00, g[:12])
        Hn = 0.5 * (Hn + Hn.T) + 1e-12 * np.trace(Hn) / 12 * np.eye(12)
        L = np.linalg.cholesky(Hn)
        self.prior = _Prior(
            A=L.T,
            b=scipy.linalg.solve_triangular(L, gn, lower=True),
            R=self.R[1].copy(),
            p=self.p[1].copy(),
            w=self.w[1].copy(),
            v=self.v[1].copy(),
        )
        self.R, self.p, self.w, self.v = self.R[1:], self.p[1:], self.w[1:], self.v[1:]
        del self.keys[0], self.times[0], self.obs[0]
        self._H_factor = None
        return node
