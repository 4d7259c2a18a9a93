"""One function that does a whole evaluation, and the writer of its outputs.

:func:`evaluate` takes estimates (a :class:`~markercl.io.poses.PoseTable`) and
mocap trajectories (:class:`~markercl.io.mocap.BodyTrajectory`) and returns an
:class:`EvaluationResult`; :func:`evaluate_files` reads the files first;
:func:`write_evaluation` writes ``metrics.json``, ``errors.csv`` and the
figures. ``markercl evaluate`` is these three calls.

The pipeline (``docs/evaluation.md``): optional clock-offset estimation ->
time association (or, for ``--association space``, nearest positions after an
``icp``/``none``/file alignment) -> alignment ``T_ab = X M Y`` -> per-frame
position and orientation errors -> statistics.

Rows evaluated: those with a pose whose status is in ``statuses`` (default
:data:`EVALUATED_STATUSES`: ``ok`` and ``partial``, the smoothed poses ``solve --sequence``
gives frames with 1-3 LEDs). The alignment is fitted on the ``ok`` rows alone when there are
enough of them (the others are evaluated against it, not fitted to), and the errors are also
given per status, so that the cost of hidden LEDs is seen.

POSES and MOCAP may be ROS bags (``docs/ros.md``): POSES the poses bag ``markercl solve
--out poses.mcap`` writes (its topic, ``/markercl/pose`` by default), MOCAP a bag whose pose
topics or ``/tf`` frames are the bodies (``--body-b /vrpn_client_node/RigB/pose``,
``--body-b tf:RigB``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl import __version__
from markercl.errors import GeometryError, InputFileError, MocapFormatError, NotSupportedError
from markercl.evaluation.alignment import (
    METHODS,
    Alignment,
    fit_handeye,
    fit_icp,
    fit_umeyama,
    identity_alignment,
    load_alignment,
    save_alignment,
)
from markercl.evaluation.association import (
    ASSOCIATION_MODES,
    REASON_OK,
    Association,
    TimeOffsetEstimate,
    associate,
    estimate_time_offset,
    mocap_poses_at,
    relative_trajectory,
)
from markercl.evaluation.metrics import ErrorStats, error_stats, orientation_errors, position_errors
from markercl.evaluation.plots import FIGURES
from markercl.geometry import quat_xyzw_from_matrix, so3_log
from markercl.io.files import atomic_write_text
from markercl.io.mocap import BodyTrajectory, read_mocap
from markercl.io.poses import PoseTable, format_float, read_poses

if TYPE_CHECKING:
    from collections.abc import Collection

__all__ = [
    "EvaluationResult",
    "evaluate",
    "evaluate_files",
    "write_evaluation",
    "read_estimates",
    "read_body",
    "ALIGN_CHOICES",
    "ASSOCIATION_CHOICES",
    "EVALUATED_STATUSES",
]

#: the POSES rows evaluated by default: ``ok`` (four LEDs) and ``partial`` (``solve --sequence``:
#: a smoothed pose of a frame with 1-3 LEDs)
EVALUATED_STATUSES = ("ok", "partial")

ALIGN_CHOICES = ("auto",) + METHODS
#: The units of what ``markercl evaluate`` shows and writes (``metrics.json``, ``errors.csv``, figures);
#: the Python API (:class:`EvaluationResult`) is in metres and radians.
UNITS = {"position_error": "mm", "orientation_error": "deg", "position": "m", "distance": "m", "time": "s"}
ASSOCIATION_CHOICES = ASSOCIATION_MODES + ("space",)
LARGE_ERROR_FRACTION = 0.05  # mean position error above this fraction of the distance gets a note


def _ro(a):
    a = np.asarray(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """Everything an evaluation produced; arrays are read-only, K = evaluated frames.

    Attributes:
        status: ``"ok"``.
        frame: ``(K,)`` frame names of the evaluated estimates (POSES rows).
        row: ``(K,)`` their row indices in POSES.
        timestamp_s: ``(K,)`` their timestamps (POSES clock; NaN without).
        mocap_time_s: ``(K,)`` the mocap times they were compared at.
        R_est, t_est: ``(K, 3, 3), (K, 3)`` the estimated ``T_ab``.
        R_true, t_true: ``(K, 3, 3), (K, 3)`` the true ``T_ab = X M Y``.
        position_error_m: ``(K,)`` ``|t_est - t_true|``.
        orientation_error_rad: ``(K,)`` angle of ``R_est R_true^T`` (NaN without mocap orientation).
        distance_m: ``(K,)`` ``|t_true|``, the true distance between the cameras.
        inlier: ``(K,)`` frames the alignment fit counted as inliers (all True when
            the alignment was not fitted on these frames).
        position: :class:`ErrorStats` of ``position_error_m`` (metres).
        orientation: :class:`ErrorStats` of ``orientation_error_rad`` (``n = 0`` without orientations).
        alignment: the :class:`Alignment` used.
        association: the :class:`Association` (counts and reasons for every POSES row).
        time_offset: the :class:`TimeOffsetEstimate` when estimated, else None.
        track_time_s, track_t_ab, track_quat_xyzw: ``(M,)``, ``(M, 3)``, ``(M, 4)``: the
            whole mocap trajectory of rig B's camera mapped into rig A's frame (for
            plots and logging).
        poses_source, mocap_source, body_b, body_a: where it came from.
        frame_status: ``(K,)`` the POSES status of each evaluated frame (``ok``, ``partial``, ...).
        fit_statuses: the statuses of the rows the alignment was fitted on (``("ok",)`` when
            the ``ok`` rows were enough; every evaluated status otherwise; ``()`` for an
            alignment not fitted here).
    """

    status: str
    frame: tuple
    row: np.ndarray
    timestamp_s: np.ndarray
    mocap_time_s: np.ndarray
    R_est: np.ndarray
    t_est: np.ndarray
    R_true: np.ndarray
    t_true: np.ndarray
    position_error_m: np.ndarray
    orientation_error_rad: np.ndarray
    distance_m: np.ndarray
    inlier: np.ndarray
    position: ErrorStats
    orientation: ErrorStats
    alignment: Alignment
    association: Association
    time_offset: TimeOffsetEstimate | None
    track_time_s: np.ndarray
    track_t_ab: np.ndarray
    track_quat_xyzw: np.ndarray
    poses_source: str | None = None
    mocap_source: str | None = None
    body_b: str | None = None
    body_a: str | None = None
    frame_status: tuple = ()
    fit_statuses: tuple = ()

    @property
    def n_frames(self) -> int:
        """Frames evaluated."""
        return int(self.row.shape[0])

    def by_status(self) -> dict[str, tuple[ErrorStats, ErrorStats]]:
        """``{status: (position stats, orientation stats)}`` of the evaluated frames of each status
        (metres, radians), in the order ``ok``, ``partial``, then the others."""
        st = np.array(self.frame_status if len(self.frame_status) == self.n_frames else ["ok"] * self.n_frames)
        order = sorted(set(st.tolist()), key=lambda x: (x != "ok", x != "partial", x))
        return {
            k: (error_stats(self.position_error_m[st == k]), error_stats(self.orientation_error_rad[st == k]))
            for k in order
        }

    def notes(self) -> list[str]:
        """Warnings about the result itself: the alignment's, and errors too large to be the estimator's
        (a pose method that works is well under LARGE_ERROR_FRACTION of the distance)."""
        out = list(self.alignment.warnings)
        dist = float(np.mean(self.distance_m)) if self.n_frames else math.nan
        if self.n_frames and dist > 0 and self.position.mean > LARGE_ERROR_FRACTION * dist:
            hint = (
                "the clock offset (--time-offset, or --estimate-time-offset to find it)"
                if self.time_offset is None
                else "the estimated clock offset"
            )
            out.append(
                f"the mean position error is {100 * self.position.mean / dist:.0f} % of the mean distance "
                f"({dist:.2f} m): check the time association ({hint}), the rigid-body names and the "
                "alignment before trusting these numbers"
            )
        return out

    def metrics(self) -> dict:
        """The content of ``metrics.json``: errors in mm and degrees, poses in metres (``units``)."""
        return {
            "markercl_version": __version__,
            "status": self.status,
            "units": dict(UNITS),
            "poses": self.poses_source,
            "mocap": self.mocap_source,
            "body_b": self.body_b,
            "body_a": self.body_a,
            "n_frames": self.n_frames,
            "position_error_mm": self.position.scaled(1e3).to_dict(),
            "orientation_error_deg": self.orientation.scaled(math.degrees(1.0)).to_dict()
            if self.orientation.n
            else None,
            "by_status": {
                k: {
                    "n_frames": pos.n,
                    "position_error_mm": pos.scaled(1e3).to_dict(),
                    "orientation_error_deg": rot.scaled(math.degrees(1.0)).to_dict() if rot.n else None,
                }
                for k, (pos, rot) in self.by_status().items()
            },
            "alignment_fitted_on": list(self.fit_statuses),
            "alignment": self.alignment.to_dict(),
            "association": self.association.to_dict(),
            "time_offset": None if self.time_offset is None else self.time_offset.to_dict(),
            "notes": self.notes(),
        }

    def summary(self) -> str:
        """A few lines for the terminal (errors in mm and degrees, as in ``metrics.json`` and the figures)."""
        a = self.association.to_dict()
        lines = [
            f"evaluated {self.n_frames} of {self.association.n_rows} frames"
            + (
                f" ({', '.join(f'{v} {k}' for k, v in a['not_associated'].items())} not evaluated)"
                if a["not_associated"]
                else ""
            )
        ]
        al = self.alignment
        lines.append(
            f"alignment: {al.method} ({al.source}, reference {al.reference}"
            + (f", {al.n_inliers}/{al.n_frames} inliers" if al.source == "estimated" else "")
            + ")"
        )
        if self.time_offset is not None:
            lines.append(self.time_offset.describe())
        else:
            lines.append(f"time offset: {self.association.time_offset_s:+.6f} s")
        p = self.position.scaled(1e3)
        lines.append(
            f"position error [mm]: mean {p.mean:.3f}  median {p.median:.3f}  "
            f"rmse {p.rmse:.3f}  p95 {p.p95:.3f}  max {p.max:.3f}"
        )
        if self.orientation.n:
            r = self.orientation.scaled(math.degrees(1.0))
            lines.append(
                f"orientation error [deg]: mean {r.mean:.3f}  median {r.median:.3f}  "
                f"rmse {r.rmse:.3f}  p95 {r.p95:.3f}  max {r.max:.3f}"
            )
        groups = self.by_status()
        if len(groups) > 1:  # the rows of each status apart: what the hidden LEDs cost
            for k, (pos, rot) in groups.items():
                pm = pos.scaled(1e3)
                text = (
                    f"  {k} ({pos.n} frames): position [mm] mean {pm.mean:.3f}  median {pm.median:.3f}  "
                    f"rmse {pm.rmse:.3f}"
                )
                if rot.n:
                    rd = rot.scaled(math.degrees(1.0))
                    text += f"; orientation [deg] mean {rd.mean:.3f}  median {rd.median:.3f}  rmse {rd.rmse:.3f}"
                lines.append(text)
            if self.fit_statuses:
                lines.append(f"  (alignment fitted on the {', '.join(self.fit_statuses)} rows)")
        for w in self.notes():
            lines.append(f"note: {w}")
        return "\n".join(lines)


def _resolve_align(align: str, has_orientation: bool, alignment: Alignment | None) -> str:
    if align not in ALIGN_CHOICES:
        raise ValueError(f"align must be one of {ALIGN_CHOICES}, got {align!r}")
    if alignment is not None:
        return "file"
    if align == "auto":
        return "handeye" if has_orientation else "umeyama"
    return align


def _association_context(poses: PoseTable, mocap_b: BodyTrajectory, assoc: Association) -> str:
    """Why estimates were not associated, and the two time spans: ``(reasons); POSES times ..., mocap times ...``."""
    counts = {k: v for k, v in assoc.counts.items() if k != REASON_OK}
    ts = poses.timestamp[np.isfinite(poses.timestamp)]
    span_p = f"{ts.min():.3f}..{ts.max():.3f} s" if ts.size else "none"
    span_m = f"{mocap_b.time_s[0]:.3f}..{mocap_b.time_s[-1]:.3f} s" if len(mocap_b) else "none"
    return (
        "("
        + ", ".join(f"{v} {k}" for k, v in counts.items())
        + f"); POSES times {span_p} + offset {assoc.time_offset_s:+.3f} s, mocap times {span_m}"
    )


def _no_association_error(poses: PoseTable, mocap_b: BodyTrajectory, assoc: Association):
    if not np.any(np.isfinite(poses.timestamp[poses.ok])):
        return InputFileError(
            poses.source,
            "no estimate has a timestamp, so none can be matched with the mocap in "
            "time; for unsynchronised data use --align icp --association space",
        )
    return MocapFormatError(
        mocap_b.source,
        "no estimate could be associated with a mocap sample "
        + _association_context(poses, mocap_b, assoc)
        + ": give --time-offset, --estimate-time-offset or a larger --tolerance",
    )


class _Fitter:
    """Associates the estimates with the mocap at a clock offset and fits the alignment there.

    ``fit_rows`` (N,) marks the rows the alignment is fitted on when they are enough (the ``ok``
    rows; the other evaluated rows are then evaluated against it, not fitted to); ``None``: all.
    """

    def __init__(
        self, poses, mocap_b, mocap_a, method, alignment, reference, association, tolerance_s, robust, fit_rows=None
    ):
        self.poses, self.mocap_b, self.mocap_a = poses, mocap_b, mocap_a
        self.method, self.alignment, self.reference = method, alignment, reference
        self.association, self.tolerance_s, self.robust = association, tolerance_s, robust
        self.ok_rows = np.flatnonzero(poses.ok)
        if fit_rows is not None:
            fit_rows = fit_rows & poses.ok
            if bool(np.all(fit_rows[self.ok_rows])) or not np.any(fit_rows):
                fit_rows = None  # every evaluated row is a fit row, or none is: fit on all
        self.fit_rows = fit_rows
        self.R_est = poses.R_ab
        self.ref_path = relative_trajectory(mocap_b, mocap_a, tolerance_s=tolerance_s)
        self._fits: dict[float, tuple[Association, Alignment]] = {}
        # id(alignment) -> the association's rows it was fitted on (None: all of them), when fitted on fit_rows
        self.subset: dict[int, np.ndarray | None] = {}

    def associate(self, offset: float) -> Association:
        a = associate(
            self.poses,
            self.mocap_b,
            self.mocap_a,
            mode=self.association,
            tolerance_s=self.tolerance_s,
            time_offset_s=offset,
        )
        if a.n_associated == 0:
            raise _no_association_error(self.poses, self.mocap_b, a)
        return a

    def fit(self, assoc: Association | None) -> Alignment:
        """The alignment, on the ``fit_rows`` when they alone can fix it, else on every evaluated row."""
        if self.fit_rows is not None and self.method in ("handeye", "umeyama", "icp"):
            sel = None if assoc is None or self.method == "icp" else self.fit_rows[assoc.index]
            if sel is None or 0 < int(sel.sum()) < sel.size:
                try:
                    al = self._fit(assoc, sel, True)
                    self.subset[id(al)] = sel
                    return al
                except GeometryError:
                    pass  # too few ok rows for this alignment: every evaluated row
        return self._fit(assoc, None, False)

    def fitted_on_subset(self, al: Alignment) -> bool:
        """Whether ``al`` was fitted on the ``fit_rows`` only."""
        return id(al) in self.subset

    def _fit(self, assoc: Association | None, sel: np.ndarray | None, on_fit_rows: bool) -> Alignment:
        if self.method == "file":
            return self.alignment
        if self.method == "none":
            return identity_alignment(self.reference)
        if self.method == "icp":
            rows = np.flatnonzero(self.fit_rows) if on_fit_rows else self.ok_rows
            return fit_icp(self.ref_path.t_w_body, self.poses.t_ab[rows], reference=self.reference)
        use = slice(None) if sel is None else sel
        idx = assoc.index[use]
        try:
            if self.method == "handeye":
                return fit_handeye(
                    assoc.R_ref_bodyb[use],
                    assoc.t_ref_bodyb[use],
                    self.R_est[idx],
                    self.poses.t_ab[idx],
                    reference=self.reference,
                    robust=self.robust,
                )
            return fit_umeyama(assoc.t_ref_bodyb[use], self.poses.t_ab[idx], reference=self.reference)
        except GeometryError as exc:
            if sel is not None:
                raise
            n_pose = int(self.poses.ok.sum())
            if assoc.n_associated >= n_pose:
                raise
            # too few frames for the fit: say which were left out and why
            raise GeometryError(
                f"{exc}; {assoc.n_associated} of {n_pose} estimates with a pose were "
                f"associated {_association_context(self.poses, self.mocap_b, assoc)}"
            ) from None

    def associate_and_fit(self, offset: float) -> tuple[Association, Alignment]:
        """The association at ``offset`` and the alignment fitted on it (remembered per offset)."""
        key = float(offset)
        if key not in self._fits:
            assoc = self.associate(offset)
            self._fits[key] = (assoc, self.fit(assoc))
        return self._fits[key]


class _PoseResiduals:
    """Aligned pose residuals ``T_ab(t) - X M(t + offset) Y`` at any offset.

    The mocap is sampled by Gaussian kernel regression (``kernel``, the default), whose noise is the same
    at every offset (:func:`~markercl.evaluation.association.kernel_sample`; a cost on linearly
    interpolated noisy samples ripples with the sampling period and would pull the offset), or by
    linear interpolation (``interpolate``, as the evaluation itself).
    """

    def __init__(self, poses, mocap_b, mocap_a, tolerance_s: float, use_rotation: bool, mode: str = "kernel"):
        self.tolerance_s, self.use_rotation, self.mode = tolerance_s, use_rotation, mode
        self.mb, self.ma = mocap_b, mocap_a
        self.rows = np.flatnonzero(poses.ok & np.isfinite(poses.timestamp))
        self.te = poses.timestamp[self.rows]
        self.t_est = poses.t_ab[self.rows]
        self.R_est = poses.R_ab[self.rows]

    def at(self, al: Alignment, offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
        """``(rows, r_t (K, 3) m, r_R (K, 3) rad or None)``, or None with fewer than 5 associated rows."""
        ok, R_m, t_m = mocap_poses_at(self.mb, self.ma, self.te + offset, self.tolerance_s, self.mode)
        if int(ok.sum()) < 5:
            return None
        R, t = al.apply(R_m[ok], t_m[ok])
        r_t = t - self.t_est[ok]
        r_R = so3_log(self.R_est[ok] @ np.swapaxes(R, -1, -2)) if self.use_rotation else None
        return self.rows[ok], r_t, r_R


def _spreads(r_t: np.ndarray, r_R: np.ndarray | None) -> tuple[float, float]:
    """Robust spreads: the median residual norm (m, rad), as the truncated cost's scales."""
    sp = max(float(np.median(np.linalg.norm(r_t, axis=1))), 1e-9)
    sr = max(float(np.median(np.linalg.norm(r_R, axis=1))), 1e-9) if r_R is not None else 1.0
    return sp, sr


def _frame_costs(res, sp: float, sr: float) -> dict[int, float]:
    """Per row: the truncated quadratic ``min((|r_t|/sp)^2 + (|r_R|/sr)^2, 18)`` (outliers cannot drag it)."""
    rows, r_t, r_R = res
    z2 = np.sum(r_t**2, axis=1) / sp**2
    if r_R is not None:
        z2 = z2 + np.sum(r_R**2, axis=1) / sr**2
    return dict(zip(rows.tolist(), np.minimum(z2, _TRUNCATE).tolist()))


_TRUNCATE = 18.0


def _refine_offset(
    pr: _PoseResiduals, al: Alignment, offset: float, half_width_s: float, step_s: float
) -> float | None:
    """The offset in ``offset +- half_width_s`` minimising the robust aligned pose residuals (X, Y fixed).

    The truncated cost is flat away from a valley that may be a few ms wide: a grid at ``step_s``
    finds the valley, then a bounded Brent search its bottom.
    """
    from scipy.optimize import minimize_scalar

    r0 = pr.at(al, offset)
    if r0 is None:
        return None
    sp, sr = _spreads(r0[1], r0[2])  # scales: the median residuals at the starting offset

    def cost(o: float) -> float:
        r = pr.at(al, o)
        if r is None:
            return 1e30
        return float(np.mean(list(_frame_costs(r, sp, sr).values())))

    k = max(1, round(half_width_s / step_s))
    grid = offset + step_s * np.arange(-k, k + 1)
    costs = np.array([cost(o) for o in grid])
    best = float(grid[int(np.argmin(costs))])
    res = minimize_scalar(cost, bounds=(best - step_s, best + step_s), method="bounded", options={"xatol": 1e-6})
    return float(res.x) if res.fun <= float(costs.min()) else best


def _mocap_noise(fitter: _Fitter, al: Alignment) -> tuple[float, float]:
    """Per-axis noise of the aligned mocap ``X M(t) Y`` (m, rad), from second differences of its
    samples at the mocap rate (motion contributes ``acceleration * dt^2``, far below the noise)."""
    ref = fitter.ref_path
    if len(ref) < 5:
        return math.nan, math.nan
    R, t = al.apply(ref.R_w_body, ref.t_w_body)
    T = ref.time_s
    d1, d2 = T[1:-1] - T[:-2], T[2:] - T[1:-1]
    even = (np.abs(d1 - d2) < 0.05 * d1) & (d1 < 1.5 * np.median(np.diff(T)))
    if int(even.sum()) < 5:
        return math.nan, math.nan
    k = np.flatnonzero(even) + 1

    def sigma(x: np.ndarray) -> float:
        x = x.reshape(-1)
        return 1.4826 * float(np.median(np.abs(x - np.median(x)))) / math.sqrt(6.0)

    s_t = sigma(t[k + 1] - 2 * t[k] + t[k - 1])
    s_R = math.nan
    if ref.has_orientation:
        a = so3_log(R[k + 1] @ np.swapaxes(R[k], -1, -2))
        b = so3_log(R[k] @ np.swapaxes(R[k - 1], -1, -2))
        s_R = sigma(a - b)
    return s_t, s_R


def _offset_std(fitter: _Fitter, al: Alignment, offset: float, use_rotation: bool) -> float:
    """Standard deviation of the clock offset from the relative motion the mocap shows at the estimates.

    ``1 / sqrt(sum |v_i|^2 / s_t^2 + |w_i|^2 / s_R^2)`` over the frames within the 99.9 % chi-square
    bound, with ``v_i``, ``w_i`` the velocity and angular velocity of the aligned mocap at the frame
    (central differences over 50 ms or three mocap intervals) less the part the mocap's own noise puts
    into them (so a rig at rest at every frame gives ``inf``: the data do not fix the offset), and
    ``s_t``, ``s_R`` the per-axis spread of the pose residuals.
    """
    pr = _PoseResiduals(
        fitter.poses, fitter.mocap_b, fitter.mocap_a, fitter.tolerance_s, use_rotation, mode="interpolate"
    )
    r0 = pr.at(al, offset)
    if r0 is None:
        return math.inf
    dt_m = fitter.ref_path.median_interval_s
    half = max(0.05, 3.0 * dt_m) if math.isfinite(dt_m) else 0.05
    te = fitter.poses.timestamp[r0[0]] + offset
    okp, Rp, tp = mocap_poses_at(fitter.mocap_b, fitter.mocap_a, te + half, 2 * half)
    okm, Rm, tm = mocap_poses_at(fitter.mocap_b, fitter.mocap_a, te - half, 2 * half)
    Rp, tp = al.apply(Rp, tp)
    Rm, tm = al.apply(Rm, tm)

    def mad(x: np.ndarray) -> float:
        return max(1.4826 * float(np.median(np.abs(x - np.median(x, axis=0)))), 1e-12)

    s_t = mad(r0[1])
    z2 = np.sum(r0[1] ** 2, axis=1) / s_t**2
    s_R = mad(r0[2]) if use_rotation and r0[2] is not None else math.nan
    if math.isfinite(s_R):
        z2 = z2 + np.sum(r0[2] ** 2, axis=1) / s_R**2
    use = okp & okm & (z2 <= (32.91 if math.isfinite(s_R) else 16.27))  # chi-square 6 (3) dof, 99.9 %
    n = int(use.sum())
    if n < 5:
        return math.inf
    noise_t, noise_R = _mocap_noise(fitter, al)
    floor = (3 * n + 2 * math.sqrt(6 * n)) / (2 * half**2)  # expected sum of squared noise velocities / s^2
    v2 = float(np.sum(((tp - tm)[use] / (2 * half)) ** 2))
    info = max(v2 - floor * (noise_t**2 if math.isfinite(noise_t) else 0.0), 0.0) / s_t**2
    if math.isfinite(s_R):
        w2 = float(np.sum((so3_log(Rp[use] @ np.swapaxes(Rm[use], -1, -2)) / (2 * half)) ** 2))
        info += max(w2 - floor * (noise_R**2 if math.isfinite(noise_R) else 0.0), 0.0) / s_R**2
    return 1.0 / math.sqrt(info) if info > 0 else math.inf


def _decide_offset(
    fitter: _Fitter, pr: _PoseResiduals, est: TimeOffsetEstimate, offset: float, al: Alignment, half_width_s: float
) -> TimeOffsetEstimate:
    """Keep the estimated offset only where it is resolved and beats the given one by more than noise.

    Resolved: ``3 std`` within the refinement's search. Better: at least ``3 std`` from the given offset,
    and lowering the truncated cost of the aligned pose residuals (each offset with its own fitted
    alignment, the rows associated at both, scales from the estimate's residuals) by more than twice
    the standard error of that paired difference.
    """
    std = _offset_std(fitter, al, offset, pr.use_rotation)
    est = replace(est, estimated_s=float(offset), std_s=std, refined=True)
    if not (math.isfinite(std) and 3.0 * std < half_width_s):
        why = (
            "the data do not fix it (the rigs hardly move relative to each other at the estimates' times)"
            if not math.isfinite(std)
            else f"its uncertainty ({std * 1e3:.1f} ms) is not small against the search (±{half_width_s * 1e3:.0f} ms)"
        )
        return replace(est, kept=False, offset_s=est.initial_s, reason=why)
    if abs(offset - est.initial_s) < 3.0 * std:
        return replace(
            est,
            kept=False,
            offset_s=est.initial_s,
            reason=f"it is within 3 standard deviations of the given {est.initial_s:+.4f} s",
        )
    r_est = pr.at(al, offset)
    try:
        _, al0 = fitter.associate_and_fit(est.initial_s)
        r_init = pr.at(al0, est.initial_s)
    except (GeometryError, MocapFormatError):
        r_init = None  # the given offset does not even associate enough frames to fit
    if r_init is None or r_est is None:
        return replace(est, kept=True, offset_s=float(offset))
    sp, sr = _spreads(r_est[1], r_est[2])
    c_est, c_init = _frame_costs(r_est, sp, sr), _frame_costs(r_init, sp, sr)
    rows = sorted(set(c_est) & set(c_init))
    if len(rows) < 5:
        return replace(est, kept=True, offset_s=float(offset))
    d = np.array([c_init[k] - c_est[k] for k in rows])
    drop, noise = float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size))
    est = replace(est, cost_drop=drop, cost_drop_noise=noise)
    if drop > 2.0 * noise:
        return replace(est, kept=True, offset_s=float(offset))
    return replace(
        est,
        kept=False,
        offset_s=est.initial_s,
        reason=f"it does not lower the robust pose residuals by more than their noise ({drop:+.3g} ± {noise:.2g})",
    )


def _estimate_offset(
    fitter: _Fitter,
    use_rotation: bool,
    time_offset_s: float,
    max_time_offset_s: float | None,
) -> tuple[float, TimeOffsetEstimate, Association, Alignment]:
    """Clock offset in two stages (rotation angles, then the aligned pose residuals), then kept or not."""
    est = estimate_time_offset(
        fitter.poses,
        fitter.mocap_b,
        fitter.mocap_a,
        initial_s=time_offset_s,
        max_offset_s=max_time_offset_s,
        tolerance_s=fitter.tolerance_s,
    )
    offset = est.offset_s
    assoc, al = fitter.associate_and_fit(offset)
    if fitter.method == "icp":  # positions without correspondences: nothing to refine on
        return offset, est, assoc, al
    # the angles fix the offset to a few sampling intervals; the aligned pose residuals pin it down
    half_width = max(0.025, 4.0 * max(est.step_s, 1e-4))
    pr = _PoseResiduals(fitter.poses, fitter.mocap_b, fitter.mocap_a, fitter.tolerance_s, use_rotation)
    width, step = half_width, min(5e-4, half_width / 50)
    for _ in range(4):  # alternate: the offset with X, Y fixed, then X, Y at that offset, until it settles
        new = _refine_offset(pr, al, offset, width, step)
        if new is None:
            break
        moved = abs(new - offset)
        offset = new
        if moved < 1e-4:  # a tenth of a millisecond: X, Y would not change
            break
        assoc, al = fitter.associate_and_fit(offset)
        width, step = max(4 * moved, 4 * step), step / 2  # then near the last offset
    est = _decide_offset(fitter, pr, est, offset, al, half_width)
    if not est.kept:
        assoc, al = fitter.associate_and_fit(est.offset_s)
    elif assoc.time_offset_s != est.offset_s:  # settled within 0.1 ms of the last fit: X, Y as they are
        assoc = fitter.associate(est.offset_s)
    return est.offset_s, est, assoc, al


def _space_association(poses: PoseTable, ref_path: BodyTrajectory, t_track: np.ndarray, ok_rows, source):
    """After an ``icp``/``none``/file alignment: each estimate with the mocap sample nearest in position."""
    from scipy.spatial import cKDTree

    if len(ref_path) == 0:
        raise MocapFormatError(source, "rig B's body is never tracked")
    ok_set = set(ok_rows.tolist())
    reasons = [
        REASON_OK
        if i in ok_set
        else (f"status {poses.status[i] or '(empty)'}" if poses.status[i] != "ok" else "status ok but no pose")
        for i in range(len(poses))
    ]
    _, j = cKDTree(t_track).query(poses.t_ab[ok_rows])
    assoc = Association(
        mode="space",
        tolerance_s=math.nan,
        time_offset_s=0.0,
        n_rows=len(poses),
        index=ok_rows,
        mocap_time_s=ref_path.time_s[j],
        R_ref_bodyb=ref_path.R_w_body[j],
        t_ref_bodyb=ref_path.t_w_body[j],
        reasons=tuple(reasons),
    )
    if assoc.n_associated == 0:
        raise GeometryError("no estimate with a pose to evaluate")
    return assoc


def _check_request(
    poses, mocap_b, mocap_a, align, alignment, association, estimate_offset, statuses=("ok",)
) -> tuple[str, str, bool]:
    """``(method, reference, has_orientation)``; the combinations that cannot work are refused."""
    if association not in ASSOCIATION_CHOICES:
        raise ValueError(f"association must be one of {ASSOCIATION_CHOICES}, got {association!r}")
    reference = "body_a" if mocap_a is not None else "world"
    if alignment is not None and alignment.reference != reference:
        want = "with --body-a" if alignment.reference == "body_a" else "without --body-a"
        raise NotSupportedError(
            f"the alignment {alignment.source.removeprefix('file ')} maps {alignment.reference!r} "
            f"poses (estimated {want}); evaluate {want} too"
        )
    has_q = mocap_b.has_orientation and (mocap_a is None or mocap_a.has_orientation)
    method = _resolve_align(align, has_q, alignment)
    if method == "handeye" and not has_q:
        raise NotSupportedError(
            "--align handeye needs mocap orientations; this mocap file gives positions only: use --align umeyama"
        )
    if association == "space" and method in ("handeye", "umeyama"):
        raise NotSupportedError(
            f"--align {method} needs correspondences in time; --association space matches "
            "positions after an icp, none or saved alignment"
        )
    if estimate_offset and association == "space":
        raise NotSupportedError("--estimate-time-offset needs a time association (interpolate or nearest)")
    if not np.any(poses.ok):
        from collections import Counter

        counts = Counter(f"status {s or '(empty)'}" if s != "ok" else "no pose" for s in poses.status)
        raise InputFileError(
            poses.source,
            f"no row has status {' or '.join(statuses)} and a pose, nothing to evaluate ("
            + ", ".join(f"{v} {k}" for k, v in counts.most_common())
            + ")",
        )
    return method, reference, has_q


def _evaluable(poses: PoseTable, statuses) -> tuple[PoseTable, np.ndarray, list[str]]:
    """``(table, fit_rows, original statuses)``: the table with status ``ok`` on every row of an
    evaluated status (what the association and the fits take), the mask of the rows the alignment
    is fitted on when they are enough (the ``ok`` rows), and each row's own status."""
    statuses = tuple(statuses)
    original = list(poses.status)
    fit_rows = np.array([s == "ok" for s in original], dtype=bool)
    if "ok" not in statuses:
        fit_rows = np.array([s in statuses for s in original], dtype=bool)
    if all(s == "ok" or s not in statuses for s in original):
        return poses, fit_rows, original
    table = replace(poses, status=["ok" if s in statuses else s for s in original])
    return table, fit_rows, original


def evaluate(
    poses: PoseTable,
    mocap_b: BodyTrajectory,
    mocap_a: BodyTrajectory | None = None,
    *,
    align: str = "auto",
    alignment: Alignment | None = None,
    association: str = "interpolate",
    tolerance_s: float = 0.01,
    time_offset_s: float = 0.0,
    estimate_offset: bool = False,
    max_time_offset_s: float | None = None,
    robust: bool = True,
    statuses: Collection[str] = EVALUATED_STATUSES,
) -> EvaluationResult:
    """Evaluate estimated poses ``T_ab`` against motion capture (evo's ``main_ape.ape`` in spirit).

    Args:
        poses: the estimates (a ``markercl solve`` CSV, a TUM file or a poses bag, read by
            :func:`read_estimates`); rows whose status is not in ``statuses`` are counted,
            not evaluated.
        mocap_b: rig B's rigid body in the mocap world, ``T_w_bodyb(t)`` (or the
            ground truth ``T_ab`` itself with ``align="none"``).
        mocap_a: rig A's rigid body when rig A moves; None when rig A is static
            in the mocap world.
        align: ``auto`` (``handeye`` when the mocap has orientations, else
            ``umeyama``), ``handeye``, ``umeyama``, ``icp`` or ``none``; ignored
            when ``alignment`` is given.
        alignment: a saved alignment to apply instead of fitting one.
        association: ``interpolate``, ``nearest`` or ``space`` (nearest
            position after alignment; only with ``icp``, ``none`` or a saved
            alignment: for estimates without usable timestamps).
        tolerance_s: time tolerance of the association (seconds).
        time_offset_s: ``t_mocap = t_poses + time_offset_s`` (the initial guess when
            ``estimate_offset``, and the offset kept when the estimate is not better).
        estimate_offset: find the clock offset from the data
            (:func:`~markercl.evaluation.association.estimate_time_offset`, then
            the aligned pose residuals); it is kept only where it is resolved and
            lowers the robust cost by more than its noise (:class:`TimeOffsetEstimate`).
        max_time_offset_s: half-width of that search around ``time_offset_s``
            (default: every offset where the recordings overlap by half).
        robust: robust hand-eye refinement.
        statuses: the statuses of the rows evaluated (default ``ok`` and ``partial``); the
            alignment is fitted on the ``ok`` rows when they alone can fix it, and the errors
            of each status are also given apart (:meth:`EvaluationResult.by_status`).

    Returns:
        The :class:`EvaluationResult` (metres and radians).

    Raises:
        GeometryError: degenerate data for the chosen alignment, an ambiguous
            time offset.
        MocapFormatError: no estimate could be associated (with the reasons).
        NotSupportedError: an option combination that cannot work.
    """
    poses, fit_rows, row_status = _evaluable(poses, statuses)
    method, reference, has_q = _check_request(
        poses, mocap_b, mocap_a, align, alignment, association, estimate_offset, statuses
    )
    fitter = _Fitter(poses, mocap_b, mocap_a, method, alignment, reference, association, tolerance_s, robust, fit_rows)
    offset_est = None
    assoc = None
    if estimate_offset:
        use_rotation = has_q and method != "umeyama"
        time_offset_s, offset_est, assoc, al = _estimate_offset(fitter, use_rotation, time_offset_s, max_time_offset_s)
    elif association != "space":
        assoc, al = fitter.associate_and_fit(time_offset_s)
    else:
        al = fitter.fit(None)
    subset = fitter.subset.get(id(al))
    fit_statuses: tuple = ()
    if method in ("handeye", "umeyama", "icp"):
        rows = np.flatnonzero(fitter.fit_rows) if fitter.fitted_on_subset(al) else fitter.ok_rows
        fit_statuses = tuple(sorted({row_status[i] for i in rows.tolist()}, key=lambda x: (x != "ok", x)))
    if method != "file":
        al = replace(
            al,
            body_b=mocap_b.name or None,
            body_a=None if mocap_a is None else (mocap_a.name or None),
            time_offset_s=float(time_offset_s),
        )
    # the whole true track in A's frame
    ref_path = fitter.ref_path
    R_track, t_track = al.apply(ref_path.R_w_body, ref_path.t_w_body)
    q_track = quat_xyzw_from_matrix(R_track) if ref_path.has_orientation else np.full((len(ref_path), 4), np.nan)
    if association == "space":
        assoc = _space_association(poses, ref_path, t_track, fitter.ok_rows, mocap_b.source)
        subset = None
    res = _result(poses, mocap_b, mocap_a, assoc, al, method, offset_est, ref_path, t_track, q_track, subset)
    return replace(res, frame_status=tuple(row_status[i] for i in assoc.index.tolist()), fit_statuses=fit_statuses)


def _result(
    poses, mocap_b, mocap_a, assoc, al, method, offset_est, ref_path, t_track, q_track, subset=None
) -> EvaluationResult:
    """The per-frame errors and their statistics, packed read-only. ``subset``: the association's
    rows the alignment was fitted on (None: all); the others count as inliers (not fitted)."""
    idx = assoc.index
    R_true, t_true = al.apply(assoc.R_ref_bodyb, assoc.t_ref_bodyb)
    R_est = poses.R_ab[idx]
    t_est = poses.t_ab[idx]
    e_pos = position_errors(t_est, t_true)
    e_rot = orientation_errors(R_est, R_true)
    inlier = np.ones(idx.size, dtype=bool)
    fitted = inlier if subset is None or subset.shape != inlier.shape else subset
    if (
        al.source == "estimated"
        and al.inlier is not None
        and al.inlier.shape == (int(fitted.sum()),)
        and method != "icp"
    ):
        inlier[fitted] = al.inlier
    return EvaluationResult(
        status="ok",
        frame=tuple(poses.frame[i] for i in idx),
        row=_ro(idx.copy()),
        timestamp_s=_ro(poses.timestamp[idx].copy()),
        mocap_time_s=_ro(np.asarray(assoc.mocap_time_s, dtype=np.float64).copy()),
        R_est=_ro(R_est),
        t_est=_ro(t_est.copy()),
        R_true=_ro(R_true),
        t_true=_ro(t_true),
        position_error_m=_ro(e_pos),
        orientation_error_rad=_ro(e_rot),
        distance_m=_ro(np.linalg.norm(t_true, axis=1)),
        inlier=_ro(inlier),
        position=error_stats(e_pos),
        orientation=error_stats(e_rot),
        alignment=al,
        association=assoc,
        time_offset=offset_est,
        track_time_s=_ro(ref_path.time_s.copy()),
        track_t_ab=_ro(t_track),
        track_quat_xyzw=_ro(q_track),
        poses_source=poses.source,
        mocap_source=mocap_b.source,
        body_b=mocap_b.name or None,
        body_a=None if mocap_a is None else (mocap_a.name or None),
    )


@dataclass(frozen=True)
class MocapSource:
    """Where the ground truth comes from: a mocap file and its bodies, possibly named by a dataset.

    Attributes:
        path: the motion-capture file.
        body_b, body_a: the rigid bodies of rig B and rig A (None: not given).
        dataset: the ``dataset.yaml`` that named them, or None.
    """

    path: Path
    body_b: str | None
    body_a: str | None
    dataset: Path | None = None

    def describe(self) -> str:
        """One line: the file, and the bodies the dataset named."""
        if self.dataset is None:
            return f"mocap: {self.path}"
        bodies = ", ".join(f"rig {k}: {v!r}" for k, v in (("B", self.body_b), ("A", self.body_a)) if v)
        return f"mocap: {self.path} (from {self.dataset}" + (f"; bodies {bodies}" if bodies else "") + ")"


def resolve_mocap(mocap_path: str | os.PathLike, body_b: str | None = None, body_a: str | None = None) -> MocapSource:
    """The mocap file and bodies: ``mocap_path`` itself, or a dataset's ``mocap`` and ``rigs.X.mocap_body``.

    Args:
        mocap_path: a mocap file, or a dataset (its folder or ``dataset.yaml``).
        body_b, body_a: bodies given explicitly; they win over the dataset's.

    Returns:
        A :class:`MocapSource`.

    Raises:
        DatasetError: a dataset without a ``mocap`` file.
    """
    from markercl.dataset import is_dataset_file, load_dataset
    from markercl.errors import DatasetError
    from markercl.ros._bag import is_bag_path

    p = Path(mocap_path)
    if is_bag_path(p) or not is_dataset_file(p):
        return MocapSource(p, body_b, body_a)
    ds = load_dataset(p)
    if ds.mocap is None:
        raise DatasetError(
            ds.path,
            "names no motion-capture file to evaluate against; give the file itself as MOCAP"
            + (f", or its ground truth {ds.groundtruth} with --align none" if ds.groundtruth else ""),
            key="mocap",
        )
    return MocapSource(ds.mocap, body_b or ds.b.mocap_body, body_a or ds.a.mocap_body, ds.path)


def read_estimates(path: str | os.PathLike, pose_topic: str | None = None) -> PoseTable:
    """POSES: a poses CSV, a TUM file, or a poses bag (``markercl solve --out poses.mcap``).

    A bag is read from ``pose_topic`` (default ``/markercl/pose``;
    ``PoseWithCovarianceStamped`` or ``PoseStamped``): frames named by their stamps in ns,
    every message a row with a pose (the bag holds no status: evaluate the CSV beside it to
    see its ``ok`` and ``partial`` rows apart).

    Raises:
        InputFileError: see :func:`markercl.io.poses.read_poses`; for a bag, an unknown topic
            (listing the bag's topics) or a damaged bag (BagError).
    """
    from markercl.ros._bag import is_bag_path

    if is_bag_path(path):
        from markercl.ros import POSE_TOPIC, read_poses_bag

        return read_poses_bag(path, pose_topic or POSE_TOPIC)
    return read_poses(path)


def read_body(path: str | os.PathLike, body: str | None, option: str = "--body-b") -> BodyTrajectory:
    """One body's trajectory from a mocap file (:func:`markercl.io.mocap.read_mocap`) or a ROS bag.

    In a bag, ``body`` is a pose topic (``PoseStamped``, ``TransformStamped``, ``Odometry``,
    ``PoseWithCovarianceStamped``, ``PointStamped``) or ``tf:CHILD`` (``tf:PARENT/CHILD``)
    (:func:`markercl.ros.read_bag_trajectory`).

    Raises:
        MocapFormatError: unreadable file, unknown body (the message lists those there are);
            a bag without ``body`` (it lists the bag's pose topics and tf frames).
    """
    from markercl.ros._bag import is_bag_path

    if not is_bag_path(path):
        return read_mocap(path, body)
    from markercl.ros import list_bag_bodies, read_bag_trajectory

    if body is None:
        names = list_bag_bodies(path)
        raise MocapFormatError(
            path,
            f"a ROS bag: name rig B's body with {option} (a pose topic, or tf:CHILD_FRAME); "
            f"bodies in this bag: {', '.join(names) if names else 'none'}",
        )
    return read_bag_trajectory(path, body)


def evaluate_files(
    poses_path: str | os.PathLike,
    mocap_path: str | os.PathLike,
    *,
    body_b: str | None = None,
    body_a: str | None = None,
    alignment_path: str | os.PathLike | None = None,
    pose_topic: str | None = None,
    **options: object,
) -> EvaluationResult:
    """Read POSES and MOCAP (and a saved alignment) and :func:`evaluate` them.

    Args:
        poses_path: a ``markercl solve`` poses CSV, a TUM file or a poses bag (:func:`read_estimates`).
        mocap_path: a Motive export, a generic CSV, TUM or poses CSV trajectory, a ROS bag, or
            a dataset whose ``mocap`` and ``rigs.X.mocap_body`` name the file and the bodies
            (:func:`resolve_mocap`).
        body_b, body_a: the rigid bodies of rig B and (when it moves) rig A (for a bag: pose
            topics or ``tf:CHILD``).
        alignment_path: a saved alignment to apply.
        pose_topic: the topic of a poses bag (default ``/markercl/pose``).
        **options: those of :func:`evaluate` (``align``, ``association``, ``tolerance_s``,
            ``time_offset_s``, ``estimate_offset``, ``max_time_offset_s``, ``robust``,
            ``statuses``).

    Returns:
        The :class:`EvaluationResult`.

    Raises:
        InputFileError: unreadable files, unknown bodies (MocapFormatError), a
            dataset without a mocap file (DatasetError); and those of :func:`evaluate`.
    """
    src = resolve_mocap(mocap_path, body_b, body_a)
    poses = read_estimates(poses_path, pose_topic)
    if len(poses) == 0:
        raise InputFileError(poses_path, "no poses in this file")
    if src.body_a is not None and src.body_b is not None and src.body_a == src.body_b:
        raise MocapFormatError(src.path, f"--body-a and --body-b both name {src.body_a!r}")
    mocap_b = read_body(src.path, src.body_b, "--body-b")
    mocap_a = read_body(src.path, src.body_a, "--body-a") if src.body_a is not None else None
    alignment = (
        load_alignment(alignment_path, reference="body_a" if src.body_a is not None else "world")
        if alignment_path is not None
        else None
    )
    return evaluate(poses, mocap_b, mocap_a, alignment=alignment, **options)


_ERROR_COLUMNS = (
    "frame",
    "timestamp",
    "mocap_time",
    "x_est",
    "y_est",
    "z_est",
    "qx_est",
    "qy_est",
    "qz_est",
    "qw_est",
    "x_true",
    "y_true",
    "z_true",
    "qx_true",
    "qy_true",
    "qz_true",
    "qw_true",
    "position_error_mm",
    "orientation_error_deg",
    "distance_m",
    "inlier",
    "status",
)

#: What :func:`write_evaluation` writes into its folder (besides a saved alignment).
OUTPUT_FILES = ("metrics.json", "errors.csv") + FIGURES


def errors_csv_text(result: EvaluationResult) -> str:
    """``errors.csv``: one row per evaluated frame.

    Poses in rig A's frame (metres, quaternions ``xyzw``), errors in mm and degrees,
    the true camera-to-camera distance in metres.

    Args:
        result: the evaluation.

    Returns:
        The CSV text.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_ERROR_COLUMNS)
    q_est = quat_xyzw_from_matrix(result.R_est) if result.n_frames else np.zeros((0, 4))
    ok_true = np.all(np.isfinite(result.R_true), axis=(1, 2))
    q_true = np.full((result.n_frames, 4), np.nan)
    if np.any(ok_true):
        q_true[ok_true] = quat_xyzw_from_matrix(result.R_true[ok_true])
    for k in range(result.n_frames):
        w.writerow(
            [result.frame[k], format_float(result.timestamp_s[k], 17), format_float(result.mocap_time_s[k], 17)]
            + [format_float(v, 12) for v in result.t_est[k]]
            + [format_float(v, 12) for v in q_est[k]]
            + [format_float(v, 12) for v in result.t_true[k]]
            + [format_float(v, 12) for v in q_true[k]]
            + [
                format_float(result.position_error_m[k] * 1e3, 9),
                format_float(math.degrees(result.orientation_error_rad[k]), 9),
                format_float(result.distance_m[k], 9),
                int(bool(result.inlier[k])),
                result.frame_status[k] if k < len(result.frame_status) else "ok",
            ]
        )
    return buf.getvalue()


def check_evaluation_output(
    out_dir: str | os.PathLike, *, overwrite: bool = False, save_alignment_path: str | os.PathLike | None = None
) -> None:
    """Refuse, before the work, outputs that cannot be written or would replace an earlier evaluation.

    The rule is ``markercl solve``'s: an existing result is replaced only with ``overwrite``.

    Args:
        out_dir: the folder (it may not exist yet).
        overwrite: replace an evaluation already in ``out_dir`` and an existing ``save_alignment_path``.
        save_alignment_path: where the alignment will be saved, or None.

    Raises:
        OutputError: a folder that is a file or cannot be written in, or one that holds an evaluation
            (without ``overwrite``); the same for the alignment file.
    """
    from markercl.errors import OutputError
    from markercl.io.files import check_output_file, check_output_folder

    out = check_output_folder(out_dir, "--out")
    held = [f for f in OUTPUT_FILES if (out / f).exists()]
    if held and not overwrite:
        raise OutputError(
            out,
            f"holds an evaluation already ({', '.join(held[:3])}{', ...' if len(held) > 3 else ''}): "
            "pass --overwrite to replace it, or give another --out",
        )
    if save_alignment_path is not None:
        check_output_file(save_alignment_path, "--save-alignment")
        if Path(save_alignment_path).exists() and not overwrite:
            raise OutputError(save_alignment_path, "exists: pass --overwrite to replace it")


def write_evaluation(
    result: EvaluationResult,
    out_dir: str | os.PathLike,
    *,
    plots: bool = True,
    save_alignment_path: str | os.PathLike | None = None,
    overwrite: bool = False,
) -> list[Path]:
    """Write ``metrics.json``, ``errors.csv``, the figures (and the alignment) into ``out_dir``.

    Each file is written atomically, the numbers first: a failure later (no matplotlib, a full
    disk) keeps them. With ``overwrite``, files of an earlier evaluation that this one does not
    write again (e.g. an orientation figure) are removed, so the folder holds one evaluation.

    Args:
        result: the evaluation.
        out_dir: the folder (created if needed).
        plots: draw the figures (matplotlib).
        save_alignment_path: also save the alignment there (YAML).
        overwrite: replace an evaluation already in ``out_dir`` (see :func:`check_evaluation_output`).

    Returns:
        The paths written.

    Raises:
        OutputError: see :func:`check_evaluation_output`.
        NotSupportedError: ``plots`` without matplotlib installed (the JSON and
            CSV are written first).
    """
    check_evaluation_output(out_dir, overwrite=overwrite, save_alignment_path=save_alignment_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [
        atomic_write_text(out / "metrics.json", json.dumps(result.metrics(), indent=2, allow_nan=False) + "\n"),
        atomic_write_text(out / "errors.csv", errors_csv_text(result)),
    ]
    if save_alignment_path is not None:
        written.append(
            save_alignment(
                save_alignment_path,
                result.alignment,
                poses=result.poses_source,
                mocap=result.mocap_source,
                n_frames=result.n_frames,
            )
        )
    if plots:
        from markercl.evaluation.plots import save_figures

        written += save_figures(result, out)
    for f in OUTPUT_FILES:  # what an earlier evaluation left and this one did not write again
        if out / f not in written and (out / f).exists():
            (out / f).unlink()
    return written
