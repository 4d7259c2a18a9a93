"""The main job: a dataset of image pairs to a trajectory of relative poses.

``solve_dataset`` is what ``markercl solve`` runs; ``process_pair`` is the
per-pair path (both detections, LED choice and labels, closed form,
refinement) that also runs live on images already in memory.

Every frame pair of the dataset yields exactly one :class:`FrameResult` and
one output row, failed ones included, with a machine-readable ``status``:

=====================  ==========================================================
``ok``                 a pose
``missing_image``      one of the two images does not exist (or has no partner)
``empty_image``        an image file is empty
``unreadable_image``   corrupt, truncated, not an image, or an undecodable video frame
``wrong_image_size``   the image size differs from the calibration's
``leds_not_found``     fewer than two usable LED blobs in an image
``ambiguous``          several LED choices or labelings fit about equally well
``degenerate`` ...     the solver's statuses (see ``docs/solver.md``)
``error``              an unexpected failure on this frame (the message says what);
                       the run goes on
=====================  ==========================================================

Output files are streamed (``markercl.io.stream``): a run that stops half way
keeps what it wrote and can be resumed.

An output named ``*.mcap``, ``*.db3`` or ``*.bag`` is a poses bag (``docs/ros.md``): the CSV
goes beside it (``poses.mcap`` -> ``poses.csv``, every row), and the bag gets one
``geometry_msgs/PoseWithCovarianceStamped`` per row with a pose to use (:data:`BAG_STATUSES`).
"""

from __future__ import annotations

import functools
import math
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl.dataset import Dataset
from markercl.errors import DatasetError
from markercl.frameloop import load_kernels, run_frames
from markercl.frames import DatasetSource, FrameReadError, PairingReport, SourceFrame, open_source
from markercl.geometry import quat_xyzw_from_matrix
from markercl.io.centroids import CentroidTable
from markercl.io.poses import POSE_COLUMNS, format_float, pose_row, read_poses, write_tum
from markercl.io.stream import RowStream, RunOutput
from markercl.rig import Rig

if TYPE_CHECKING:
    from markercl.detect import DetectorConfig, LedSelection
    from markercl.rerun_log import RerunLogger
    from markercl.sequence import SequenceOptions, SequenceSummary

__all__ = [
    "SolveOptions",
    "FrameResult",
    "RunSummary",
    "OUTPUT_COLUMNS",
    "process_pair",
    "load_kernels",
    "solve_dataset",
    "solve_centroids_frame",
    "SolveJob",
    "CentroidJob",
    "BAG_STATUSES",
    "bag_output",
]

#: the statuses whose pose goes into a poses bag (``--out poses.mcap``): a message on the topic is
#: a pose a consumer may use, with its covariance: ``ok``, and ``partial`` (``--sequence``: a
#: smoothed pose of a frame with 1-3 LEDs, its covariance the smoother's). The solver's statuses
#: that keep a best estimate (``ill_conditioned``, ``not_converged``, ``inconsistent``) stay in
#: the CSV only: their covariance does not describe their error.
BAG_STATUSES = ("ok", "partial")

OUTPUT_COLUMNS = POSE_COLUMNS + (
    "timestamp",
    "residual_px",
    "sigma_pos_m",
    "sigma_rot_rad",
    "range_m",
    "n_hypotheses",
    "n_blobs_a",
    "n_blobs_b",
    "skew_s",
    "time_ms",
    "detail",
)
#: ``markercl solve --sequence``: the same columns and ``n_leds``, the LED pixels the smoother used
SEQUENCE_COLUMNS = OUTPUT_COLUMNS + ("n_leds",)


DEFAULT_CENTROID_SIGMA_PX = 0.3  # pixel noise of given centroids without a sigma_px column


@dataclass(frozen=True)
class SolveOptions:
    """Options of a run (see ``markercl solve --help``)."""

    workers: int | None = None  # None: all cores
    sigma_px: float | None = None  # None: the detector's per-blob estimate
    refine: bool = True
    detector: DetectorConfig | None = None  # None: defaults
    chunk: int = 8  # frames per task: the prior (markercl.frameloop) holds within a chunk
    encode_images: bool = False  # keep JPEG copies of the images (for the rerun logger)
    sequence: SequenceOptions | None = None  # smooth over time (docs/sequence.md); None: per pair


@dataclass(frozen=True)
class FrameResult:
    """Everything one frame pair produced (pose, intermediate products, timing).

    Shapes: ``R_ab`` (3, 3), ``t_ab`` (3,), ``covariance`` (6, 6),
    ``blobs_a`` / ``blobs_b`` (M, 2) all candidate blobs in A's / B's image,
    ``blob_sigma_a`` / ``blob_sigma_b`` (M,) their centroid standard deviations (px),
    ``uv_a`` (2, 2) the chosen pixels of [B's L, B's R] in A's image,
    ``uv_b`` (2, 2) of [A's L, A's R] in B's image (NaN where absent).

    Times (seconds, ``None`` where unknown): ``timestamp`` the pair's (A's image time when
    known, else B's), ``time_a`` / ``time_b`` each image's own, ``skew = time_b - time_a``.
    A field is ``None`` where that stage did not run (no images read, no detection).
    """

    frame: str
    status: str
    detail: str = ""
    timestamp: float | None = None
    skew: float | None = None
    time_a: float | None = None
    time_b: float | None = None
    R_ab: np.ndarray | None = None
    t_ab: np.ndarray | None = None
    residual_px: float | None = None
    covariance: np.ndarray | None = None
    n_hypotheses: int | None = None
    blobs_a: np.ndarray | None = None
    blobs_b: np.ndarray | None = None
    blob_sigma_a: np.ndarray | None = None
    blob_sigma_b: np.ndarray | None = None
    uv_a: np.ndarray | None = None
    uv_b: np.ndarray | None = None
    labels_by: str = ""
    jpeg_a: bytes | None = None
    jpeg_b: bytes | None = None
    time_ms: float = 0.0
    selection: LedSelection | None = None  # the detector's choice (the next frame's prior)
    led_sigma: np.ndarray | None = None  # (2, 2) [camera A/B, LED L/R] pixel noise of uv_a / uv_b, px
    n_leds: int | None = None  # --sequence: LED pixels the smoother used (0-4)

    @property
    def ok(self) -> bool:
        """True when the frame was solved (status ``ok`` and a pose)."""
        return self.status == "ok" and self.t_ab is not None

    @property
    def sigma_pos_m(self) -> float | None:
        """The 1-sigma position uncertainty ``sqrt(trace(cov_t))``, metres; None without a finite covariance."""
        if self.covariance is None or not np.all(np.isfinite(self.covariance)):
            return None
        return float(math.sqrt(max(np.trace(self.covariance[3:, 3:]), 0.0)))

    @property
    def sigma_rot_rad(self) -> float | None:
        """The 1-sigma rotation uncertainty ``sqrt(trace(cov_R))``, radians; None without a finite covariance."""
        if self.covariance is None or not np.all(np.isfinite(self.covariance)):
            return None
        return float(math.sqrt(max(np.trace(self.covariance[:3, :3]), 0.0)))

    @property
    def has_pose(self) -> bool:
        """A finite pose: ``ok``, or a solver status that keeps its best estimate
        (``ill_conditioned``, ``not_converged``, ``inconsistent``)."""
        return self.t_ab is not None and self.R_ab is not None and bool(np.all(np.isfinite(self.t_ab)))

    def row(self) -> list[str]:
        """The frame's row of the POSES CSV (the columns of :data:`markercl.io.poses.POSE_COLUMNS`)."""
        q = quat_xyzw_from_matrix(self.R_ab) if self.has_pose else None
        cells = pose_row(self.frame, self.status, self.t_ab if self.has_pose else None, q)
        rng = float(np.linalg.norm(self.t_ab)) if self.has_pose else None
        cells += [
            format_float(self.timestamp, 17),
            format_float(self.residual_px, 6),
            format_float(self.sigma_pos_m, 6),
            format_float(self.sigma_rot_rad, 6),
            format_float(rng, 9),
            "" if self.n_hypotheses is None else str(self.n_hypotheses),
            "" if self.blobs_a is None else str(len(self.blobs_a)),
            "" if self.blobs_b is None else str(len(self.blobs_b)),
            format_float(self.skew, 9),
            f"{self.time_ms:.3f}",
            self.detail.replace("\n", " ")[:300],
        ]
        return cells

    def sequence_row(self) -> list[str]:
        """:meth:`row` and ``n_leds`` (:data:`SEQUENCE_COLUMNS`)."""
        return self.row() + ["" if self.n_leds is None else str(self.n_leds)]


@dataclass
class RunSummary:
    """What a run did."""

    out: Path
    n_frames: int
    statuses: Counter
    seconds: float
    pairing: PairingReport | None = None
    resumed: int = 0
    workers: int = 1
    sequence: SequenceSummary | None = None
    bag: Path | None = None  # the poses bag, when the output was one
    bag_text: str = ""  # what went into it

    @property
    def n_ok(self) -> int:
        """The number of frames solved with status ``ok``."""
        return self.statuses.get("ok", 0)

    def text(self) -> str:
        """A human-readable summary of the run: counts by status, timing, sequence, pairing, outputs."""
        lines = [
            f"frames: {self.n_frames}" + (f" ({self.resumed} already done, resumed)" if self.resumed else ""),
            f"ok: {self.n_ok}",
        ]
        for k, v in sorted(self.statuses.items(), key=lambda kv: (-kv[1], kv[0])):
            if k != "ok":
                lines.append(f"{k}: {v}")
        done = self.n_frames - self.resumed
        if done > 0:
            lines.append(
                f"time: {self.seconds:.2f} s, {1e3 * self.seconds / done:.2f} ms per frame pair "
                f"({self.workers} worker{'s' if self.workers != 1 else ''})"
            )
        if self.sequence is not None:
            lines.append(self.sequence.text())
        if self.pairing is not None:
            lines.append(f"pairing: {self.pairing.summary()}")
        lines.append(f"output: {self.out}")
        if self.bag is not None:
            lines.append(f"poses bag: {self.bag_text or self.bag}")
        return "\n".join(lines)


# ----------------------------------------------------------------- per pair
def process_pair(
    img_a: np.ndarray,
    img_b: np.ndarray,
    rig_a: Rig,
    rig_b: Rig,
    options: SolveOptions = SolveOptions(),
    prior: LedSelection | FrameResult | None = None,
    frame: str = "",
    timestamp: float | None = None,
) -> FrameResult:
    """One pair of images already in memory to a :class:`FrameResult`.

    Args:
        img_a: rig A's image (it shows B's LEDs); img_b: rig B's.
        rig_a, rig_b: the rigs.
        options: see :class:`SolveOptions`.
        prior: an earlier frame's LED selection (or its :class:`FrameResult`), for the
            ``temporal`` L/R rule and the region of interest (the rule: :mod:`markercl.frameloop`).
        frame, timestamp: the frame's name and time, copied to the result.
    """
    from markercl.detect import detect_pair

    t0 = time.perf_counter()
    cfg = options.detector if options.detector is not None else _default_detector()
    if isinstance(prior, FrameResult):
        prior = prior.selection
    # both detections (in a region of interest around the previous LEDs with use_roi) and the choice
    det = detect_pair(img_a, img_b, rig_a, rig_b, cfg, prior=prior)
    blobs_a, blobs_b, sel = det.blobs_a, det.blobs_b, det.selection
    base = dict(
        frame=frame,
        timestamp=timestamp,
        blobs_a=blobs_a.uv,
        blobs_b=blobs_b.uv,
        blob_sigma_a=blobs_a.sigma,
        blob_sigma_b=blobs_b.sigma,
        uv_a=sel.uv_a,
        uv_b=sel.uv_b,
        led_sigma=sel.sigma,
        labels_by=str(sel.labels_by),
        selection=sel,
    )
    if options.encode_images:
        from markercl.rerun_log import display_jpeg

        base.update(jpeg_a=display_jpeg(img_a), jpeg_b=display_jpeg(img_b))
    if sel.status != "ok":
        return FrameResult(status=sel.status, detail=sel.detail, time_ms=1e3 * (time.perf_counter() - t0), **base)
    sigma = options.sigma_px
    if sigma is None:
        sigma = np.stack([sel.sigma_a, sel.sigma_b])  # (2 cameras, 2 LEDs)
    # the selection already has the rays and the closed form of the chosen LEDs: not redone
    fields = _solve_fields(sel.uv_a, sel.uv_b, rig_a, rig_b, sigma, options.refine, selection=sel)
    fields.update(base)
    return FrameResult(time_ms=1e3 * (time.perf_counter() - t0), **fields)


@functools.cache
def _default_detector() -> DetectorConfig:
    """``DetectorConfig()``, built once (it is frozen; its checks cost more than a pair's LED choice)."""
    from markercl.detect import DetectorConfig

    return DetectorConfig()


def _solve_one(
    uv_a: np.ndarray,
    uv_b: np.ndarray,
    rig_a: Rig,
    rig_b: Rig,
    sigma: float | np.ndarray,
    refine: bool,
    selection: LedSelection | None = None,
) -> FrameResult:
    """Solve one frame from labelled pixels; see :func:`solve_centroids_frame`.

    The one-pose solver (:func:`markercl.solver.solve_one`: row 0 of the batched
    :func:`markercl.solver.solve`, without the batch machinery). ``selection`` (the
    :class:`markercl.detect.LedSelection` of these pixels) hands its rays and closed form to the
    solver, which then does not compute them again (same result).
    """
    return FrameResult(frame="", **_solve_fields(uv_a, uv_b, rig_a, rig_b, sigma, refine, selection))


def _solve_fields(
    uv_a: np.ndarray,
    uv_b: np.ndarray,
    rig_a: Rig,
    rig_b: Rig,
    sigma: float | np.ndarray,
    refine: bool,
    selection: LedSelection | None = None,
) -> dict:
    """The :class:`FrameResult` fields of :func:`_solve_one` (all but ``frame``)."""
    from markercl.solver import solve_one

    extra = {}
    cf = None if selection is None else selection.closed_form
    if cf is not None and cf.method == "exact":
        extra = dict(closed_form_init=cf, rays=(selection.rays_a, selection.rays_b))
    r = solve_one(
        np.asarray(uv_a, dtype=np.float64), np.asarray(uv_b, dtype=np.float64), rig_a, rig_b, sigma, refine, **extra
    )
    status = r.status
    n_hyp = r.n_hypotheses
    finite = bool(np.all(np.isfinite(r.t_ab)) and np.all(np.isfinite(r.R_ab)))
    if not finite:
        return dict(status=status, detail=r.detail, n_hypotheses=n_hyp, uv_a=np.asarray(uv_a), uv_b=np.asarray(uv_b))
    # ok, or a status that keeps its best estimate (ill_conditioned, not_converged, inconsistent)
    cov = r.covariance if np.all(np.isfinite(r.covariance)) else None
    res_px = float(r.residual_px) if np.isfinite(r.residual_px) else None
    return dict(
        status=status,
        detail=r.detail if status != "ok" else "",
        R_ab=np.array(r.R_ab),
        t_ab=np.array(r.t_ab),
        residual_px=res_px,
        covariance=None if cov is None else np.array(cov),
        n_hypotheses=n_hyp,
        uv_a=np.asarray(uv_a),
        uv_b=np.asarray(uv_b),
    )


def solve_centroids_frame(
    frame: str,
    uv: np.ndarray,
    rig_a: Rig,
    rig_b: Rig,
    options: SolveOptions,
    timestamp: float | None = None,
    sigma: np.ndarray | None = None,
) -> FrameResult:
    """One frame from a centroids CSV: ``uv`` (2, 2, 2) ``[camera A/B, marker L/R, u/v]``.

    Pixel noise: ``options.sigma_px`` if set, else ``sigma`` (2, 2) per LED (the CSV's ``sigma_px``
    column, as ``markercl detect`` writes it) where finite, else 0.3 px.
    """
    t0 = time.perf_counter()
    missing = [
        f"{c}:{m}" for ci, c in enumerate("AB") for mi, m in enumerate("LR") if not np.all(np.isfinite(uv[ci, mi]))
    ]
    led_sigma = None if sigma is None else np.asarray(sigma, dtype=np.float64)
    if missing:
        return FrameResult(
            frame=frame,
            status="leds_not_found",
            detail="no centroid for " + ", ".join(missing),
            timestamp=timestamp,
            uv_a=uv[0],
            uv_b=uv[1],
            led_sigma=led_sigma,
        )
    outside = []
    for ci, (c, rig) in enumerate((("A", rig_a), ("B", rig_b))):
        size = rig.camera.size
        if size is None:
            continue
        for mi, m in enumerate("LR"):
            u, v = (float(x) for x in uv[ci, mi])
            if not (-0.5 <= u <= size[0] - 0.5 and -0.5 <= v <= size[1] - 0.5):
                outside.append(f"{c}:{m} ({u:g}, {v:g}) outside the {size[0]}x{size[1]} image")
    if outside:
        return FrameResult(
            frame=frame, status="invalid_input", detail="; ".join(outside), timestamp=timestamp, uv_a=uv[0], uv_b=uv[1]
        )
    if options.sigma_px is not None:
        sig = options.sigma_px
    elif sigma is not None:
        sig = np.where(np.isfinite(sigma), sigma, DEFAULT_CENTROID_SIGMA_PX)
    else:
        sig = DEFAULT_CENTROID_SIGMA_PX
    res = _solve_one(uv[0], uv[1], rig_a, rig_b, sig, options.refine)
    return replace(res, frame=frame, timestamp=timestamp, led_sigma=led_sigma, time_ms=1e3 * (time.perf_counter() - t0))


# ----------------------------------------------------------------- the jobs
@dataclass(frozen=True)
class SolveJob:
    """One frame pair of images to a :class:`FrameResult` (a :class:`markercl.frameloop.FrameJob`)."""

    rig_a: Rig
    rig_b: Rig
    options: SolveOptions

    @property
    def sequential(self) -> bool:
        """True when temporal identification is on: the frames must be processed in order."""
        # the temporal L/R rule carries the labels from frame to frame: one process, in order, so
        # that no chunk starts without its previous frame (and falls back to another rule)
        det = self.options.detector
        return det is not None and "temporal" in tuple(det.identify)

    def process(self, item: SourceFrame, prior: LedSelection | None) -> FrameResult:
        """Detect and solve one frame pair; never raises (a failure is the frame's status)."""
        pair = item.pair
        t0 = time.perf_counter()
        stamp = dict(timestamp=pair.timestamp, skew=pair.skew, time_a=item.time_a, time_b=item.time_b)
        try:
            img_a, img_b = item.images(self.rig_a.camera.size, self.rig_b.camera.size)
            res = process_pair(img_a, img_b, self.rig_a, self.rig_b, self.options, prior=prior, frame=pair.frame)
            return replace(res, **stamp)
        except FrameReadError as exc:
            status, detail = exc.status, str(exc)
        except Exception as exc:  # one bad frame never stops a run
            status, detail = "error", traceback.format_exception_only(type(exc), exc)[-1].strip()
        return FrameResult(
            frame=pair.frame, status=status, detail=detail, time_ms=1e3 * (time.perf_counter() - t0), **stamp
        )


@dataclass(frozen=True)
class CentroidFrame:
    """One frame of a centroids table: ``uv`` (2, 2, 2) and ``sigma`` (2, 2) (NaN where not given);
    ``timestamp`` rig A's image time (the row's), ``time_b`` rig B's, from the rigs' timestamps files."""

    frame: str
    uv: np.ndarray
    sigma: np.ndarray | None
    timestamp: float | None
    time_b: float | None = None


@dataclass(frozen=True)
class CentroidJob:
    """One frame of labelled centroids to a :class:`FrameResult` (no detection)."""

    rig_a: Rig
    rig_b: Rig
    options: SolveOptions
    sequential: bool = True  # a solve from pixels costs less than handing it to a worker

    def process(self, item: CentroidFrame, prior: LedSelection | None) -> FrameResult:
        """Solve one frame from its labelled centroids; never raises (a failure is the frame's status)."""
        times = dict(timestamp=item.timestamp, time_a=item.timestamp, time_b=item.time_b)
        try:
            res = solve_centroids_frame(
                item.frame, item.uv, self.rig_a, self.rig_b, self.options, timestamp=item.timestamp, sigma=item.sigma
            )
            return replace(res, **times)
        except Exception as exc:
            return FrameResult(frame=item.frame, status="error", detail=repr(exc), **times)


def _centroid_frames(table: CentroidTable, ds: Dataset, skip, source=None) -> Iterator[CentroidFrame]:
    if source is not None:  # a bag dataset: each frame's image times from the pairing of its stamps
        ts = {p.frame: p.a.timestamp for p in source.report.pairs if p.a is not None}
        ts_b = {p.frame: p.b.timestamp for p in source.report.pairs if p.b is not None}
    else:
        ts = _centroid_timestamps(ds)
        ts_b = _centroid_timestamps(ds, "b")
    for f in table.order:
        if f not in skip:
            yield CentroidFrame(f, table.frame_uv(f), table.frame_sigma(f), ts.get(f), ts_b.get(f))


# ----------------------------------------------------------------- the run
def solve_dataset(
    ds: Dataset,
    out: Path,
    *,
    centroids: CentroidTable | None = None,
    options: SolveOptions = SolveOptions(),
    fmt: str = "csv",
    resume: bool = False,
    overwrite: bool = False,
    logger: RerunLogger | None = None,
    progress: Callable[[int, int], None] | None = None,
    pose_topic: str | None = None,
    frame_id: str | None = None,
) -> RunSummary:
    """Solve every frame pair of ``ds`` and write ``out`` (poses CSV, or TUM with ``fmt="tum"``).

    Args:
        ds: the dataset (image folders, videos or ROS bags).
        out: output path. Rows stream to ``<out>.partial`` and are renamed at the end. A
            ``.mcap``, ``.db3`` or ``.bag`` path is a poses bag: the CSV goes beside it (same
            name, ``.csv``) with every row, the bag gets the poses of :data:`BAG_STATUSES`.
        centroids: labelled pixels (``markercl detect`` output): skip detection.
        options: see :class:`SolveOptions`.
        fmt: ``csv`` (poses CSV, every frame) or ``tum`` (TUM, frames with a pose;
            the ``.partial`` file is CSV).
        resume: continue an interrupted run: finished frames are not redone.
        overwrite: replace an existing ``out``.
        logger: an object with ``log_frame(FrameResult)`` (the rerun logger), or None.
        progress: called with ``(done, total)`` after each frame.
        pose_topic, frame_id: the poses bag's topic (default ``/markercl/pose``) and
            ``header.frame_id`` (default ``rig_a_camera``).

    Raises:
        MarkerclError: the output exists (without ``resume`` or ``overwrite``), or
            the dataset cannot be paired.
        BagError: a bag of the dataset is damaged part way: raised after every frame before
            the damage was solved and the outputs were finished (``exc.summary`` is the
            :class:`RunSummary` of what was done).
    """
    out = Path(out)
    if fmt not in ("csv", "tum"):
        raise ValueError("fmt must be 'csv' or 'tum'")
    bag_out, out = bag_output(out)
    if bag_out is not None and fmt != "csv":
        from markercl.errors import NotSupportedError

        raise NotSupportedError(f"{bag_out}: a poses bag is written beside a poses CSV: use --format csv with it")
    if bag_out is not None:
        _check_bag_output(bag_out, resume=resume, overwrite=overwrite)
    run = RunOutput(
        out,
        _settings(options, centroids, fmt),
        resume=resume,
        overwrite=overwrite,
        finished_final=None
        if fmt == "csv"
        else (
            "a finished TUM output cannot be resumed (it keeps no failed frames): pass --overwrite, "
            "or use --format csv for runs to be resumed"
        ),
    )
    t_start = time.perf_counter()
    source = None
    if centroids is None:
        source = _image_source(ds)
    elif ds.has_bag and options.sequence is not None:
        source = _image_source(ds)  # the image times of the frames (the centroids name them by stamp)
    if options.sequence is not None:
        _check_times(ds, source, centroids)
    run.start()
    stream = RowStream(out, SEQUENCE_COLUMNS if options.sequence else OUTPUT_COLUMNS, resume=resume)
    bag_writer = None
    try:
        if bag_out is not None:
            from markercl.ros.poses import POSE_FRAME_ID, POSE_TOPIC, PoseBagWriter

            bag_writer = PoseBagWriter(
                bag_out,
                topic=pose_topic or POSE_TOPIC,
                frame_id=frame_id or POSE_FRAME_ID,
                statuses=BAG_STATUSES,
                resume=resume,
            )
    except BaseException:
        stream.close()
        raise
    names = list(centroids.order) if centroids is not None else [p.frame for p in source.report.pairs]
    rows = _Rows(stream, ds, options, names, logger, progress, bag_writer)
    try:
        if centroids is not None:
            job = CentroidJob(ds.rig_a, ds.rig_b, options)
            items = _centroid_frames(centroids, ds, rows.skip, source)
        else:
            job = SolveJob(ds.rig_a, ds.rig_b, options)
            items = source.frames(skip=rows.skip)
        workers = run_frames(
            items, len(names) - len(rows.skip), job, rows, workers=options.workers, chunk=options.chunk
        )
        rows.close()
        seconds = time.perf_counter() - t_start
    except BaseException:
        stream.close()  # keep the .partial file: a later --resume continues it
        if bag_writer is not None:
            bag_writer.close(keep_journal=True)  # the bag of what was done; the journal to resume
        raise
    final = _finish(stream, out, fmt)
    bag_text = ""
    if bag_writer is not None:
        bag_writer.close()
        bag_text = bag_writer.summary()
    run.done()
    summary = RunSummary(
        out=final,
        n_frames=sum(rows.statuses.values()),
        statuses=rows.statuses,
        seconds=seconds,
        pairing=None if source is None else source.report,
        resumed=len(stream.done),
        workers=workers,
        sequence=None if rows.stage is None else rows.stage.summary,
        bag=bag_out,
        bag_text=bag_text,
    )
    error = None if source is None or centroids is not None else source.error
    if error is not None:  # a damaged bag: every frame before the damage is written; now say so
        error.summary = summary
        raise error
    return summary


def bag_output(out: str | Path) -> tuple[Path | None, Path]:
    """``(poses bag, CSV)`` of an output path: a ``.mcap``, ``.db3`` or ``.bag`` path is a poses bag
    with its CSV beside it (``poses.mcap`` -> ``poses.csv``); any other path is ``(None, out)``."""
    out = Path(out)
    if out.suffix.lower() in (".mcap", ".db3", ".bag"):
        return out, out.with_suffix(".csv")
    return None, out


def _check_bag_output(bag: Path, *, resume: bool, overwrite: bool) -> None:
    """The poses bag follows the CSV's rules (:class:`~markercl.io.stream.RunOutput`).

    Raises:
        MarkerclError: it exists (without ``resume`` or ``overwrite``), is a folder, or an
            interrupted run's journal exists (without ``resume`` or ``overwrite``).
    """
    from markercl.errors import MarkerclError

    journal = bag.with_name(bag.name + ".partial")
    if bag.is_dir():
        raise MarkerclError(f"{bag} is a folder: a poses bag is one .mcap, .db3 or .bag file")
    if bag.exists() and not (resume or overwrite):
        raise MarkerclError(
            f"{bag} exists: pass --resume (resume=True) to continue that run or --overwrite (overwrite=True) to "
            "replace it"
        )
    if journal.exists() and not resume:
        if not overwrite:
            raise MarkerclError(
                f"{journal} holds an interrupted run: pass --resume to continue it or --overwrite to start again"
            )
        journal.unlink()


class _Rows:
    """Where the frame loop's results go, in frame order: the rerun logger (per-pair poses), the
    sequence stage with ``--sequence`` (smoothed rows, at most the lag later), the row stream, the
    counts and the progress.

    A resumed ``--sequence`` run first re-reads the frames just before the resume point
    (:attr:`replay`), without writing them again, so that the track goes on as it would have
    (frames without all four LEDs there would otherwise wait for a new track to start).
    """

    def __init__(
        self, stream: RowStream, ds: Dataset, options: SolveOptions, names: list[str], logger, progress, bag=None
    ):
        self.stream, self.logger, self.progress = stream, logger, progress
        self.bag = bag  # the poses bag's writer (markercl.ros.PoseBagWriter), or None
        self.statuses: Counter = Counter(row[1] for row in stream.done.values())
        self.total, self.done = len(names), len(stream.done)
        self.sequence = options.sequence is not None
        self.replay: set[str] = set()
        self.stage = None
        if options.sequence is not None:
            from markercl.sequence import SequenceStage

            self.replay = _warmup_frames(names, stream.done, 3 * options.sequence.lag + 10)
            self.stage = SequenceStage(
                ds.rig_a,
                ds.rig_b,
                options.sequence,
                self.write,
                options.sigma_px,
                on_node=getattr(logger, "log_smoothed", None),
                replay=self.replay,
            )
        self.skip = set(stream.done) - self.replay  # frames the loop does not give again

    def __call__(self, res: FrameResult) -> None:
        if self.logger is not None and res.frame not in self.replay:
            self.logger.log_frame(res)  # the per-pair pose, as it comes
        if self.stage is not None:
            self.stage.push(res)
        else:
            self.write(res)

    def write(self, res: FrameResult) -> None:
        if self.bag is not None:  # the journal first: a row in the CSV always has its pose in the bag
            self.bag.write(res)
        self.stream.write(res.sequence_row() if self.sequence else res.row())
        self.statuses[res.status] += 1
        self.done += 1
        if self.progress:
            self.progress(self.done, self.total)

    def close(self) -> None:
        if self.stage is not None:
            self.stage.close()


def _warmup_frames(names: list[str], done, n: int) -> set[str]:
    """The (at most ``n``) finished frames just before the first unfinished one."""
    first = next((i for i, f in enumerate(names) if f not in done), None)
    if first is None or first == 0:
        return set()
    return {f for f in names[max(0, first - n) : first] if f in done}


def _check_times(ds: Dataset, source: DatasetSource | None, centroids: CentroidTable | None) -> None:
    """``--sequence`` places every image on the time axis: the frames need timestamps.

    Raises:
        DatasetError: no frame has a timestamp.
    """
    if source is not None:
        known = any(p.timestamp is not None for p in source.report.pairs)
    else:
        known = bool(_centroid_timestamps(ds))
    if ds.has_bag:
        return  # every frame of a bag has its stamp
    if not known:
        raise DatasetError(
            ds.path,
            "--sequence needs the time of every image: a timestamps file per rig (rigs.A.timestamps, "
            "rigs.B.timestamps: frame,timestamp), a video, or times in the file names with pairing by timestamp",
        )


def _image_source(ds: Dataset) -> DatasetSource:
    """The dataset's frames, paired; a dataset without a single image is an error."""
    return open_source(ds)


def _finish(stream: RowStream, out: Path, fmt: str) -> Path:
    """The finished run's file: the ``.partial`` CSV renamed, or converted to TUM."""
    if fmt == "csv":
        return stream.finish()
    stream.close()
    write_tum(out, read_poses(stream.path))
    stream.path.unlink()
    return out


def _settings(options: SolveOptions, centroids: CentroidTable | None, fmt: str) -> str:
    """What decides a frame's row (not the number of workers): one ``key=value`` per line."""
    from markercl.detect import DetectorConfig

    det = options.detector if options.detector is not None else DetectorConfig()
    lines = [
        f"format={fmt}",
        f"refine={options.refine}",
        f"sigma_px={options.sigma_px}",
        f"centroids={None if centroids is None else Path(centroids.source).resolve()}",
        f"detector={det!r}",
    ]
    text = "\n".join(lines) + "\n"
    return text if options.sequence is None else text + options.sequence.settings()


def _centroid_timestamps(ds: Dataset, rig: str = "a") -> dict[str, float]:
    """Frame name to time from a rig's timestamps file (empty without one)."""
    from markercl.frames import read_timestamps

    src = ds.a if rig == "a" else ds.b
    if src.timestamps is not None:
        return read_timestamps(src.timestamps)
    return {}
