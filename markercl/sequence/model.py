"""The sequence model: a relative trajectory with constant velocity, and LED pixels at their own times.

State of a node ``k`` at time ``tau_k`` (the frame pair's timestamp, rig A's image time): the
relative pose ``(R_k, p_k)`` of rig B in rig A (``X_a = R X_b + p``, ``docs/conventions.md``),
B's angular velocity ``w_k`` (rad/s, in B's frame) and B's linear velocity ``v_k`` (m/s, the
rate of ``p`` in A's frame). Around a node the motion is constant-velocity::

    R(tau_k + d) = R_k Exp(d w_k),        p(tau_k + d) = p_k + d v_k.

Perturbation (the 12 columns of a node in every Jacobian, and of the covariance):
``R <- R Exp(dtheta)`` (right, in B's frame), ``p <- p + dp``, ``w <- w + dw``, ``v <- v + dv``;
order ``[dtheta, dp, dw, dv]``.

**Motion prior** (white-noise-on-acceleration, "constant velocity", on ``SO(3) x R^3``): between
consecutive nodes, ``dt`` apart, the residuals ``[Log(R_k^T R_k+1) - dt w_k, w_k+1 - w_k]`` and
``[p_k+1 - p_k - dt v_k, v_k+1 - v_k]`` are zero-mean Gaussian with, per axis, covariance
``q [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` (``q_rot`` rad^2/s^3, ``q_pos`` m^2/s^3: the power
spectral densities of the angular and linear acceleration).

**LED pixels**: in rig A's image taken at ``t_a``, B's LED ``X_b`` appears at
``pi_A(R(t_a) X_b + p(t_a))``; in rig B's image at ``t_b``, A's LED ``X_a`` at
``pi_B(R(t_b)^T (X_a - p(t_b)))``: the measurement model of the per-pair refinement
(:mod:`markercl.solver.refinement`), evaluated at each image's own time.

Everything here is batched numpy (no Python loop over observations) and has analytic Jacobians,
checked against finite differences in the tests.
"""

from __future__ import annotations

import numpy as np

from markercl.camera import Camera
from markercl.geometry import skew, so3_exp, so3_log

__all__ = [
    "NODE_DIM",
    "right_jacobian",
    "right_jacobian_inv",
    "wnoa_sqrt_information",
    "motion_residuals",
    "led_residuals",
    "retract",
]

NODE_DIM = 12  # [dtheta, dp, dw, dv]


def right_jacobian(phi: np.ndarray) -> np.ndarray:
    """``J_r(phi)``: ``Exp(phi + d) ~ Exp(phi) Exp(J_r(phi) d)``. ``(..., 3) -> (..., 3, 3)``."""
    phi = np.asarray(phi, dtype=np.float64)
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ts - np.sin(ts)) / (ts * ts * ts))
    K = skew(phi)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def right_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """``J_r(phi)^-1``: ``Log(Exp(phi) Exp(d)) ~ phi + J_r^-1(phi) d``. ``(..., 3) -> (..., 3, 3)``."""
    phi = np.asarray(phi, dtype=np.float64)
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0 + th2 / 720.0, 1.0 / (ts * ts) - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    K = skew(phi)
    return np.eye(3) + 0.5 * K + c[..., None, None] * (K @ K)


def wnoa_sqrt_information(dt: np.ndarray, q: float) -> np.ndarray:
    """``(N, 2, 2)`` upper-triangular ``W`` with ``W^T W = Q(dt)^-1``, ``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``.

    Applied per axis to ``[position-like residual, velocity-like residual]``.
    """
    dt = np.asarray(dt, dtype=np.float64)
    # Q^-1 = (1/q) [[12/dt^3, -6/dt^2], [-6/dt^2, 4/dt]]; its Cholesky factor in closed form
    s = 1.0 / np.sqrt(q)
    W = np.zeros(dt.shape + (2, 2))
    W[..., 0, 0] = s * np.sqrt(12.0 / dt**3)
    W[..., 0, 1] = -s * np.sqrt(3.0 / dt)
    W[..., 1, 1] = s * np.sqrt(1.0 / dt)
    return W


def retract(
    R: np.ndarray, p: np.ndarray, w: np.ndarray, v: np.ndarray, delta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The nodes moved by ``delta (K, 12)``: ``R Exp(dtheta), p + dp, w + dw, v + dv``."""
    d = np.asarray(delta).reshape(-1, NODE_DIM)
    return R @ so3_exp(d[:, 0:3]), p + d[:, 3:6], w + d[:, 6:9], v + d[:, 9:12]


def motion_residuals(
    R: np.ndarray,
    p: np.ndarray,
    w: np.ndarray,
    v: np.ndarray,
    dt: np.ndarray,
    q_rot: float,
    q_pos: float,
    jacobian: bool = False,
) -> np.ndarray | tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Whitened motion-prior residuals between consecutive nodes ``k`` and ``k + 1``.

    Args:
        R, p, w, v: ``(K, 3, 3)``, ``(K, 3)`` x 3 the nodes.
        dt: ``(K - 1,)`` time from each node to the next, seconds (> 0).
        q_rot, q_pos: power spectral densities of the angular (rad^2/s^3) and linear (m^2/s^3)
            acceleration.
        jacobian: also return the Jacobians.

    Returns:
        ``r (K - 1, 12)``: per pair ``[rotation 3, angular velocity 3, position 3, velocity 3]``
        whitened; with ``jacobian``, ``(J_k, J_k1)`` each ``(K - 1, 12, 12)`` (rows as ``r``,
        columns the node's ``[dtheta, dp, dw, dv]``).
    """
    Rk, Rk1 = R[:-1], R[1:]
    dR = np.einsum("nji,njk->nik", Rk, Rk1)
    phi = so3_log(dR)
    d = dt[:, None]
    e_rot = phi - d * w[:-1]
    e_w = w[1:] - w[:-1]
    e_pos = p[1:] - p[:-1] - d * v[:-1]
    e_v = v[1:] - v[:-1]
    Wr = wnoa_sqrt_information(dt, q_rot)
    Wp = wnoa_sqrt_information(dt, q_pos)
    r = np.concatenate(
        [
            Wr[:, 0, 0, None] * e_rot + Wr[:, 0, 1, None] * e_w,
            Wr[:, 1, 1, None] * e_w,
            Wp[:, 0, 0, None] * e_pos + Wp[:, 0, 1, None] * e_v,
            Wp[:, 1, 1, None] * e_v,
        ],
        axis=1,
    )
    if not jacobian:
        return r
    n = dt.shape[0]
    I3 = np.broadcast_to(np.eye(3), (n, 3, 3))
    Jinv = right_jacobian_inv(phi)
    # unwhitened Jacobians of [e_rot, e_w, e_pos, e_v] (rows) w.r.t. [dtheta, dp, dw, dv] (columns)
    Ak = np.zeros((n, 12, 12))
    Ak1 = np.zeros((n, 12, 12))
    Ak[:, 0:3, 0:3] = -Jinv @ np.swapaxes(dR, 1, 2)
    Ak[:, 0:3, 6:9] = -d[:, :, None] * I3
    Ak[:, 3:6, 6:9] = -I3
    Ak[:, 6:9, 3:6] = -I3
    Ak[:, 6:9, 9:12] = -d[:, :, None] * I3
    Ak[:, 9:12, 9:12] = -I3
    Ak1[:, 0:3, 0:3] = Jinv
    Ak1[:, 3:6, 6:9] = I3
    Ak1[:, 6:9, 3:6] = I3
    Ak1[:, 9:12, 9:12] = I3
    # whitening as a (12, 12) block matrix per pair
    Wm = np.zeros((n, 12, 12))
    Wm[:, 0:3, 0:3] = Wr[:, 0, 0, None, None] * I3
    Wm[:, 0:3, 3:6] = Wr[:, 0, 1, None, None] * I3
    Wm[:, 3:6, 3:6] = Wr[:, 1, 1, None, None] * I3
    Wm[:, 6:9, 6:9] = Wp[:, 0, 0, None, None] * I3
    Wm[:, 6:9, 9:12] = Wp[:, 0, 1, None, None] * I3
    Wm[:, 9:12, 9:12] = Wp[:, 1, 1, None, None] * I3
    return r, (Wm @ Ak, Wm @ Ak1)


def led_residuals(
    R: np.ndarray,
    p: np.ndarray,
    w: np.ndarray,
    v: np.ndarray,
    node: np.ndarray,
    dtime: np.ndarray,
    camera: int,
    points: np.ndarray,
    uv: np.ndarray,
    sigma: np.ndarray,
    cam: Camera,
    jacobian: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Whitened pixel residuals of LED observations in one camera's images.

    Args:
        R, p, w, v: the nodes (``(K, 3, 3)``, ``(K, 3)`` x 3).
        node: ``(M,)`` int, the node each observation belongs to.
        dtime: ``(M,)`` the image's time minus its node's time, seconds.
        camera: 0 for rig A's images (points are B's LEDs in B's frame), 1 for rig B's (A's
            LEDs in A's frame).
        points: ``(M, 3)`` the LED seen, in its own rig's frame.
        uv: ``(M, 2)`` measured raw pixels; sigma: ``(M,)`` their standard deviation, px.
        cam: the observing camera.
        jacobian: also return ``(M, 2, 12)`` w.r.t. the observation's node.

    Returns:
        ``r (M, 2)`` = (predicted - measured) / sigma (NaN where the LED does not project),
        and with ``jacobian`` the Jacobian.
    """
    Rk, pk, wk, vk = R[node], p[node], w[node], v[node]
    d = dtime[:, None]
    phi = d * wk
    at_node = not np.any(dtime)  # every image at its node's time (rig A's, as a rule): E = I
    E = np.broadcast_to(np.eye(3), Rk.shape) if at_node else so3_exp(phi)
    pt = pk + d * vk
    if camera == 0:
        EX = np.einsum("nij,nj->ni", E, points)
        Y = np.einsum("nij,nj->ni", Rk, EX) + pt
    else:
        Z = points - pt
        RtZ = np.einsum("nji,nj->ni", Rk, Z)
        Y = np.einsum("nji,nj->ni", E, RtZ)
    if not jacobian:
        pred = cam.pixels_from_rays(Y)
        return (pred - uv) / sigma[:, None]
    pred, G = cam.pixels_from_rays(Y, jacobian=True)
    r = (pred - uv) / sigma[:, None]
    Jr = np.broadcast_to(np.eye(3), Rk.shape) if at_node else right_jacobian(phi)
    M = node.shape[0]
    D = np.zeros((M, 3, 12))  # dY / d[dtheta, dp, dw, dv]
    if camera == 0:
        D[:, :, 0:3] = -Rk @ skew(EX)
        D[:, :, 3:6] = np.eye(3)
        D[:, :, 6:9] = -(Rk @ E @ skew(points) @ Jr) * d[:, :, None]
        D[:, :, 9:12] = d[:, :, None] * np.eye(3)
    else:
        EtRt = np.einsum("nji,nkj->nik", E, Rk)  # E^T R^T
        D[:, :, 0:3] = np.einsum("nji,njk->nik", E, skew(RtZ))
        D[:, :, 3:6] = -EtRt
        D[:, :, 6:9] = (skew(Y) @ Jr) * d[:, :, None]
        D[:, :, 9:12] = -EtRt * d[:, :, None]
    J = (G @ D) / sigma[:, None, None]
    return r, J
