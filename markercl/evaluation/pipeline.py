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
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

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
    relative_trajectory,
    smoothed,
)
from markercl.evaluation.metrics import ErrorStats, error_stats, orientation_errors, position_errors
from markercl.io.mocap import BodyTrajectory, read_mocap
from markercl.io.poses import PoseTable, atomic_write_text, format_float, read_poses

__all__ = ["EvaluationResult", "evaluate", "evaluate_files", "write_evaluation", "ALIGN_CHOICES", "ASSOCIATION_CHOICES"]

ALIGN_CHOICES = ("auto",) + METHODS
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

    @property
    def n_frames(self) -> int:
        return int(self.row.shape[0])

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
        """The content of ``metrics.json``."""
        o = self.orientation.to_dict() if self.orientation.n else None
        od = None
        if o is not None:
            od = {k: (v if k == "n" or v is None else math.degrees(v)) for k, v in o.items()}
        return {
            "markercl_version": __version__,
            "status": self.status,
            "poses": self.poses_source,
            "mocap": self.mocap_source,
            "body_b": self.body_b,
            "body_a": self.body_a,
            "n_frames": self.n_frames,
            "position_error_m": self.position.to_dict(),
            "orientation_error_rad": o,
            "orientation_error_deg": od,
            "alignment": self.alignment.to_dict(),
            "association": self.association.to_dict(),
            "time_offset": None if self.time_offset is None else self.time_offset.to_dict(),
            "notes": self.notes(),
        }

    def summary(self) -> str:
        """A few lines for the terminal."""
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
        off = self.association.time_offset_s
        lines.append(f"time offset: {off:+.6f} s" + (" (estimated)" if self.time_offset is not None else ""))
        p = self.position
        lines.append(
            f"position error [mm]: mean {p.mean * 1e3:.3f}  median {p.median * 1e3:.3f}  "
            f"rmse {p.rmse * 1e3:.3f}  p95 {p.p95 * 1e3:.3f}  max {p.max * 1e3:.3f}"
        )
        if self.orientation.n:
            r = self.orientation
            d = math.degrees
            lines.append(
                f"orientation error [deg]: mean {d(r.mean):.3f}  median {d(r.median):.3f}  "
                f"rmse {d(r.rmse):.3f}  p95 {d(r.p95):.3f}  max {d(r.max):.3f}  (mean {r.mean:.5f} rad)"
            )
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


def _refine_offset(
    poses,
    mocap_b,
    mocap_a,
    al: Alignment,
    offset: float,
    mode: str,
    tolerance_s: float,
    *,
    half_width_s: float,
    use_rotation: bool,
) -> float | None:
    """The offset in ``offset +- half_width_s`` minimising the robust aligned pose residuals (X, Y fixed).

    The mocap is lightly smoothed first and always interpolated (a nearest-sample
    cost would be piecewise constant), see :func:`~markercl.evaluation.association.smoothed`.
    """
    from scipy.optimize import minimize_scalar

    R_est_all = poses.R_ab
    mb = smoothed(mocap_b)
    ma = None if mocap_a is None else smoothed(mocap_a)

    def residuals(o):
        a = associate(poses, mb, ma, mode="interpolate", tolerance_s=tolerance_s, time_offset_s=o)
        if a.n_associated < 5:
            return None
        R, t = al.apply(a.R_ref_bodyb, a.t_ref_bodyb)
        r_t = np.linalg.norm(t - poses.t_ab[a.index], axis=1)
        r_R = orientation_errors(R_est_all[a.index], R) if use_rotation else None
        return r_t, r_R

    r0 = residuals(offset)
    if r0 is None:
        return None
    sp = max(float(np.median(r0[0])), 1e-9)  # scales: the median residuals at the starting offset
    sr = max(float(np.median(r0[1])), 1e-9) if use_rotation else 1.0

    def cost(o):
        r = residuals(o)
        if r is None:
            return 1e30
        z2 = (r[0] / sp) ** 2 + ((r[1] / sr) ** 2 if use_rotation else 0.0)
        return float(np.mean(np.minimum(z2, 18.0)))  # truncated quadratic: outlier frames cannot drag the offset

    res = minimize_scalar(
        cost, bounds=(offset - half_width_s, offset + half_width_s), method="bounded", options={"xatol": 1e-6}
    )
    return float(res.x) if res.fun <= cost(offset) else float(offset)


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
) -> EvaluationResult:
    """Evaluate estimated poses ``T_ab`` against motion capture (evo's ``main_ape.ape`` in spirit).

    Args:
        poses: the estimates (a ``markercl solve`` CSV or a TUM file, read by
            :func:`markercl.io.poses.read_poses`); rows whose status is not ``ok``
            are counted, not evaluated.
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
            ``estimate_offset``).
        estimate_offset: find the clock offset from the data
            (:func:`~markercl.evaluation.association.estimate_time_offset`).
        max_time_offset_s: half-width of that search around ``time_offset_s``
            (default: every offset where the recordings overlap by half).
        robust: robust hand-eye refinement.

    Raises:
        GeometryError: degenerate data for the chosen alignment, an ambiguous
            time offset.
        MocapFormatError: no estimate could be associated (with the reasons).
        NotSupportedError: an option combination that cannot work.
    """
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

    ok_rows = np.flatnonzero(poses.ok)
    if ok_rows.size == 0:
        from collections import Counter

        counts = Counter(f"status {s or '(empty)'}" if s != "ok" else "no pose" for s in poses.status)
        raise InputFileError(
            poses.source,
            "no row has status ok and a pose, nothing to evaluate ("
            + ", ".join(f"{v} {k}" for k, v in counts.most_common())
            + ")",
        )

    offset_est = None
    if estimate_offset:
        if association == "space":
            raise NotSupportedError("--estimate-time-offset needs a time association (interpolate or nearest)")
        offset_est = estimate_time_offset(
            poses, mocap_b, mocap_a, initial_s=time_offset_s, max_offset_s=max_time_offset_s, tolerance_s=tolerance_s
        )
        time_offset_s = offset_est.offset_s

    ref_path = relative_trajectory(mocap_b, mocap_a, tolerance_s=tolerance_s)
    R_est_all = poses.R_ab

    def fit(assoc):
        if method == "file":
            return alignment
        if method == "none":
            return identity_alignment(reference)
        if method == "icp":
            if len(ok_rows) == 0:
                raise GeometryError("no estimate with a pose to align")
            return fit_icp(ref_path.t_w_body, poses.t_ab[ok_rows], reference=reference)
        if method == "handeye":
            return fit_handeye(
                assoc.R_ref_bodyb,
                assoc.t_ref_bodyb,
                R_est_all[assoc.index],
                poses.t_ab[assoc.index],
                reference=reference,
                robust=robust,
            )
        return fit_umeyama(assoc.t_ref_bodyb, poses.t_ab[assoc.index], reference=reference)

    def associate_at(offset):
        a = associate(poses, mocap_b, mocap_a, mode=association, tolerance_s=tolerance_s, time_offset_s=offset)
        if a.n_associated == 0:
            raise _no_association_error(poses, mocap_b, a)
        return a

    assoc = None
    if association != "space":
        assoc = associate_at(time_offset_s)
    try:
        al = fit(assoc)
    except GeometryError as exc:
        if assoc is None or assoc.n_associated >= int(poses.ok.sum()):
            raise
        # too few frames for the fit: say which were left out and why
        raise GeometryError(
            f"{exc}; {assoc.n_associated} of {int(poses.ok.sum())} estimates with a pose were "
            f"associated {_association_context(poses, mocap_b, assoc)}"
        ) from None
    if offset_est is not None and method != "icp":
        # the angles fix the offset to a few sampling intervals; the aligned pose residuals pin it down
        step = max(offset_est.step_s, 1e-4)
        for _ in range(2):
            new = _refine_offset(
                poses,
                mocap_b,
                mocap_a,
                al,
                time_offset_s,
                association,
                tolerance_s,
                half_width_s=max(0.025, 4.0 * step),
                use_rotation=has_q and method != "umeyama",
            )
            if new is None:
                break
            moved = abs(new - time_offset_s)
            time_offset_s = new
            assoc = associate_at(time_offset_s)
            al = fit(assoc)
            if moved < 1e-5:
                break
        offset_est = replace(offset_est, offset_s=float(time_offset_s), refined=True)
    if method != "file":
        al = replace(
            al,
            body_b=mocap_b.name or None,
            body_a=None if mocap_a is None else (mocap_a.name or None),
            time_offset_s=float(time_offset_s),
        )

    # --- the whole true track in A's frame ---
    R_path = ref_path.R_w_body
    R_track, t_track = al.apply(R_path, ref_path.t_w_body)
    from markercl.geometry import quat_xyzw_from_matrix

    q_track = quat_xyzw_from_matrix(R_track) if ref_path.has_orientation else np.full((len(ref_path), 4), np.nan)

    # --- space association (after alignment) ---
    if association == "space":
        from scipy.spatial import cKDTree

        if len(ref_path) == 0:
            raise MocapFormatError(mocap_b.source, "rig B's body is never tracked")
        ok_set = set(ok_rows.tolist())
        reasons = np.array(
            [
                REASON_OK
                if i in ok_set
                else (f"status {poses.status[i] or '(empty)'}" if poses.status[i] != "ok" else "status ok but no pose")
                for i in range(len(poses))
            ],
            dtype=object,
        )
        _, j = cKDTree(t_track).query(poses.t_ab[ok_rows])
        assoc = Association(
            mode="space",
            tolerance_s=math.nan,
            time_offset_s=0.0,
            n_rows=len(poses),
            index=ok_rows,
            mocap_time_s=ref_path.time_s[j],
            R_ref_bodyb=R_path[j],
            t_ref_bodyb=ref_path.t_w_body[j],
            reasons=tuple(reasons.tolist()),
        )
        if assoc.n_associated == 0:
            raise GeometryError("no estimate with a pose to evaluate")

    idx = assoc.index
    R_true, t_true = al.apply(assoc.R_ref_bodyb, assoc.t_ref_bodyb)
    R_est = R_est_all[idx]
    t_est = poses.t_ab[idx]
    e_pos = position_errors(t_est, t_true)
    e_rot = orientation_errors(R_est, R_true)
    inlier = np.ones(idx.size, dtype=bool)
    if al.source == "estimated" and al.inlier is not None and al.inlier.shape == inlier.shape and method != "icp":
        inlier = al.inlier.copy()
    frame = tuple(poses.frame[i] for i in idx)
    return EvaluationResult(
        status="ok",
        frame=frame,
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


def evaluate_files(
    poses_path: str | os.PathLike,
    mocap_path: str | os.PathLike,
    *,
    body_b: str | None = None,
    body_a: str | None = None,
    alignment_path: str | os.PathLike | None = None,
    **options,
) -> EvaluationResult:
    """Read POSES and MOCAP (and a saved alignment) and :func:`evaluate` them.

    ``options`` are those of :func:`evaluate` (``align``, ``association``,
    ``tolerance_s``, ``time_offset_s``, ``estimate_offset``, ``max_time_offset_s``,
    ``robust``).

    Raises:
        InputFileError / MocapFormatError: unreadable files, unknown bodies.
    """
    poses = read_poses(poses_path)
    if len(poses) == 0:
        raise InputFileError(poses_path, "no poses in this file")
    if body_a is not None and body_b is not None and body_a == body_b:
        raise MocapFormatError(mocap_path, f"--body-a and --body-b both name {body_a!r}")
    mocap_b = read_mocap(mocap_path, body_b)
    mocap_a = read_mocap(mocap_path, body_a) if body_a is not None else None
    alignment = (
        load_alignment(alignment_path, reference="body_a" if body_a is not None else "world")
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
    "position_error_m",
    "orientation_error_rad",
    "distance_m",
    "inlier",
)


def errors_csv_text(result: EvaluationResult) -> str:
    """``errors.csv``: one row per evaluated frame (poses in rig A's frame, metres, xyzw)."""
    from markercl.geometry import quat_xyzw_from_matrix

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
                format_float(result.position_error_m[k], 9),
                format_float(result.orientation_error_rad[k], 9),
                format_float(result.distance_m[k], 9),
                int(bool(result.inlier[k])),
            ]
        )
    return buf.getvalue()


def write_evaluation(
    result: EvaluationResult,
    out_dir: str | os.PathLike,
    *,
    plots: bool = True,
    save_alignment_path: str | os.PathLike | None = None,
) -> list[Path]:
    """Write ``metrics.json``, ``errors.csv``, the figures (and the alignment) into ``out_dir``.

    Returns:
        The paths written.

    Raises:
        NotSupportedError: ``plots`` without matplotlib installed (the JSON and
            CSV are written first).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputFileError(out, "--out must be a folder")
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
    return written
