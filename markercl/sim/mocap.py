"""Simulated motion capture: rigid bodies on both rigs, seen by an OptiTrack-like system.

Model (``docs/conventions.md``, "Motion capture"):

* the mocap world ``W`` is the scene's world: ``y`` up, floor at ``y = 0``,
  different from rig A's camera frame;
* each rig carries a rigid body whose frame differs from its camera frame by
  a fixed transform ``T_x_bodyx``: the body's origin is the centroid of its
  3-4 markers (placed on and above the rod, so a few cm to ~15 cm from the
  camera centre, as Motive places it), its axes turned 10-40 degrees about a
  random axis from the camera's;
* the system samples ``T_w_bodyx(t) = T_w_x(t) T_x_bodyx`` at ``rate`` Hz
  with Gaussian position and orientation noise and a marker error column;
  tracking gaps (a few samples each) are left blank, as Motive does;
* the mocap clock starts the take at 0 s; ``t_mocap = t_camera + time_offset``
  (the convention of ``markercl evaluate --time-offset``, ``docs/conventions.md``);
  the take starts one second before the first frame and ends one second after
  the last.

So ``T_ab(t) = T_a_w T_w_bodyb(t) T_bodyb_b`` with ``T_a_w`` fixed when rig A
is static. :class:`MocapTruth` holds the true fixed transforms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markercl.geometry import (
    compose_poses,
    invert_pose,
    quat_xyzw_from_matrix,
    rotation_about_axis,
    so3_exp,
    transform_points,
)
from markercl.io.motive import MotiveBody

if TYPE_CHECKING:
    from collections.abc import Iterator

    from markercl.sim.scene import Trajectory

__all__ = [
    "RigidBodyMount",
    "MocapTruth",
    "random_mount",
    "simulate_mocap",
    "mocap_truth",
    "mocap_sample_count",
    "BODY_NAMES",
    "CHUNK",
]

BODY_NAMES = ("RigA", "RigB")
LEAD_S = 1.0  # take starts this long before the first frame and ends as long after the last


@dataclass(frozen=True, eq=False)
class RigidBodyMount:
    """A rigid body fixed on a rig.

    Attributes:
        R_x_body, t_x_body: the body frame in the rig's camera frame
            (``T_x_bodyx``), ``(3, 3)``, ``(3,)``.
        markers_body: ``(M, 3)`` marker positions in the body frame (centroid 0).
    """

    R_x_body: np.ndarray
    t_x_body: np.ndarray
    markers_body: np.ndarray


def random_mount(rng: np.random.Generator, n_markers: int = 4) -> RigidBodyMount:
    """Markers on and above the rod (rig frame: x along the rod, -y up), body at their centroid."""
    m_rig = np.stack(
        [
            rng.uniform(-0.35, 0.35, n_markers),
            rng.uniform(-0.14, -0.03, n_markers),
            rng.uniform(-0.10, 0.05, n_markers),
        ],
        axis=1,
    )
    t = m_rig.mean(axis=0)
    axis = rng.normal(size=3)
    angle = math.radians(rng.uniform(10.0, 40.0))
    R = rotation_about_axis(axis, angle)
    markers_body = (m_rig - t) @ R  # R^T (m - t) for each row
    return RigidBodyMount(R_x_body=R, t_x_body=t, markers_body=markers_body)


@dataclass(frozen=True, eq=False)
class MocapTruth:
    """The true fixed transforms of a simulation (4x4 homogeneous matrices).

    ``T_a_w`` is ``None`` when rig A moves (it is then not fixed).
    ``time_offset``: ``t_mocap = t_camera + time_offset`` (seconds).
    """

    T_a_w: np.ndarray | None
    T_bodyb_b: np.ndarray
    T_bodya_a: np.ndarray
    time_offset: float
    rate: float
    bodies: tuple = BODY_NAMES

    def to_dict(self) -> dict:
        """The truth as a plain dict, each transform as ``t``, ``quat_xyzw`` and a nested-list matrix."""

        def pose(T):
            if T is None:
                return None
            R, t = T[:3, :3], T[:3, 3]
            return {
                "t": [float(x) for x in t],
                "quat_xyzw": [float(x) for x in quat_xyzw_from_matrix(R)],
                "matrix": [[float(x) for x in row] for row in T],
            }

        def inv(T):
            if T is None:
                return None
            R, t = invert_pose(T[:3, :3], T[:3, 3])
            out = np.eye(4)
            out[:3, :3], out[:3, 3] = R, t
            return out

        return {
            "convention": "T_x_y maps frame-y coordinates into frame x (docs/conventions.md); "
            "T_ab(t) = T_a_w * T_w_bodyb(t) * T_bodyb_b; t_mocap = t_camera + time_offset_s",
            "world": "mocap world, y up, floor at y = 0",
            "bodies": {"A": self.bodies[0], "B": self.bodies[1]},
            "rate_hz": float(self.rate),
            "time_offset_s": float(self.time_offset),
            "T_a_w": pose(self.T_a_w),
            "T_bodyb_b": pose(self.T_bodyb_b),
            "T_bodya_a": pose(self.T_bodya_a),
            "T_w_a": pose(inv(self.T_a_w)),
            "T_b_bodyb": pose(inv(self.T_bodyb_b)),
            "T_a_bodya": pose(inv(self.T_bodya_a)),
        }


def _m4(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


CHUNK = 20000  # samples generated and written at a time (memory stays flat)


def _continue_sign(q: np.ndarray, prev: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
    """Flip signs of ``q (N, 4)`` to keep them continuous, starting from ``prev`` or a random sign."""
    if len(q) == 0:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    if prev is None:
        first = 1.0 if rng.random() < 0.5 else -1.0
    else:
        first = 1.0 if float(np.dot(q[0], prev)) >= 0 else -1.0
    flips = np.concatenate([[first], np.where(dots < 0, -1.0, 1.0)])
    return q * np.cumprod(flips)[:, None]


def _gaps(n: int, p: float, rng: np.random.Generator, carry: int = 0) -> tuple[np.ndarray, int]:
    """Untracked-sample mask ``(n,)``: gaps start with probability ``p`` and last 1 + Geometric(0.25) samples.

    ``carry`` samples of a gap begun in the previous chunk come first; returns
    the mask and the carry into the next chunk.
    """
    mask = np.zeros(n, dtype=bool)
    mask[:carry] = True
    out = max(carry - n, 0)
    if p <= 0 or n == 0:
        return mask, out
    starts = np.flatnonzero(rng.random(n) < p)
    lengths = rng.geometric(0.25, size=starts.size)
    for s, L in zip(starts, lengths):
        mask[s : s + L] = True
        out = max(out, s + L - n)
    return mask, out


def mocap_sample_count(frame_times: np.ndarray, rate: float, time_offset: float) -> int:
    """Samples of a take from mocap time 0 to one second after the last frame."""
    t_end = float(frame_times[-1]) + time_offset + LEAD_S
    return int(math.floor(t_end * rate + 1e-9)) + 1


def simulate_mocap(
    trajectory: Trajectory,
    mount_a: RigidBodyMount,
    mount_b: RigidBodyMount,
    *,
    frame_times: np.ndarray,
    rate: float,
    noise_m: float,
    noise_deg: float,
    dropout: float,
    time_offset: float,
    seed: int,
) -> Iterator[tuple[np.ndarray, list[MotiveBody]]]:
    """Sample both rigid bodies over the camera time span, chunk by chunk.

    Args:
        trajectory: a :class:`markercl.sim.scene.Trajectory` (``poses_at(t_camera)``).
        mount_a, mount_b: the rigid bodies on the rigs.
        frame_times: ``(N,)`` camera times of the frames.
        rate: samples per second; noise_m: position noise std (m);
        noise_deg: orientation noise std (deg, per axis, body frame);
        dropout: probability per sample that a tracking gap starts (per body).
        time_offset: ``t_mocap - t_camera`` (s).
        seed: chunk ``c`` of body ``i`` draws from ``default_rng([seed, 3, i, c])``.

    Yields:
        ``(times, bodies)``: mocap times (from 0 at the start of the take) and
        the two :class:`~markercl.io.motive.MotiveBody` (RigA, RigB), at most
        :data:`CHUNK` samples at a time, for
        :func:`markercl.io.motive.write_motive_csv_chunks`.
    """
    n = mocap_sample_count(frame_times, rate, time_offset)
    mounts = (mount_a, mount_b)
    prev_q = [None, None]
    carry = [0, 0]
    for c, k0 in enumerate(range(0, n, CHUNK)):
        k1 = min(k0 + CHUNK, n)
        t_mocap = np.arange(k0, k1) / rate
        R_wa, t_wa, R_wb, t_wb = trajectory.poses_at(t_mocap - time_offset)
        bodies = []
        for i, (R_w, t_w) in enumerate(((R_wa, t_wa), (R_wb, t_wb))):
            rng = np.random.default_rng([seed, 3, i, c])
            mount = mounts[i]
            m = k1 - k0
            R_wbody, t_wbody = compose_poses(R_w, t_w, mount.R_x_body, mount.t_x_body)
            dR = so3_exp(rng.normal(0.0, math.radians(noise_deg), size=(m, 3)))
            R_meas = R_wbody @ dR
            t_meas = t_wbody + rng.normal(0.0, noise_m, size=(m, 3))
            markers = transform_points(R_wbody[:, None], t_wbody[:, None], mount.markers_body[None])
            markers = markers + rng.normal(0.0, noise_m, size=markers.shape)
            untracked, carry[i] = _gaps(m, dropout, rng, carry[i])
            t_meas[untracked] = np.nan
            markers[untracked] = np.nan
            err = rng.uniform(0.0001, 0.0004, size=m)
            q = _continue_sign(quat_xyzw_from_matrix(R_meas), prev_q[i], rng)
            prev_q[i] = q[-1]
            bodies.append(
                MotiveBody(
                    name=BODY_NAMES[i], position=t_meas, quat_xyzw=q, markers=markers, mean_error=err, id=str(i + 1)
                )
            )
        yield t_mocap, bodies


def mocap_truth(
    trajectory: Trajectory,
    mount_a: RigidBodyMount,
    mount_b: RigidBodyMount,
    *,
    time_offset: float,
    rate: float,
    a_moving: bool,
) -> MocapTruth:
    """The true fixed transforms (``T_a_w`` from rig A's pose at the first frame; ``None`` if A moves)."""
    R_wa, t_wa, _, _ = trajectory.poses_at(np.array([trajectory.t0]))
    R_aw, t_aw = invert_pose(R_wa[0], t_wa[0])
    return MocapTruth(
        T_a_w=None if a_moving else _m4(R_aw, t_aw),
        T_bodyb_b=_m4(*invert_pose(mount_b.R_x_body, mount_b.t_x_body)),
        T_bodya_a=_m4(*invert_pose(mount_a.R_x_body, mount_a.t_x_body)),
        time_offset=time_offset,
        rate=rate,
    )
