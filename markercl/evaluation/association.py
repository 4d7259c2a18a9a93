"""Time association of estimates with motion-capture samples, and clock-offset estimation.

The estimates' ``timestamp`` (seconds, the POSES file's clock) plus a time
offset is the mocap time: ``t_mocap = t_poses + time_offset_s``. For each
estimate the mocap pose ``M(t)`` (``docs/conventions.md``, "Motion capture") is

* ``nearest``: the tracked mocap sample nearest in time, if within
  ``tolerance_s``;
* ``interpolate`` (default): linear in position and slerp in rotation between
  the two tracked samples around ``t``, each within ``tolerance_s`` of ``t``
  (so a tracking gap is never bridged).

Estimates that get no mocap pose are counted with a reason (status not ok,
no timestamp, before/after the take, body not tracked, no sample within the
tolerance). With rig A's body tracked too, ``M(t) = T_w_bodya(t)^-1 T_w_bodyb(t)``,
both bodies sampled at ``t``.

:func:`estimate_time_offset` finds the clock offset from the data alone: the
angle of the relative rotation between two estimates, ``angle(R_ab(t_i)^T
R_ab(t_j))``, equals the angle of ``R_M(t_i)^T R_M(t_j)`` whatever the two fixed
unknowns ``X`` and ``Y`` are (``R_ab = R_X R_M R_Y`` makes them conjugate), so
the offset that best matches these angles is the offset between the clocks.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from markercl.errors import GeometryError, MocapFormatError
from markercl.geometry import matrix_from_quat_xyzw, rotation_distance
from markercl.io.mocap import BodyTrajectory, make_trajectory
from markercl.io.poses import PoseTable

__all__ = [
    "Association",
    "TimeOffsetEstimate",
    "associate",
    "mocap_poses_at",
    "kernel_sample",
    "sample_trajectory",
    "relative_trajectory",
    "estimate_time_offset",
    "slerp",
    "ASSOCIATION_MODES",
    "REASON_OK",
]

ASSOCIATION_MODES = ("interpolate", "nearest")
REASON_OK = "associated"
R_BEFORE = "before the mocap take"
R_AFTER = "after the mocap take"
R_NO_TIME = "no timestamp"


@dataclass(frozen=True, eq=False)
class Association:
    """Which estimates got a mocap pose ``M(t)``, and why the others did not.

    Attributes:
        mode: ``interpolate``, ``nearest`` or ``space`` (after alignment, by position).
        tolerance_s: the time tolerance used (NaN for ``space``).
        time_offset_s: ``t_mocap = t_poses + time_offset_s``.
        n_rows: rows in the POSES file.
        index: ``(K,)`` row indices of the associated estimates, increasing.
        mocap_time_s: ``(K,)`` the mocap times they were matched to.
        R_ref_bodyb: ``(K, 3, 3)`` and ``t_ref_bodyb`` ``(K, 3)``: ``M(t)``, rig B's
            body in the reference frame (mocap world, or rig A's body).
        reasons: ``(n_rows,)`` ``"associated"`` or why not.
    """

    mode: str
    tolerance_s: float
    time_offset_s: float
    n_rows: int
    index: np.ndarray
    mocap_time_s: np.ndarray
    R_ref_bodyb: np.ndarray
    t_ref_bodyb: np.ndarray
    reasons: tuple

    @property
    def n_associated(self) -> int:
        """Rows that got a mocap pose."""
        return int(self.index.shape[0])

    @property
    def counts(self) -> dict:
        """Rows per reason, ``"associated"`` first, then by decreasing count."""
        c = Counter(self.reasons)
        out = {REASON_OK: c.pop(REASON_OK, 0)}
        out.update(dict(c.most_common()))
        return out

    def to_dict(self) -> dict:
        """The content of ``metrics.json``'s ``association``: mode, tolerance, offset, counts with reasons."""
        not_assoc = {k: v for k, v in self.counts.items() if k != REASON_OK}
        return {
            "mode": self.mode,
            "tolerance_s": None if math.isnan(self.tolerance_s) else self.tolerance_s,
            "time_offset_s": self.time_offset_s,
            "n_rows": self.n_rows,
            "n_associated": self.n_associated,
            "not_associated": not_assoc,
        }


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (xyzw), shortest arc.

    Args:
        q0, q1: ``(K, 4)`` unit quaternions.
        u: ``(K,)`` fractions; ``u = 0`` gives ``q0``, ``u = 1`` gives ``±q1``.

    Returns:
        ``(K, 4)`` unit quaternions.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.clip(np.abs(d), 0.0, 1.0)
    theta = np.arccos(d)
    s = np.sin(theta)
    small = s < 1e-9
    s_safe = np.where(small, 1.0, s)
    w0 = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / s_safe)
    w1 = np.where(small, u, np.sin(u * theta) / s_safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@dataclass(frozen=True, eq=False)
class _Sampled:
    t: np.ndarray  # (K, 3)
    q: np.ndarray  # (K, 4)
    time: np.ndarray  # (K,) mocap time matched (the query time when interpolated)
    ok: np.ndarray  # (K,)
    reason: np.ndarray  # (K,) object


def sample_trajectory(
    traj: BodyTrajectory,
    times: np.ndarray,
    mode: str = "interpolate",
    tolerance_s: float = 0.01,
    who: str = "rig B's body",
    explain: bool = True,
) -> _Sampled:
    """Poses of ``traj`` at ``times`` (mocap clock).

    Args:
        traj: the trajectory.
        times: ``(K,)`` mocap times.
        mode: ``interpolate`` or ``nearest`` (module docstring).
        tolerance_s: the largest time to the sample(s) used.
        who: how the reasons name the body.
        explain: work out why each invalid query is invalid (False: faster, for searches).

    Returns:
        Positions ``(K, 3)``, quaternions ``(K, 4)``, matched times ``(K,)``, validity ``(K,)``
        and reasons ``(K,)``.
    """
    if mode not in ASSOCIATION_MODES:
        raise ValueError(f"mode must be one of {ASSOCIATION_MODES}, got {mode!r}")
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    k = times.size
    T = traj.time_s
    n = T.size
    out_t = np.full((k, 3), np.nan)
    out_q = np.full((k, 4), np.nan)
    out_time = np.full(k, np.nan)
    ok = np.zeros(k, dtype=bool)
    reason = np.full(k, "", dtype=object)
    if n == 0:
        reason[:] = f"{who} never tracked"
        return _Sampled(out_t, out_q, out_time, ok, reason)
    fin = np.isfinite(times)
    tt = np.where(fin, times, 0.0)
    hi = np.searchsorted(T, tt, side="left")  # T[hi-1] < t <= T[hi]
    lo = np.clip(hi - 1, 0, n - 1)
    hic = np.clip(hi, 0, n - 1)
    exact = (hi < n) & (T[hic] == tt)
    d_lo = np.where(hi > 0, tt - T[lo], np.inf)
    d_hi = np.where(hi < n, T[hic] - tt, np.inf)
    q = traj.quat_xyzw
    has_q = traj.has_orientation
    if mode == "nearest":
        use_hi = d_hi <= d_lo
        idx = np.where(use_hi, hic, lo)
        dist = np.where(use_hi, d_hi, d_lo)
        ok = fin & (dist <= tolerance_s)
        out_t[ok] = traj.t_w_body[idx[ok]]
        if has_q:
            out_q[ok] = q[idx[ok]]
        out_time[ok] = T[idx[ok]]
    else:
        inside = (hi > 0) & (hi < n)
        ok = fin & (exact | (inside & (d_lo <= tolerance_s) & (d_hi <= tolerance_s)))
        ex = ok & exact
        it = ok & ~exact
        out_t[ex] = traj.t_w_body[hic[ex]]
        if has_q:
            out_q[ex] = q[hic[ex]]
        if np.any(it):
            a, b = lo[it], hic[it]
            u = (tt[it] - T[a]) / (T[b] - T[a])
            out_t[it] = traj.t_w_body[a] + u[:, None] * (traj.t_w_body[b] - traj.t_w_body[a])
            if has_q:
                out_q[it] = slerp(q[a], q[b], u)
        out_time[ok] = tt[ok]
    reason[ok] = REASON_OK
    bad = ~ok
    if explain and np.any(bad):
        U = np.asarray(traj.untracked_time_s, dtype=np.float64)
        for i in np.flatnonzero(bad):
            t = times[i]
            if not np.isfinite(t):
                reason[i] = R_NO_TIME
            elif t < T[0] - tolerance_s:
                reason[i] = R_BEFORE
            elif t > T[-1] + tolerance_s:
                reason[i] = R_AFTER
            else:
                # tracking lost: an untracked row near t, or inside the gap around t
                a = T[lo[i]] if hi[i] > 0 else -np.inf
                b = T[hic[i]] if hi[i] < n else np.inf
                near = U.size and np.any((U > min(a, t - tolerance_s)) & (U < max(b, t + tolerance_s)))
                reason[i] = f"{who} not tracked" if near else f"no sample of {who} within the tolerance"
    return _Sampled(out_t, out_q, out_time, ok, reason)


def _compose_ref(s_b: _Sampled, s_a: _Sampled | None):
    """``M = T_w_bodya^-1 T_w_bodyb`` (or ``T_w_bodyb``): ``(K, 3, 3), (K, 3)``."""
    R_b = matrix_from_quat_xyzw(
        np.where(np.isfinite(s_b.q), s_b.q, 0.0) + np.where(np.isfinite(s_b.q), 0.0, [0, 0, 0, 1])
    )
    R_b = np.where(np.all(np.isfinite(s_b.q), axis=1)[:, None, None], R_b, np.nan)
    if s_a is None:
        return R_b, s_b.t
    R_a = matrix_from_quat_xyzw(
        np.where(np.isfinite(s_a.q), s_a.q, 0.0) + np.where(np.isfinite(s_a.q), 0.0, [0, 0, 0, 1])
    )
    R_aT = np.swapaxes(R_a, -1, -2)
    R = R_aT @ R_b
    t = np.einsum("kij,kj->ki", R_aT, s_b.t - s_a.t)
    return R, t


def kernel_sample(traj: BodyTrajectory, times: np.ndarray, tolerance_s: float, sigma_samples: float = 1.5) -> _Sampled:
    """Poses of ``traj`` at ``times`` by Gaussian kernel regression over its samples (sigma in sample intervals).

    For searches over the clock offset: with a kernel 1.5 intervals wide the noise of the result is the
    same at every query time to 1e-9 (linear interpolation halves the noise variance midway between
    two samples, so a cost on it ripples with the sampling period and pulls an offset estimate towards
    mid-sample times when mocap noise dominates). A query is valid where linear interpolation is (no
    gap bridged) and its whole window is gap-free; quaternions are sign-aligned, averaged, normalised.

    Args:
        traj: the trajectory.
        times: ``(K,)`` query times (mocap clock).
        tolerance_s: as :func:`sample_trajectory`.
        sigma_samples: the kernel's standard deviation in median sample intervals.

    Returns:
        The sampled poses (``reason`` left empty).
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    base = sample_trajectory(traj, times, "interpolate", tolerance_s, explain=False)
    T = traj.time_s
    dt = traj.median_interval_s
    if T.size < 3 or not np.isfinite(dt) or not np.any(base.ok):
        return base
    sigma = sigma_samples * dt
    m = int(math.ceil(3.0 * sigma_samples))
    tq = np.where(base.ok, times, T[0])  # invalid queries: any finite time, masked below
    k = np.clip(np.searchsorted(T, tq), 0, T.size - 1)
    j = k[:, None] + np.arange(-m, m + 1)[None, :]
    full = (j[:, 0] >= 0) & (j[:, -1] < T.size)
    jc = np.clip(j, 0, T.size - 1)
    full &= (T[jc[:, -1]] - T[jc[:, 0]]) <= (2 * m + 0.5) * dt
    ok = base.ok & full
    w = np.exp(-0.5 * ((T[jc] - tq[:, None]) / sigma) ** 2)
    w /= w.sum(axis=1, keepdims=True)
    t = np.einsum("kj,kjc->kc", w, traj.t_w_body[jc])
    out_t = np.where(ok[:, None], t, np.nan)
    out_q = np.full((times.size, 4), np.nan)
    if traj.has_orientation:
        Q = traj.quat_xyzw[jc]
        sgn = np.where(np.sum(Q * Q[:, m : m + 1], axis=2) < 0, -1.0, 1.0)
        q = np.einsum("kj,kjc->kc", w * sgn, Q)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        out_q = np.where(ok[:, None], q, np.nan)
    return _Sampled(out_t, out_q, np.where(ok, times, np.nan), ok, base.reason)


def mocap_poses_at(
    mocap_b: BodyTrajectory,
    mocap_a: BodyTrajectory | None,
    times: np.ndarray,
    tolerance_s: float,
    mode: str = "interpolate",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M(t)`` at mocap times, fast (no reasons): for searches over the clock offset.

    Args:
        mocap_b, mocap_a: rig B's body and, when tracked, rig A's.
        times: ``(K,)`` mocap times.
        tolerance_s: as :func:`associate`.
        mode: ``interpolate``, ``nearest`` or ``kernel`` (:func:`kernel_sample`).

    Returns:
        ``(ok (K,), R (K, 3, 3), t (K, 3))``; ``R``, ``t`` are meaningful where ``ok``.
    """

    def sample(traj):
        if mode == "kernel":
            return kernel_sample(traj, times, tolerance_s)
        return sample_trajectory(traj, times, mode, tolerance_s, explain=False)

    s_b = sample(mocap_b)
    ok = s_b.ok.copy()
    s_a = None
    if mocap_a is not None:
        s_a = sample(mocap_a)
        ok &= s_a.ok
    R, t = _compose_ref(s_b, s_a)
    return ok, R, t


def associate(
    poses: PoseTable,
    mocap_b: BodyTrajectory,
    mocap_a: BodyTrajectory | None = None,
    *,
    mode: str = "interpolate",
    tolerance_s: float = 0.01,
    time_offset_s: float = 0.0,
) -> Association:
    """Associate each estimate with the mocap pose ``M(t_poses + time_offset_s)``.

    Args:
        poses: the estimates (rows with status other than ``ok`` are counted, not used).
        mocap_b: rig B's body, ``T_w_bodyb(t)``.
        mocap_a: rig A's body ``T_w_bodya(t)`` when rig A moves, else None (rig A
            static in the mocap world).
        mode: ``interpolate`` or ``nearest``.
        tolerance_s: see the module docstring; must be positive.

    Returns:
        An :class:`Association`; ``M`` is ``T_w_bodyb`` (or ``T_bodya_bodyb``).
    """
    if not (tolerance_s > 0 and math.isfinite(tolerance_s)):
        raise ValueError(f"tolerance_s must be positive, got {tolerance_s}")
    n = len(poses)
    reasons = np.full(n, "", dtype=object)
    has_pose = np.all(np.isfinite(poses.t_ab), axis=1) & np.all(np.isfinite(poses.quat_xyzw), axis=1)
    for i in range(n):
        st = poses.status[i]
        if st != "ok":
            reasons[i] = f"status {st or '(empty)'}"
        elif not has_pose[i]:
            reasons[i] = "status ok but no pose"
        elif not np.isfinite(poses.timestamp[i]):
            reasons[i] = R_NO_TIME
    cand = np.flatnonzero(reasons == "")
    tm = poses.timestamp[cand] + time_offset_s
    s_b = sample_trajectory(mocap_b, tm, mode, tolerance_s, "rig B's body")
    ok = s_b.ok.copy()
    s_a = None
    if mocap_a is not None:
        s_a = sample_trajectory(mocap_a, tm, mode, tolerance_s, "rig A's body")
        ok &= s_a.ok
    for k, i in enumerate(cand):
        if ok[k]:
            reasons[i] = REASON_OK
        elif not s_b.ok[k]:
            reasons[i] = s_b.reason[k]
        else:
            reasons[i] = s_a.reason[k]
    R, t = _compose_ref(s_b, s_a)
    times = s_b.time if mode == "nearest" and mocap_a is None else tm
    idx = cand[ok]
    return Association(
        mode=mode,
        tolerance_s=float(tolerance_s),
        time_offset_s=float(time_offset_s),
        n_rows=n,
        index=idx,
        mocap_time_s=np.asarray(times)[ok],
        R_ref_bodyb=R[ok],
        t_ref_bodyb=t[ok],
        reasons=tuple(reasons.tolist()),
    )


def relative_trajectory(
    mocap_b: BodyTrajectory, mocap_a: BodyTrajectory | None = None, *, tolerance_s: float = 0.01
) -> BodyTrajectory:
    """``M(t)`` at rig B's samples: ``T_w_bodyb`` itself, or ``T_bodya_bodyb`` with rig A interpolated.

    Args:
        mocap_b: rig B's body.
        mocap_a: rig A's body, or None (rig A static in the mocap world).
        tolerance_s: rig A's interpolation tolerance.

    Returns:
        The trajectory of ``M`` (samples where rig A is not tracked are untracked).
    """
    if mocap_a is None:
        return mocap_b
    s_a = sample_trajectory(mocap_a, mocap_b.time_s, "interpolate", tolerance_s, "rig A's body")
    s_b = _Sampled(
        mocap_b.t_w_body,
        mocap_b.quat_xyzw,
        mocap_b.time_s,
        np.ones(len(mocap_b), bool),
        np.full(len(mocap_b), REASON_OK, dtype=object),
    )
    R, t = _compose_ref(s_b, s_a)
    from markercl.geometry import quat_xyzw_from_matrix

    q = np.full((len(mocap_b), 4), np.nan)
    ok = s_a.ok
    q[ok] = quat_xyzw_from_matrix(R[ok])
    t = np.where(ok[:, None], t, np.nan)
    return make_trajectory(
        mocap_b.name,
        mocap_b.time_s,
        t,
        q,
        untracked_time_s=np.concatenate([mocap_b.untracked_time_s, mocap_a.untracked_time_s]),
        source=mocap_b.source,
        reference=f"rig A's body {mocap_a.name!r}",
        kind=mocap_b.kind,
    )


# --- clock offset --------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TimeOffsetEstimate:
    """The clock offset found by :func:`estimate_time_offset` (``t_mocap = t_poses + offset``).

    Attributes:
        offset_s: the offset in use: ``estimated_s`` when it was kept, else ``initial_s``.
        search_lo_s, search_hi_s, step_s: the grid searched by the angle stage.
        n_pairs: estimate pairs whose relative rotation angles were compared.
        cost_rad: RMS angle mismatch at the angle stage's offset (each pair capped at 10 deg).
        cost_median_rad: the median of that cost over the grid, for scale.
        grid_offset_s, grid_cost_rad: the cost curve (for plots and checks).
        angle_offset_s: the offset from the rotation angles alone.
        refined: the evaluation refined it on the aligned pose residuals.
        estimated_s: the final estimate (refined, or the angle stage's).
        std_s: its standard deviation from the pose residuals (NaN when not refined; inf when
            the data do not fix it, e.g. a rig at rest at every estimate).
        initial_s: the offset given (``--time-offset``, default 0).
        kept: whether ``estimated_s`` is in use: it is only where it is resolved (``3 std_s``
            within the refinement's search) and lowers the robust cost of the aligned pose
            residuals below that of ``initial_s`` by more than twice the noise of that difference.
        cost_drop, cost_drop_noise: that decrease (mean truncated squared residual per frame,
            in units of the residuals' spread) and its standard error; NaN when not compared.
        reason: why it was not kept ("" when it was).
    """

    offset_s: float
    search_lo_s: float
    search_hi_s: float
    step_s: float
    n_pairs: int
    cost_rad: float
    cost_median_rad: float
    grid_offset_s: np.ndarray
    grid_cost_rad: np.ndarray
    angle_offset_s: float = math.nan
    refined: bool = False
    estimated_s: float = math.nan
    std_s: float = math.nan
    initial_s: float = 0.0
    kept: bool = True
    cost_drop: float = math.nan
    cost_drop_noise: float = math.nan
    reason: str = ""

    def to_dict(self) -> dict:
        """The content of ``metrics.json``'s ``time_offset`` (seconds)."""

        def f(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        return {
            "offset_s": self.offset_s,
            "estimated_s": f(self.estimated_s),
            "std_s": f(self.std_s),
            "kept": self.kept,
            "initial_s": self.initial_s,
            "reason": self.reason or None,
            "cost_drop": f(self.cost_drop),
            "cost_drop_noise": f(self.cost_drop_noise),
            "angle_offset_s": f(self.angle_offset_s),
            "refined": self.refined,
            "search_lo_s": self.search_lo_s,
            "search_hi_s": self.search_hi_s,
            "step_s": self.step_s,
            "n_pairs": self.n_pairs,
            "angle_cost_rad": self.cost_rad,
            "angle_cost_median_rad": self.cost_median_rad,
        }

    def describe(self) -> str:
        """One line for the terminal: the offset in use, the estimate and its uncertainty."""
        est = f"{self.estimated_s:+.4f} s"
        if math.isfinite(self.std_s):
            est += f" ± {self.std_s * 1e3:.2g} ms"
        elif self.std_s == math.inf:
            est += " (not fixed by the data)"
        if self.kept:
            return f"time offset: {self.offset_s:+.6f} s (estimated: {est})"
        return f"time offset: {self.offset_s:+.6f} s (given; the estimate {est} was not kept: {self.reason})"


_TRUNC_RAD = math.radians(10.0)


def _truncated_rms(r2: np.ndarray, valid: np.ndarray, min_valid: int) -> np.ndarray:
    """Per row: RMS of the valid squared residuals, each capped at (10 deg)^2 so that outlier
    estimates cannot dominate; NaN with fewer than ``min_valid`` valid entries."""
    nv = valid.sum(axis=1)
    tot = np.sum(np.where(valid, np.minimum(r2, _TRUNC_RAD**2), 0.0), axis=1)
    out = np.sqrt(tot / np.maximum(nv, 1))
    return np.where(nv >= min_valid, out, np.nan)


def _rotation_pairs(te: np.ndarray, max_pair_dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)`` of estimates 1, 2, 3, 4, 6, 8, 11, ... rows apart and at most ``max_pair_dt_s`` apart."""
    n = te.size
    ii, jj = [], []
    seps = np.unique(np.round(np.sqrt(2.0) ** np.arange(0, 2 * math.log2(max(n, 2)) + 1)).astype(int))
    for k in seps[seps < n]:
        i = np.arange(n - k)
        j = i + k
        keep = (te[j] - te[i] <= max_pair_dt_s) & (te[j] > te[i])
        ii.append(i[keep])
        jj.append(j[keep])
    return np.concatenate(ii), np.concatenate(jj)


def _offset_grid(
    te: np.ndarray, T: np.ndarray, initial_s: float, max_offset_s: float | None
) -> tuple[np.ndarray, float, float, float]:
    """``(grid, step, lo, hi)``: offsets at the mocap interval over the search range."""
    step = float(np.median(np.diff(T)))
    if max_offset_s is None:  # every offset where the recordings overlap by half
        half = 0.5 * min(te[-1] - te[0], T[-1] - T[0])
        lo, hi = T[0] - te[-1] + half, T[-1] - te[0] - half
    else:
        lo, hi = initial_s - max_offset_s, initial_s + max_offset_s
    if hi < lo:
        raise GeometryError("the estimates' and the mocap's time spans cannot overlap by half within the search range")
    n_grid = int(math.floor((hi - lo) / step)) + 1
    if n_grid > 200_000:
        step = (hi - lo) / 200_000
        n_grid = 200_001
    return lo + step * np.arange(n_grid), step, float(lo), float(hi)


class _AngleMatch:
    """The mismatch between the estimates' relative rotation angles and the mocap's at a clock offset."""

    def __init__(self, ref: BodyTrajectory, te, ii, jj, theta_e, gate: float, frac: float):
        self.ref, self.te, self.ii, self.jj, self.theta_e = ref, te, ii, jj, theta_e
        self.gate, self.frac = gate, frac
        self.min_valid = max(10, int(frac * ii.size))

    def coarse(self, offsets: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """Cost at each offset with the nearest mocap samples, pairs ``sel`` only."""
        T, Q = self.ref.time_s, self.ref.quat_xyzw
        out = []
        for idx in (self.ii[sel], self.jj[sel]):
            tq = self.te[idx][None, :] + offsets[:, None]
            h = np.clip(np.searchsorted(T, tq), 1, T.size - 1)
            near = np.where(tq - T[h - 1] <= T[h] - tq, h - 1, h)
            out.append((near, np.abs(T[near] - tq) <= self.gate))
        (ni, vi), (nj, vj) = out
        theta_m = 2.0 * np.arccos(np.clip(np.abs(np.sum(Q[ni] * Q[nj], axis=-1)), 0.0, 1.0))
        return _truncated_rms((self.theta_e[sel][None, :] - theta_m) ** 2, vi & vj, max(10, int(self.frac * sel.size)))

    def fine(self, o: float) -> float:
        """Cost at ``o`` with all pairs and slerped mocap (1e9 where too few pairs are inside the take)."""
        s_i = sample_trajectory(self.ref, self.te[self.ii] + o, "interpolate", self.gate, explain=False)
        s_j = sample_trajectory(self.ref, self.te[self.jj] + o, "interpolate", self.gate, explain=False)
        v = s_i.ok & s_j.ok
        d = np.abs(np.sum(np.where(v[:, None], s_i.q * s_j.q, 0.0), axis=-1))
        theta_m = 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
        c = _truncated_rms(((self.theta_e - theta_m) ** 2)[None, :], v[None, :], self.min_valid)[0]
        return float(c) if np.isfinite(c) else 1e9


def _refuse_unclear_minimum(cost: np.ndarray, b: int, med: float, grid: np.ndarray, n_sub: int, best: float) -> None:
    """Raise unless the grid minimum at ``b`` is well below the median and has no rival valley."""
    c_grid = float(cost[b])
    if not (c_grid < 0.5 * med):
        raise GeometryError(
            f"no clear time offset: the angle mismatch at the best offset ({math.degrees(c_grid):.2f} deg) "
            f"is not well below its median over the search ({math.degrees(med):.2f} deg); the motion "
            "may be too uniform; give --time-offset"
        )
    # another valley elsewhere as deep as this one, within the statistical noise of the cost (periodic
    # motion), makes the answer ambiguous
    level = c_grid + 0.5 * (med - c_grid)
    left = b
    while left > 0 and np.isfinite(cost[left - 1]) and cost[left - 1] < level:
        left -= 1
    right = b
    while right < cost.size - 1 and np.isfinite(cost[right + 1]) and cost[right + 1] < level:
        right += 1
    outside = np.ones(cost.size, dtype=bool)
    outside[left : right + 1] = False
    rival = outside & np.isfinite(cost) & (cost < c_grid * (1.0 + max(0.1, 3.0 / math.sqrt(n_sub))))
    if np.any(rival):
        k = int(np.flatnonzero(rival)[np.argmin(cost[rival])])
        raise GeometryError(
            f"ambiguous time offset: {best:.4f} s and {grid[k]:.4f} s fit the rotations almost "
            "equally well (periodic motion?); give --time-offset and a smaller --max-time-offset"
        )


def estimate_time_offset(
    poses: PoseTable,
    mocap_b: BodyTrajectory,
    mocap_a: BodyTrajectory | None = None,
    *,
    initial_s: float = 0.0,
    max_offset_s: float | None = None,
    tolerance_s: float = 0.01,
    max_pair_dt_s: float = 2.0,
) -> TimeOffsetEstimate:
    """Find ``offset`` such that ``t_mocap = t_poses + offset`` from rotation angles alone.

    For pairs of estimates ``(i, j)`` 1, 2, 3, 4, 6, 8, 11, 16, ... rows apart (steps
    growing by about sqrt(2)) and at most ``max_pair_dt_s`` apart in time (pairs far
    apart see large rotations, which beat the estimates' noise), the angle of ``R_ab(t_i)^T R_ab(t_j)`` is
    compared with the angle of ``R_M(t_i + o)^T R_M(t_j + o)``: a grid search at
    the mocap sampling interval over ``[initial_s - max_offset_s, initial_s +
    max_offset_s]`` (default: every offset where the two recordings overlap by at
    least half) with nearest samples, then a bounded refinement with slerp.

    Args:
        poses: the estimates (rows with status ``ok``, a pose and a timestamp are used).
        mocap_b, mocap_a: rig B's body and, when rig A moves, rig A's.
        initial_s: the centre of a bounded search (and the offset :func:`markercl.evaluation.pipeline.evaluate`
            keeps when the estimate is not better).
        max_offset_s: half-width of the search around ``initial_s`` (None: wherever the recordings overlap).
        tolerance_s: the association tolerance (mocap samples nearer than this to the query times).
        max_pair_dt_s: the longest time between the two estimates of a pair.

    Returns:
        The estimate (``refined`` False: the evaluation refines it on the aligned poses).

    Raises:
        GeometryError: too few estimates, too little rotation, or no clear
            minimum (motion too uniform or periodic to fix the offset).
        MocapFormatError: the mocap file has no orientations.
    """
    from scipy.optimize import minimize_scalar

    ref = relative_trajectory(mocap_b, mocap_a, tolerance_s=tolerance_s)
    if not ref.has_orientation or len(ref) < 2:
        raise MocapFormatError(mocap_b.source, "estimating the time offset needs the mocap orientations")
    use = poses.ok & np.isfinite(poses.timestamp)
    order = np.argsort(poses.timestamp[use])
    te = poses.timestamp[use][order]
    Re = poses.R_ab[use][order]
    if te.size < 10:
        raise GeometryError(
            f"estimating the time offset needs at least 10 estimates with a pose and a timestamp, got {te.size}"
        )
    ii, jj = _rotation_pairs(te, max_pair_dt_s)
    if ii.size < 10:
        raise GeometryError(f"estimating the time offset needs estimates closer than {max_pair_dt_s} s to each other")
    theta_e = rotation_distance(np.swapaxes(Re[ii], -1, -2) @ Re[jj], np.eye(3))
    if np.std(theta_e) < math.radians(0.5) and np.max(theta_e) < math.radians(1.0):
        raise GeometryError(
            "rig B hardly rotates relative to rig A between estimates: the time offset cannot be "
            "found from the data; give --time-offset"
        )
    grid, step, lo, hi = _offset_grid(te, ref.time_s, initial_s, max_offset_s)
    match = _AngleMatch(
        ref, te, ii, jj, theta_e, gate=max(tolerance_s, step), frac=0.5 if max_offset_s is None else 0.25
    )

    # the whole range with at most 500 pairs, then all pairs around the best of it
    sub = np.unique(np.linspace(0, ii.size - 1, min(ii.size, 500)).astype(int))
    chunk = max(1, 2_000_000 // sub.size)
    cost = np.concatenate([match.coarse(grid[s : s + chunk], sub) for s in range(0, grid.size, chunk)])
    if not np.any(np.isfinite(cost)):
        raise GeometryError("no offset in the search range puts enough estimates inside the mocap take")
    b = int(np.nanargmin(cost))
    med = float(np.nanmedian(cost))
    near_b = np.arange(max(0, b - 10), min(grid.size, b + 11))
    local = match.coarse(grid[near_b], np.arange(ii.size))
    b_all = int(near_b[np.nanargmin(local)]) if np.any(np.isfinite(local)) else b
    res = minimize_scalar(
        match.fine, bounds=(grid[b_all] - 2 * step, grid[b_all] + 2 * step), method="bounded", options={"xatol": 1e-6}
    )
    best = float(res.x) if res.fun <= match.fine(grid[b_all]) else float(grid[b_all])
    _refuse_unclear_minimum(cost, b, med, grid, sub.size, best)
    return TimeOffsetEstimate(
        offset_s=best,
        search_lo_s=lo,
        search_hi_s=hi,
        step_s=float(step),
        n_pairs=int(ii.size),
        cost_rad=float(match.fine(best)),
        cost_median_rad=med,
        grid_offset_s=grid,
        grid_cost_rad=cost,
        angle_offset_s=best,
        estimated_s=best,
        initial_s=float(initial_s),
    )
