"""The one type every motion-capture reader returns: the timed poses of one tracked body.

:class:`BodyTrajectory` is what ``markercl evaluate`` compares against: the
timed poses ``T_w_body(t)`` of one body in the file's reference frame ``w``
(the mocap world for a Motive export), tracked samples only, with the times of
the samples where tracking was lost kept aside (so the evaluation can say *why*
a frame has no ground truth). Conventions: ``docs/conventions.md`` ("Motion
capture").

The readers (:mod:`markercl.io.motive`, :mod:`markercl.io.mocap`) import this
module; it imports neither of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from markercl.geometry import matrix_from_quat_xyzw

__all__ = ["BodyTrajectory", "make_trajectory", "TrackingGap", "longest_gap"]


@dataclass(frozen=True)
class BodyTrajectory:
    """Timed poses ``T_w_body(t)`` of one tracked body; tracked samples only.

    Convention: ``X_w = R_w_body @ X_body + t_w_body``; ``w`` is the file's
    reference frame (``reference``), metres, seconds, quaternions scalar last
    (``docs/conventions.md``).

    Attributes:
        name: the body's name (Motive asset name; ``""`` for single-body files).
        time_s: ``(N,)`` sample times, strictly increasing, in the file's clock.
        t_w_body: ``(N, 3)`` positions of the body's origin in ``w`` (metres).
        quat_xyzw: ``(N, 4)`` unit quaternions of ``R_w_body`` (``qw >= 0`` not
            guaranteed; either sign is the same rotation). All NaN when the file
            gives positions only (``has_orientation`` is False).
        untracked_time_s: ``(K,)`` times of the rows where the body was not
            tracked (blank cells): skipped, never read as zeros.
        frame: ``(N,)`` the file's frame numbers, or None.
        source: the file it came from.
        reference: a short description of ``w``.
        kind: what the file called it (``Rigid Body``, ``Bone``, ``TUM``, ...).
    """

    name: str
    time_s: np.ndarray
    t_w_body: np.ndarray
    quat_xyzw: np.ndarray
    untracked_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frame: np.ndarray | None = None
    source: str | None = None
    reference: str = "mocap world"
    kind: str = ""

    def __post_init__(self) -> None:
        n = np.asarray(self.time_s).shape[0]
        if np.asarray(self.t_w_body).shape != (n, 3) or np.asarray(self.quat_xyzw).shape != (n, 4):
            raise ValueError(
                f"BodyTrajectory: expected (N,), (N, 3), (N, 4), got {np.shape(self.time_s)}, "
                f"{np.shape(self.t_w_body)}, {np.shape(self.quat_xyzw)}"
            )

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def has_orientation(self) -> bool:
        """True when every sample has a quaternion."""
        return bool(len(self) > 0 and np.all(np.isfinite(self.quat_xyzw)))

    @property
    def R_w_body(self) -> np.ndarray:
        """``(N, 3, 3)`` rotation matrices (NaN without orientation)."""
        if not self.has_orientation:
            return np.full((len(self), 3, 3), np.nan)
        return matrix_from_quat_xyzw(self.quat_xyzw)

    @property
    def n_untracked(self) -> int:
        """Rows of the file where the body was not tracked."""
        return int(np.asarray(self.untracked_time_s).shape[0])

    @property
    def median_interval_s(self) -> float:
        """Median time between consecutive samples (NaN for fewer than two)."""
        if len(self) < 2:
            return math.nan
        return float(np.median(np.diff(self.time_s)))

    def describe(self) -> str:
        """One line: what it is, its tracked and untracked samples, time span and reference frame."""
        span = f"{self.time_s[0]:.3f}..{self.time_s[-1]:.3f} s" if len(self) else "empty"
        what = f"{self.kind} {self.name!r}" if self.name else (self.kind or "trajectory")
        return (
            f"{what}: {len(self)} tracked samples ({span}), {self.n_untracked} untracked, "
            f"{'pose' if self.has_orientation else 'position only'}, in {self.reference}"
        )


@dataclass(frozen=True)
class TrackingGap:
    """The longest stretch of a file without a tracked sample of one body.

    Attributes:
        n_rows: untracked rows in a row (0: never lost).
        start_s, end_s: the last tracked sample before it and the first after it
            (the first or last untracked row where tracking was lost at the start
            or the end of the take); NaN when ``n_rows`` is 0.
    """

    n_rows: int
    start_s: float = math.nan
    end_s: float = math.nan

    @property
    def seconds(self) -> float:
        """``end_s - start_s`` (0 when never lost)."""
        return 0.0 if self.n_rows == 0 else float(self.end_s - self.start_s)


def longest_gap(traj: BodyTrajectory) -> TrackingGap:
    """The longest run of untracked rows of ``traj`` (:class:`TrackingGap`), from its untracked times.

    Args:
        traj: a trajectory whose ``untracked_time_s`` lists the untracked rows.

    Returns:
        The run with the most rows (ties: the first).
    """
    un = np.asarray(traj.untracked_time_s, dtype=np.float64)
    if un.size == 0:
        return TrackingGap(0)
    T = traj.time_s
    times = np.concatenate([T, un])
    lost = np.concatenate([np.zeros(T.size, dtype=bool), np.ones(un.size, dtype=bool)])
    order = np.argsort(times, kind="stable")
    times, lost = times[order], lost[order]
    best = (0, 0, 0)  # (rows, first index, last index) of the longest run of lost rows
    k = 0
    while k < lost.size:
        if not lost[k]:
            k += 1
            continue
        j = k
        while j + 1 < lost.size and lost[j + 1]:
            j += 1
        if j - k + 1 > best[0]:
            best = (j - k + 1, k, j)
        k = j + 1
    n, a, b = best
    start = times[a - 1] if a > 0 else times[a]
    end = times[b + 1] if b + 1 < times.size else times[b]
    return TrackingGap(int(n), float(start), float(end))


def make_trajectory(
    name: str,
    time_s: np.ndarray,
    t_w_body: np.ndarray,
    quat_xyzw: np.ndarray | None,
    *,
    untracked_time_s: np.ndarray | None = None,
    frame: np.ndarray | None = None,
    source: str | None = None,
    reference: str = "mocap world",
    kind: str = "",
) -> BodyTrajectory:
    """Build a :class:`BodyTrajectory`: rows with NaN positions become untracked, times are sorted.

    Exact duplicate times keep their first sample. Used by the readers; also
    convenient in tests and scripts.

    Args:
        name: the body's name.
        time_s: ``(N,)`` seconds.
        t_w_body: ``(N, 3)`` metres; a row with a NaN is an untracked sample.
        quat_xyzw: ``(N, 4)`` quaternions (normalised here; a NaN row is
            untracked), or None for positions only.
        untracked_time_s: more untracked times, kept as they are.
        frame: ``(N,)`` frame numbers, or None.
        source: the file, for messages.
        reference: a description of the frame ``w``.
        kind: what the file calls the body.

    Returns:
        The tracked samples, sorted by time.
    """
    time_s = np.asarray(time_s, dtype=np.float64).reshape(-1)
    n = time_s.size
    t = np.asarray(t_w_body, dtype=np.float64).reshape(n, 3)
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(n, 4) if quat_xyzw is not None else np.full((n, 4), np.nan)
    fr = None if frame is None else np.asarray(frame).reshape(n)
    has_q = bool(np.any(np.all(np.isfinite(q), axis=1)))
    tracked = np.all(np.isfinite(t), axis=1) & np.isfinite(time_s)
    if has_q:
        tracked &= np.all(np.isfinite(q), axis=1)
    un = [time_s[~tracked & np.isfinite(time_s)]]
    if untracked_time_s is not None:
        un.append(np.asarray(untracked_time_s, dtype=np.float64).reshape(-1))
    untracked = np.sort(np.concatenate(un))
    time_s, t, q = time_s[tracked], t[tracked], q[tracked]
    fr = None if fr is None else fr[tracked]
    order = np.argsort(time_s, kind="stable")
    time_s, t, q = time_s[order], t[order], q[order]
    fr = None if fr is None else fr[order]
    keep = np.ones(time_s.size, dtype=bool)
    keep[1:] = np.diff(time_s) > 0
    if has_q:
        nq = np.linalg.norm(q, axis=1, keepdims=True)
        q = q / nq
    else:
        q = np.full_like(q, np.nan)
    return BodyTrajectory(
        name=name,
        time_s=time_s[keep],
        t_w_body=t[keep],
        quat_xyzw=q[keep],
        untracked_time_s=untracked,
        frame=None if fr is None else fr[keep],
        source=None if source is None else str(source),
        reference=reference,
        kind=kind,
    )
