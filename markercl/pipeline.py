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
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from markercl.dataset import Dataset
from markercl.errors import DatasetError, MarkerclError
from markercl.frames import FramePair, FrameReadError, PairingReport, VideoReader, check_image, pair_frames, read_image
from markercl.geometry import quat_xyzw_from_matrix
from markercl.io.centroids import CentroidTable
from markercl.io.files import atomic_write_text
from markercl.io.poses import POSE_COLUMNS, format_float, pose_row, read_poses, write_tum
from markercl.io.stream import RowStream, partial_path
from markercl.rig import Rig

__all__ = [
    "SolveOptions",
    "FrameResult",
    "RunSummary",
    "OUTPUT_COLUMNS",
    "process_pair",
    "solve_dataset",
    "solve_centroids_frame",
]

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


DEFAULT_CENTROID_SIGMA_PX = 0.3  # pixel noise of given centroids without a sigma_px column


@dataclass(frozen=True)
class SolveOptions:
    """Options of a run (see ``markercl solve --help``)."""

    workers: int | None = None  # None: all cores
    sigma_px: float | None = None  # None: the detector's per-blob estimate
    refine: bool = True
    detector: object | None = None  # markercl.detect.DetectorConfig; None: defaults
    chunk: int = 8  # frames per task: temporal continuity holds within a chunk
    encode_images: bool = False  # keep JPEG copies of the images (for the rerun logger)


@dataclass(frozen=True)
class FrameResult:
    """Everything one frame pair produced (pose, intermediate products, timing).

    Shapes: ``R_ab`` (3, 3), ``t_ab`` (3,), ``covariance`` (6, 6),
    ``blobs_a`` / ``blobs_b`` (M, 2) all candidate blobs in A's / B's image,
    ``uv_a`` (2, 2) the chosen pixels of [B's L, B's R] in A's image,
    ``uv_b`` (2, 2) of [A's L, A's R] in B's image (NaN where absent).
    """

    frame: str
    status: str
    detail: str = ""
    timestamp: float | None = None
    skew: float | None = None
    R_ab: np.ndarray | None = None
    t_ab: np.ndarray | None = None
    residual_px: float | None = None
    covariance: np.ndarray | None = None
    n_hypotheses: int | None = None
    blobs_a: np.ndarray | None = None
    blobs_b: np.ndarray | None = None
    uv_a: np.ndarray | None = None
    uv_b: np.ndarray | None = None
    labels_by: str = ""
    jpeg_a: bytes | None = None
    jpeg_b: bytes | None = None
    time_ms: float = 0.0
    selection: object | None = None  # the detector's LedSelection (for the next frame's prior)

    @property
    def ok(self) -> bool:
        return self.status == "ok" and self.t_ab is not None

    @property
    def sigma_pos_m(self) -> float | None:
        if self.covariance is None or not np.all(np.isfinite(self.covariance)):
            return None
        return float(math.sqrt(max(np.trace(self.covariance[3:, 3:]), 0.0)))

    @property
    def sigma_rot_rad(self) -> float | None:
        if self.covariance is None or not np.all(np.isfinite(self.covariance)):
            return None
        return float(math.sqrt(max(np.trace(self.covariance[:3, :3]), 0.0)))

    @property
    def has_pose(self) -> bool:
        """A finite pose: ``ok``, or a solver status that keeps its best estimate
        (``ill_conditioned``, ``not_converged``, ``inconsistent``)."""
        return self.t_ab is not None and self.R_ab is not None and bool(np.all(np.isfinite(self.t_ab)))

    def row(self) -> list[str]:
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

    @property
    def n_ok(self) -> int:
        return self.statuses.get("ok", 0)

    def text(self) -> str:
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
        if self.pairing is not None:
            lines.append(f"pairing: {self.pairing.summary()}")
        lines.append(f"output: {self.out}")
        return "\n".join(lines)


# ----------------------------------------------------------------- per pair
def process_pair(
    img_a: np.ndarray,
    img_b: np.ndarray,
    rig_a: Rig,
    rig_b: Rig,
    options: SolveOptions = SolveOptions(),
    prior=None,
    frame: str = "",
    timestamp: float | None = None,
) -> FrameResult:
    """One pair of images already in memory to a :class:`FrameResult`.

    ``img_a`` is rig A's image (it shows B's LEDs), ``img_b`` rig B's.
    ``prior`` is the previous frame's result (temporal continuity).
    """
    from markercl.detect import DetectorConfig, detect_pair

    t0 = time.perf_counter()
    cfg = options.detector or DetectorConfig()
    # both detections (in a region of interest around the previous LEDs with use_roi) and the choice
    det = detect_pair(img_a, img_b, rig_a, rig_b, cfg, prior=None if prior is None else prior.selection)
    blobs_a, blobs_b, sel = det.blobs_a, det.blobs_b, det.selection
    base = dict(
        frame=frame,
        timestamp=timestamp,
        blobs_a=blobs_a.uv,
        blobs_b=blobs_b.uv,
        uv_a=getattr(sel, "uv_a", None),
        uv_b=getattr(sel, "uv_b", None),
        labels_by=str(getattr(sel, "labels_by", "")),
        selection=sel,
    )
    if options.encode_images:
        from markercl.rerun_log import display_jpeg

        base.update(jpeg_a=display_jpeg(img_a), jpeg_b=display_jpeg(img_b))
    if sel.status != "ok":
        return FrameResult(
            status=sel.status, detail=getattr(sel, "detail", ""), time_ms=1e3 * (time.perf_counter() - t0), **base
        )
    sigma = options.sigma_px
    if sigma is None:
        sigma = np.stack([sel.sigma_a, sel.sigma_b])  # (2 cameras, 2 LEDs)
    # the selection already has the rays and the closed form of the chosen LEDs: not redone
    res = _solve_one(sel.uv_a, sel.uv_b, rig_a, rig_b, sigma, options.refine, selection=sel)
    return replace(
        res, time_ms=1e3 * (time.perf_counter() - t0), **{k: v for k, v in base.items() if k != "frame"}, frame=frame
    )


def _solve_one(uv_a, uv_b, rig_a, rig_b, sigma, refine: bool, selection=None) -> FrameResult:
    """Solve one frame from labelled pixels; see :func:`solve_centroids_frame`.

    ``selection`` (a :class:`markercl.detect.LedSelection` of these pixels) hands its rays and
    closed form to the solver, which then does not compute them again (same result).
    """
    from markercl.solver import solve

    sig = np.asarray(sigma, dtype=np.float64)
    sig_arg = sig if sig.ndim == 0 else sig.reshape(1, 2, 2)
    extra = {}
    cf = getattr(selection, "closed_form", None)
    if cf is not None and getattr(cf, "method", None) == "exact":
        extra = dict(closed_form_init=cf, rays=(selection.rays_a[None], selection.rays_b[None]))
    r = solve(
        np.asarray(uv_a, dtype=np.float64)[None],
        np.asarray(uv_b, dtype=np.float64)[None],
        rig_a,
        rig_b,
        sigma_px=sig_arg,
        refine=refine,
        **extra,
    )
    status = str(r.status[0])
    n_hyp = _n_hypotheses(r)
    finite = bool(np.all(np.isfinite(r.t_ab[0])) and np.all(np.isfinite(r.R_ab[0])))
    if not finite:
        return FrameResult(
            frame="", status=status, detail=_detail(r), n_hypotheses=n_hyp, uv_a=np.asarray(uv_a), uv_b=np.asarray(uv_b)
        )
    # ok, or a status that keeps its best estimate (ill_conditioned, not_converged, inconsistent)
    cov = r.covariance[0] if np.all(np.isfinite(r.covariance[0])) else None
    res_px = float(r.residual_px[0]) if np.isfinite(r.residual_px[0]) else None
    return FrameResult(
        frame="",
        status=status,
        detail=_detail(r) if status != "ok" else "",
        R_ab=np.array(r.R_ab[0]),
        t_ab=np.array(r.t_ab[0]),
        residual_px=res_px,
        covariance=cov,
        n_hypotheses=n_hyp,
        uv_a=np.asarray(uv_a),
        uv_b=np.asarray(uv_b),
    )


def _n_hypotheses(r) -> int | None:
    hyp = getattr(r, "hypotheses", None)
    if hyp is None:
        return None
    valid = getattr(hyp, "valid", None)
    if valid is not None:
        return int(np.asarray(valid)[0].sum())
    return None


def _detail(r) -> str:
    d = getattr(r, "detail", None)
    if d is None:
        return ""
    try:
        return str(d[0])
    except (TypeError, IndexError):
        return str(d)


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
    if missing:
        return FrameResult(
            frame=frame,
            status="leds_not_found",
            detail="no centroid for " + ", ".join(missing),
            timestamp=timestamp,
            uv_a=uv[0],
            uv_b=uv[1],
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
    return replace(res, frame=frame, timestamp=timestamp, time_ms=1e3 * (time.perf_counter() - t0))


# ----------------------------------------------------------------- workers
_CTX: dict = {}


def _init_pool_worker(ctx: dict) -> None:
    """A pool worker: Ctrl-C is the main process's to handle (it stops the pool, keeping the rows
    written so far), so the workers ignore it instead of each printing a traceback."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(ctx)


def _init_worker(ctx: dict) -> None:
    global _CTX
    _CTX = ctx
    # one BLAS / OpenCV thread per worker: parallelism is across frames
    try:
        import cv2

        cv2.setNumThreads(1)
    except Exception:  # pragma: no cover - cv2 always present in practice
        pass


def _read(ref, size, payload):
    if ref is None:
        raise FrameReadError("missing_image", "no image")
    if payload is not None:
        return check_image(payload, f"{ref.path}#{ref.index}", size)
    return read_image(ref.path, size)


def _process_task(task, prior: FrameResult | None = None) -> list[FrameResult]:
    """A chunk of consecutive frame pairs, processed in order (temporal continuity within the chunk;
    ``prior`` is the frame before the chunk, when the caller has it)."""
    pairs, payloads = task
    ctx = _CTX
    rig_a: Rig = ctx["rig_a"]
    rig_b: Rig = ctx["rig_b"]
    options: SolveOptions = ctx["options"]
    out = []
    for pair, payload in zip(pairs, payloads):
        t0 = time.perf_counter()
        try:
            if pair.a is None or pair.b is None:
                which = "A" if pair.a is None else "B"
                raise FrameReadError("missing_image", f"no image from camera {which} for this frame")
            img_a = _read(pair.a, rig_a.camera.size, payload[0] if payload else None)
            img_b = _read(pair.b, rig_b.camera.size, payload[1] if payload else None)
            res = process_pair(
                img_a, img_b, rig_a, rig_b, options, prior=prior, frame=pair.frame, timestamp=pair.timestamp
            )
            res = replace(res, skew=pair.skew)
        except FrameReadError as exc:
            res = FrameResult(
                frame=pair.frame,
                status=exc.status,
                detail=str(exc),
                timestamp=pair.timestamp,
                skew=pair.skew,
                time_ms=1e3 * (time.perf_counter() - t0),
            )
        except Exception as exc:  # one bad frame never stops a run
            tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
            res = FrameResult(
                frame=pair.frame,
                status="error",
                detail=tb,
                timestamp=pair.timestamp,
                skew=pair.skew,
                time_ms=1e3 * (time.perf_counter() - t0),
            )
        prior = res if res.ok else None
        out.append(res)
    return out


def _chunks(seq: Sequence, n: int) -> Iterator[Sequence]:
    for i in range(0, len(seq), n):
        yield seq[i : i + n]


def _video_payloads(ds: Dataset, pairs: list[FramePair]) -> Iterator[tuple]:
    """Decode video frames in order in the main process (videos do not seek well)."""
    readers = {}
    try:
        for p in pairs:
            pl = []
            for src, ref in ((ds.a, p.a), (ds.b, p.b)):
                if ref is None or not ref.is_video:
                    pl.append(None)
                    continue
                r = readers.get(src.images)
                if r is None:
                    r = readers[src.images] = VideoReader(src.images)
                try:
                    pl.append(r.read(ref.index))
                except FrameReadError:
                    pl.append(None)
            yield tuple(pl)
    finally:
        for r in readers.values():
            r.close()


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
    logger=None,
    progress: Callable[[int, int], None] | None = None,
) -> RunSummary:
    """Solve every frame pair of ``ds`` and write ``out`` (poses CSV, or TUM with ``fmt="tum"``).

    Args:
        ds: the dataset.
        out: output path. Rows stream to ``<out>.partial`` and are renamed at the end.
        centroids: labelled pixels (``markercl detect`` output): skip detection.
        options: see :class:`SolveOptions`.
        fmt: ``csv`` (poses CSV, every frame) or ``tum`` (TUM, frames with a pose;
            the ``.partial`` file is CSV).
        resume: continue an interrupted run: finished frames are not redone.
        overwrite: replace an existing ``out``.
        logger: an object with ``log_frame(FrameResult)`` (the rerun logger), or None.
        progress: called with ``(done, total)`` after each frame.

    Raises:
        MarkerclError: the output exists (without ``resume`` or ``overwrite``), or
            the dataset cannot be paired.
    """
    out = Path(out)
    if fmt not in ("csv", "tum"):
        raise ValueError("fmt must be 'csv' or 'tum'")
    if out.is_dir():
        raise MarkerclError(f"{out} is a folder: the output needs a file name, e.g. {out / 'poses.csv'}")
    if resume and fmt == "tum" and out.exists():
        raise MarkerclError(
            f"{out} exists and a finished TUM output cannot be resumed (it keeps no failed "
            "frames): pass --overwrite, or use --format csv for runs to be resumed"
        )
    if out.exists() and not (resume or overwrite):
        raise MarkerclError(
            f"{out} exists: pass --resume (resume=True) to continue that run or --overwrite "
            "(overwrite=True) to replace it"
        )
    if not resume and partial_path(out).exists():
        if not overwrite:
            raise MarkerclError(
                f"{partial_path(out)} holds an interrupted run: pass --resume to continue it "
                "or --overwrite to start again"
            )
        partial_path(out).unlink()
    settings = _settings_path(out)
    fingerprint = _settings(options, centroids, fmt)
    continuing = resume and partial_path(out).exists()
    if continuing and settings.exists():
        before = settings.read_text(encoding="utf-8")
        if before != fingerprint:
            raise MarkerclError(
                f"{partial_path(out)} was started with other settings "
                f"({_settings_diff(before, fingerprint)}): resume with the same options, or pass "
                "--overwrite to start again"
            )
    t_start = time.perf_counter()
    if centroids is not None:
        report = None
        ts = _centroid_timestamps(ds)
        frames = [(f, ts.get(f)) for f in centroids.order]
    else:
        report = pair_frames(ds)
        frames = None
        if not report.pairs:
            raise DatasetError(
                ds.path,
                "no frames to solve: "
                + ("; ".join(f"rig {k}: no images in {src.images}" for k, src in (("A", ds.a), ("B", ds.b)))),
            )
    if not continuing:
        atomic_write_text(settings, fingerprint)
    stream = RowStream(out, OUTPUT_COLUMNS, resume=resume)
    statuses: Counter = Counter()
    resumed = 0
    workers = 1
    try:
        for row in stream.done.values():
            statuses[row[1]] += 1
        resumed = len(stream.done)
        if centroids is not None:
            todo = [(f, t) for f, t in frames if f not in stream.done]
            total = len(frames)
            for k, (f, t) in enumerate(todo):
                try:
                    res = solve_centroids_frame(
                        f,
                        centroids.frame_uv(f),
                        ds.rig_a,
                        ds.rig_b,
                        options,
                        timestamp=t,
                        sigma=centroids.frame_sigma(f),
                    )
                except Exception as exc:
                    res = FrameResult(frame=f, status="error", detail=repr(exc), timestamp=t)
                _emit(res, stream, statuses, logger)
                if progress:
                    progress(resumed + k + 1, total)
        else:
            pairs = [p for p in report.pairs if p.frame not in stream.done]
            total = len(report.pairs)
            workers = _n_workers(options.workers, len(pairs))
            if "temporal" in tuple(getattr(options.detector, "identify", ())):
                # the temporal L/R rule carries the labels from frame to frame: one process, in order,
                # so that no chunk starts without its previous frame (and falls back to another rule)
                workers = 1
            video = ds.a.is_video or ds.b.is_video
            # chunks of consecutive frames (temporal continuity within a chunk), but at least
            # ~4 chunks per worker so that short runs use every worker
            chunk = max(1, min(options.chunk, -(-len(pairs) // (4 * workers))))
            payload_iter = _video_payloads(ds, pairs) if video else None
            ctx = {"rig_a": ds.rig_a, "rig_b": ds.rig_b, "options": options}

            def tasks():
                for ch in _chunks(pairs, chunk):
                    pls = [next(payload_iter) for _ in ch] if payload_iter is not None else [None] * len(ch)
                    yield (list(ch), pls)

            done = resumed
            if workers <= 1:
                _init_worker(ctx)
                prior = None  # carried across chunks: one process sees every frame in order
                for t in tasks():
                    batch = _process_task(t, prior)
                    for res in batch:
                        _emit(res, stream, statuses, logger)
                        done += 1
                        if progress:
                            progress(done, total)
                    prior = batch[-1] if batch and batch[-1].ok else None
            else:
                mpctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
                with mpctx.Pool(workers, initializer=_init_pool_worker, initargs=(ctx,)) as pool:
                    for batch in pool.imap(_process_task, tasks()):
                        for res in batch:
                            _emit(res, stream, statuses, logger)
                            done += 1
                            if progress:
                                progress(done, total)
        seconds = time.perf_counter() - t_start
    except BaseException:
        stream.close()  # keep the .partial file: a later --resume continues it
        raise
    if fmt == "csv":
        final = stream.finish()
    else:
        stream.close()
        table = read_poses(stream.path)
        write_tum(out, table)
        stream.path.unlink()
        final = out
    settings.unlink(missing_ok=True)  # it belongs to the .partial file, which is gone
    n = sum(statuses.values())
    return RunSummary(
        out=final, n_frames=n, statuses=statuses, seconds=seconds, pairing=report, resumed=resumed, workers=workers
    )


def _settings_path(out: Path) -> Path:
    """Beside ``OUT.partial``: the settings of the interrupted run, so that ``--resume`` does not mix two."""
    p = partial_path(out)
    return p.with_name(p.name + ".settings")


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
    return "\n".join(lines) + "\n"


def _settings_diff(before: str, now: str) -> str:
    a = dict(line.split("=", 1) for line in before.splitlines() if "=" in line)
    b = dict(line.split("=", 1) for line in now.splitlines() if "=" in line)
    keys = [k for k in dict.fromkeys(list(a) + list(b)) if a.get(k) != b.get(k)]
    return ", ".join(f"{k}: {a.get(k)} then, {b.get(k)} now" if k != "detector" else "detection options" for k in keys)


def _emit(res: FrameResult, stream: RowStream, statuses: Counter, logger) -> None:
    stream.write(res.row())
    statuses[res.status] += 1
    if logger is not None:
        logger.log_frame(res)


def _n_workers(requested: int | None, n_tasks: int) -> int:
    n = (os.cpu_count() or 1) if requested is None else requested
    if n < 1:
        raise MarkerclError(f"--workers must be at least 1, got {n}")
    return max(1, min(n, n_tasks))


def _centroid_timestamps(ds: Dataset) -> dict[str, float]:
    from markercl.frames import read_timestamps

    if ds.a.timestamps is not None:
        return read_timestamps(ds.a.timestamps)
    return {}
