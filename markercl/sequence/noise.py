"""The motion prior's strength from the data (``--motion-noise auto``).

Under the white-noise-acceleration model a second difference of positions ``h`` seconds apart,
``d2 = p(t + h) - 2 p(t) + p(t - h)``, is Gaussian with variance ``(2/3) q h^3`` per axis (the
integral of the squared triangle kernel), plus the per-pair solutions' own noise
``var(t + h) + 4 var(t) + var(t - h)``; likewise for rotations (left increments in A's frame).
From the per-pair ``ok`` poses of consecutive, evenly spaced frames the estimate is

    q = median(|d2|^2 - noise) / 0.789 / (2 h^3)

(0.789: median over mean of a chi-square with 3 degrees of freedom), with ``h`` about
:data:`SPACING_S` (a whole number of frames). A real trajectory is smoother than white-noise
acceleration at short times, so ``q`` grows with ``h``; ``SPACING_S`` is the time scale of the
smoother's window (``docs/sequence.md`` has the study).
"""

from __future__ import annotations

import math

import numpy as np

from markercl.geometry import so3_log

__all__ = ["estimate_motion_noise", "SPACING_S", "MIN_SAMPLES"]

SPACING_S = 0.15  # seconds between the three poses of a second difference
MIN_SAMPLES = 10  # second differences needed for an estimate


def estimate_motion_noise(frames: list) -> tuple[float, float] | None:
    """``(angular, linear)`` acceleration noise densities (rad/s^2/sqrt(Hz), m/s^2/sqrt(Hz)) from
    the ``ok`` per-pair poses of ``frames`` (:class:`~markercl.pipeline.FrameResult`, in order), or
    ``None`` with fewer than :data:`MIN_SAMPLES` usable triples."""
    good = [
        r
        for r in frames
        if r.ok and r.timestamp is not None and r.covariance is not None and np.all(np.isfinite(r.covariance))
    ]
    if len(good) < 3:
        return None
    t = np.array([r.timestamp for r in good])
    dts = np.diff(t)
    dts = dts[dts > 0]
    if dts.size == 0:
        return None
    dt = float(np.median(dts))
    h = max(1, int(round(SPACING_S / dt)))
    H = h * dt
    by_time = {round(float(x) / dt): i for i, x in enumerate(t)}
    s_rot, s_pos = [], []
    for i, ti in enumerate(t):
        k = round(float(ti) / dt)
        a, b = by_time.get(k - h), by_time.get(k + h)
        if a is None or b is None:
            continue
        # evenly spaced within a tenth of the frame interval
        if abs((t[b] - ti) - H) > 0.1 * dt or abs((ti - t[a]) - H) > 0.1 * dt:
            continue
        ra, ri, rb = good[a], good[i], good[b]
        d2p = rb.t_ab - 2 * ri.t_ab + ra.t_ab
        d2r = so3_log(rb.R_ab @ ri.R_ab.T) - so3_log(ri.R_ab @ ra.R_ab.T)
        noise_p = sum(np.trace(r.covariance[3:, 3:]) * w for r, w in ((ra, 1), (ri, 4), (rb, 1)))
        noise_r = sum(np.trace(r.covariance[:3, :3]) * w for r, w in ((ra, 1), (ri, 4), (rb, 1)))
        s_pos.append(float(d2p @ d2p) - noise_p)
        s_rot.append(float(d2r @ d2r) - noise_r)
    if len(s_pos) < MIN_SAMPLES:
        return None
    scale = 1.0 / (0.789 * 2.0 * H**3)
    q_pos = max(float(np.median(s_pos)) * scale, 1e-6)
    q_rot = max(float(np.median(s_rot)) * scale, 1e-6)
    return math.sqrt(q_rot), math.sqrt(q_pos)
