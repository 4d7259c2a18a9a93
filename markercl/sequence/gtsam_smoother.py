"""The same fixed-lag smoother on GTSAM's ``IncrementalFixedLagSmoother`` (iSAM2): the default.

The factors are those of :mod:`markercl.sequence.model` (the residuals and analytic Jacobians
that the scipy smoother uses), wrapped as ``gtsam.CustomFactor``: per node a ``Pose3`` key
``X(k)`` (``R_ab, t_ab``) and a 6-vector key ``V(k)`` ``[w (B's frame), v (A's frame)]``; per node
one factor of its LED pixels, each pixel with its own Cauchy weight (``robust_scale`` standard
deviations; what ``noiseModel.Robust`` would give one factor per LED: the same numbers, a quarter
of the Python calls); between consecutive nodes the white-noise-acceleration factor; a prior on a
track's first node. iSAM2
updates the solution incrementally and the smoother marginalises the nodes older than its lag,
so time and memory per frame are bounded. A node is emitted ``lag`` nodes after it was added,
with its joint marginal covariance.

GTSAM's ``Pose3`` perturbation is ``R <- R Exp(dw)``, ``t <- t + R dv`` (both in B's frame): the
model's Jacobian columns for ``dp`` are multiplied by ``R``, and covariances are turned back
into the model's ``[dtheta, dp, dw, dv]`` before they leave this module.

``gtsam`` (BSD) is an optional dependency: ``pip install "markercl[sequence]"``.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from markercl.errors import MarkerclError
from markercl.geometry import so3_exp
from markercl.rig import Rig
from markercl.sequence.model import led_residuals, motion_residuals
from markercl.sequence.smoother import DEFAULT_INITIAL_SIGMA, INLIER_SIGMAS, Observation, SmoothedNode

__all__ = ["GtsamSmoother", "gtsam_available"]


def gtsam_available() -> bool:
    """Whether the optional ``gtsam`` package can be imported."""
    try:
        import gtsam  # noqa: F401
    except ImportError:
        return False
    return True


def _gtsam():
    try:
        import gtsam
    except ImportError:
        raise MarkerclError(
            'the GTSAM smoother needs the optional package gtsam: pip install "markercl[sequence]" '
            "(or use --smoother scipy)"
        ) from None
    return gtsam


class GtsamSmoother:
    """Fixed-lag smoother of one track on GTSAM (see the module docstring and
    :class:`markercl.sequence.smoother.FixedLagSmoother`, whose interface this one shares).

    Args:
        rig_a, rig_b: the rigs.
        q_rot, q_pos: motion prior strength.
        lag: nodes after a node before it is emitted.
        robust_scale: Cauchy scale in standard deviations.
        initial_sigma: prior of a track's first node.
        max_gap: the longest time between two nodes of a track, s (sizes GTSAM's lag in time).
    """

    def __init__(
        self,
        rig_a: Rig,
        rig_b: Rig,
        q_rot: float,
        q_pos: float,
        lag: int = 10,
        robust_scale: float = 3.0,
        initial_sigma: tuple = DEFAULT_INITIAL_SIGMA,
        max_gap: float = 0.5,
    ) -> None:
        self.g = _gtsam()
        self.rig_a, self.rig_b = rig_a, rig_b
        self.q_rot, self.q_pos = q_rot, q_pos
        self.lag = int(lag)
        self.robust_scale = robust_scale
        self.initial_sigma = initial_sigma
        self.max_gap = max_gap
        self._markers = (np.asarray(rig_b.markers), np.asarray(rig_a.markers))
        self._cams = (rig_a.camera, rig_b.camera)
        self.nfev = 0
        self._reset()

    def _reset(self) -> None:
        g = self.g
        params = g.ISAM2Params()
        # relinearise whatever moved: a new node's pixels are linearised at its predicted pose, and
        # with the detector's small pixel sigmas the prediction's offset (tens of sigmas) would
        # leave them a tiny Cauchy weight, and the node a too large covariance, if kept
        params.relinearizeSkip = 1
        params.setRelinearizeThreshold(1e-5)
        # nodes stay in GTSAM's window until they are emitted (by count): before each update its
        # lag in time is set to cover the last lag + 1 intervals between nodes (see add)
        self.sm = g.IncrementalFixedLagSmoother((self.lag + 2) * self.max_gap, params)
        self._dts: deque = deque(maxlen=self.lag + 1)
        self.window: deque = deque()  # (index, key, time, observations)
        self.next_index = 0
        self.estimate = None
        self._last = None  # (R, p, w, v) of the newest node

    # ------------------------------------------------------------ the window
    def __len__(self) -> int:
        return len(self.window)

    @property
    def last_time(self) -> float | None:
        """The time of the newest node, seconds; None before the first."""
        return self.window[-1][2] if self.window else None

    def _state(self, values, k: int):
        T = values.atPose3(self._X(k))
        wv = values.atVector(self._V(k))
        return T.rotation().matrix(), np.asarray(T.translation()), np.asarray(wv[:3]), np.asarray(wv[3:])

    def _X(self, k):
        return self.g.symbol("x", k)

    def _V(self, k):
        return self.g.symbol("v", k)

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(R_ab, t_ab)`` at time ``t`` from the newest node (constant velocity)."""
        R, p, w, v = self._last
        d = t - self.window[-1][2]
        return R @ so3_exp(d * w), p + d * v

    def _node_covariance(self, k: int) -> np.ndarray:
        """``(12, 12)`` joint marginal of node ``k`` in the model's ``[dtheta, dp, dw, dv]``."""
        isam = self.sm.getISAM2()
        jm = isam.jointMarginalCovariance([self._X(k), self._V(k)])
        C = np.asarray(jm.fullMatrix())
        R = self.estimate.atPose3(self._X(k)).rotation().matrix()
        T = np.eye(12)
        T[3:6, 3:6] = R  # dp = R dv_body
        C = T @ C @ T.T
        return 0.5 * (C + C.T)

    def predicted_pixels(self, camera: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Predicted pixels ``(2, 2)`` of both LEDs in ``camera``'s image at time ``t`` and their
        covariances ``(2, 2, 2)`` (px^2)."""
        k = self.window[-1][0]
        d = t - self.window[-1][2]
        R, p, w, v = self._last
        pred, J = led_residuals(
            R[None],
            p[None],
            w[None],
            v[None],
            np.zeros(2, dtype=np.int64),
            np.full(2, d),
            camera,
            self._markers[camera],
            np.zeros((2, 2)),
            np.ones(2),
            self._cams[camera],
            True,
        )
        C = self._node_covariance(k)
        ad = abs(d)
        C[0:3, 0:3] += np.eye(3) * self.q_rot * ad**3 / 3
        C[3:6, 3:6] += np.eye(3) * self.q_pos * ad**3 / 3
        return pred, J @ C @ np.swapaxes(J, 1, 2)

    # ------------------------------------------------------------ factors
    def _pixels_factor(self, k: int, obs: list[Observation], t_node: float):
        """One factor for all of a node's LED pixels (one Python call per linearisation instead of one
        per LED): each pixel's residual whitened by its sigma and scaled by the square root of its
        Cauchy weight at the linearisation point, as ``noiseModel.Robust`` does per factor."""
        g = self.g
        groups = []
        for cam in (0, 1):
            idx = [i for i, o in enumerate(obs) if o.camera == cam]
            if not idx:
                continue
            groups.append(
                (
                    cam,
                    np.asarray(idx),
                    self._markers[cam][[obs[i].marker for i in idx]],
                    np.array([obs[i].uv for i in idx], dtype=np.float64).reshape(-1, 2),
                    np.array([obs[i].sigma for i in idx], dtype=np.float64),
                    np.array([obs[i].time - t_node for i in idx], dtype=np.float64),
                )
            )
        n = len(obs)
        c2 = self.robust_scale**2
        state = self._state
        cams = self._cams

        def err(this, values, H):
            R, p, w, v = state(values, k)
            st = (R[None], p[None], w[None], v[None])
            r = np.zeros((n, 2))
            J = np.zeros((n, 2, 12))
            for cam, idx, pts, uv, sg, dtime in groups:
                ri, Ji = led_residuals(*st, np.zeros(idx.size, np.int64), dtime, cam, pts, uv, sg, cams[cam], True)
                bad = ~np.all(np.isfinite(ri), axis=1)
                ri[bad], Ji[bad] = 1e3, 0.0
                r[idx], J[idx] = ri, Ji
            sw = 1.0 / np.sqrt(1.0 + np.sum(r * r, axis=1) / c2)  # sqrt of each pixel's Cauchy weight
            r = r * sw[:, None]
            J = J * sw[:, None, None]
            if H is not None:
                J = J.reshape(2 * n, 12)
                H[0] = np.hstack([J[:, 0:3], J[:, 3:6] @ R])
                H[1] = J[:, 6:12]
            return r.ravel()

        return g.CustomFactor(g.noiseModel.Unit.Create(2 * n), [self._X(k), self._V(k)], err)

    def _motion_factor(self, k0: int, k1: int, dt: float):
        g = self.g
        state = self._state
        q_rot, q_pos = self.q_rot, self.q_pos
        dts = np.array([dt])

        def err(this, values, H):
            a, b = state(values, k0), state(values, k1)
            st = tuple(np.stack([x, y]) for x, y in zip(a, b))
            r, (Jk, Jk1) = motion_residuals(*st, dts, q_rot, q_pos, True)
            if H is not None:
                for i, (J, R) in enumerate(((Jk[0], a[0]), (Jk1[0], b[0]))):
                    H[2 * i] = np.hstack([J[:, 0:3], J[:, 3:6] @ R])
                    H[2 * i + 1] = J[:, 6:12]
            return r[0]

        return g.CustomFactor(g.noiseModel.Unit.Create(12), [self._X(k0), self._V(k0), self._X(k1), self._V(k1)], err)

    # ------------------------------------------------------------ adding frames
    def add(
        self,
        key: object,
        time: float,
        observations: list[Observation],
        pose: tuple[np.ndarray, np.ndarray] | None = None,
        velocity: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> list[SmoothedNode]:
        """See :meth:`markercl.sequence.smoother.FixedLagSmoother.add`."""
        g = self.g
        if self.window and not time > self.window[-1][2]:
            raise ValueError(f"node time {time!r} is not after the previous node's {self.window[-1][2]!r}")
        k = self.next_index
        self.next_index += 1
        graph = g.NonlinearFactorGraph()
        init = g.Values()
        stamps = g.FixedLagSmootherKeyTimestampMap()
        if not self.window:
            if pose is None:
                raise ValueError("the first node of a track needs a starting pose")
            R0, p0 = np.asarray(pose[0], dtype=np.float64), np.asarray(pose[1], dtype=np.float64)
            w0, v0 = (np.zeros(3), np.zeros(3)) if velocity is None else (np.asarray(x, float) for x in velocity)
            s = self.initial_sigma
            graph.add(
                g.PriorFactorPose3(
                    self._X(k),
                    g.Pose3(g.Rot3(R0), p0),
                    g.noiseModel.Diagonal.Sigmas(np.array([s[0]] * 3 + [s[1]] * 3)),
                )
            )
            graph.add(
                g.PriorFactorVector(
                    self._V(k),
                    np.concatenate([w0, v0]),
                    g.noiseModel.Diagonal.Sigmas(np.array([s[2]] * 3 + [s[3]] * 3)),
                )
            )
        else:
            kp, _key, tp, _obs = self.window[-1]
            R0, p0 = self.predict(time)
            _R, _p, w0, v0 = self._last
            if pose is not None and len(self.window) < 3:
                R0, p0 = np.asarray(pose[0], dtype=np.float64), np.asarray(pose[1], dtype=np.float64)
            graph.add(self._motion_factor(kp, k, time - tp))
            self._dts.append(time - tp)
            self.sm.setSmootherLag((self.lag + 1.5) * max(self._dts))
        init.insert(self._X(k), g.Pose3(g.Rot3(R0), p0))
        init.insert(self._V(k), np.concatenate([w0, v0]))
        stamps.insert((self._X(k), time))
        stamps.insert((self._V(k), time))
        if observations:
            graph.add(self._pixels_factor(k, list(observations), time))
        self.window.append((k, key, float(time), list(observations)))
        self.sm.update(graph, init, stamps)
        self.nfev += 1
        self.estimate = self.sm.calculateEstimate()
        self._last = self._state(self.estimate, k)
        out = []
        while len(self.window) > self.lag + 1:
            out.append(self._smoothed(self.window.popleft()))
        return out

    def flush(self) -> list[SmoothedNode]:
        """Emit every node of the window (the track ends); the smoother is empty afterwards."""
        out = [self._smoothed(entry) for entry in self.window]
        self._reset()
        return out

    def _smoothed(self, entry) -> SmoothedNode:
        k, key, t, obs = entry
        R, p, w, v = self._state(self.estimate, k)
        norms = []
        for o in obs:
            r = led_residuals(
                R[None],
                p[None],
                w[None],
                v[None],
                np.zeros(1, np.int64),
                np.array([o.time - t]),
                o.camera,
                self._markers[o.camera][[o.marker]],
                np.asarray(o.uv, dtype=np.float64)[None],
                np.array([float(o.sigma)]),
                self._cams[o.camera],
            )[0]
            norms.append(float(np.linalg.norm(r)) if np.all(np.isfinite(r)) else np.inf)
        norms = np.asarray(norms)
        inl = norms <= INLIER_SIGMAS
        sig = np.array([o.sigma for o in obs])
        rms = float(np.sqrt(np.mean((norms[inl] * sig[inl]) ** 2 / 2))) if inl.any() else None
        return SmoothedNode(
            key=key,
            time=t,
            R=R,
            p=p,
            w=w,
            v=v,
            covariance=self._node_covariance(k),
            observations=obs,
            inlier=inl,
            residual_px=rms,
        )
