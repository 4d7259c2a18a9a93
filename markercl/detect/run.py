"""``markercl detect``: every frame pair of a dataset to a labelled centroids CSV.

:func:`detect_dataset` is the one library call behind the command. It runs the frame loop of
:mod:`markercl.frameloop` (the one ``markercl solve`` runs: pairing, video decoding, workers,
chunks, the prior rule, streaming and resume) with a job that runs
:func:`markercl.detect.detect_pair` on each pair and streams the rows to the output: exactly the
centroids format of :mod:`markercl.io.centroids` (``frame,camera,marker,u,v``) followed by the
extra columns ``sigma_px,status,labels_by,margin,chi2``. One row per labelled LED; frames
without an ``ok`` choice give no rows (``include_ambiguous`` also writes the best guess of
``ambiguous`` frames, marked in the ``status`` column), and are reported: unreadable or missing
images, no LEDs, inconsistent, ambiguous. A problem frame never stops the run.

The rows stream to ``OUT.partial`` and every frame's status to ``OUT.partial.frames`` (the
``--report`` file when one is asked for); both are renamed into place at the end. An
interrupted run is continued by ``resume``: the frames in ``OUT.partial.frames`` are not redone.
"""

from __future__ import annotations

import os
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from markercl.dataset import Dataset
from markercl.detect.blobs import DetectorConfig
from markercl.detect.pair import detect_pair
from markercl.detect.select import LedSelection
from markercl.frameloop import run_frames
from markercl.frames import FrameReadError, SourceFrame, open_source
from markercl.io.centroids import CENTROID_COLUMNS, centroid_rows
from markercl.io.files import atomic_write_text
from markercl.io.stream import RowStream, RunOutput, partial_path
from markercl.rig import Rig

__all__ = ["detect_dataset", "DetectSummary", "FrameProblem", "DetectedFrame", "DETECT_COLUMNS", "REPORT_COLUMNS"]

DETECT_COLUMNS = CENTROID_COLUMNS + ("sigma_px", "status", "labels_by", "margin", "chi2")
REPORT_COLUMNS = ("frame", "status", "detail", "n_blobs_a", "n_blobs_b")


@dataclass(frozen=True)
class FrameProblem:
    """A frame pair without an ``ok`` choice: its status and why."""

    frame: str
    status: str
    detail: str


@dataclass
class DetectSummary:
    """What :func:`detect_dataset` did."""

    out: Path
    n_frames: int
    statuses: Counter
    n_rows: int
    seconds: float
    problems: list[FrameProblem] = field(default_factory=list)
    pairing: str = ""
    roi_frames: int = 0

    @property
    def n_ok(self) -> int:
        """The number of frames detected with status ``ok``."""
        return self.statuses.get("ok", 0)

    def text(self, max_problems: int = 10) -> str:
        """A human-readable summary: counts by status and up to ``max_problems`` problems."""
        lines = [f"frames: {self.n_frames}, ok: {self.n_ok}"]
        for k, v in sorted(self.statuses.items(), key=lambda kv: (-kv[1], kv[0])):
            if k != "ok":
                lines.append(f"{k}: {v}")
        for p in self.problems[:max_problems]:
            lines.append(f"  frame {p.frame}: {p.status}: {p.detail}")
        if len(self.problems) > max_problems:
            lines.append(f"  ... and {len(self.problems) - max_problems} more (see --report)")
        if self.n_frames:
            lines.append(f"time: {self.seconds:.2f} s, {1e3 * self.seconds / self.n_frames:.2f} ms per frame pair")
        if self.pairing:
            lines.append(f"pairing: {self.pairing}")
        lines.append(f"rows: {self.n_rows} -> {self.out}")
        return "\n".join(lines)


def _fmt(x: float, digits: int = 4) -> str:
    return "" if x is None or x != x else (f"{x:.{digits}g}" if abs(x) != float("inf") else "inf")


def _rows(frame: str, sel: LedSelection) -> list[list[str]]:
    sig = sel.sigma
    extra = {
        (cam, mk): [f"{sig[ci, mi]:.4f}", sel.status, sel.labels_by, _fmt(sel.margin), _fmt(sel.chi2)]
        for ci, cam in enumerate("AB")
        for mi, mk in enumerate("LR")
    }
    return centroid_rows(frame, sel.uv, extra)


@dataclass(frozen=True, eq=False)
class DetectedFrame:
    """What one frame pair gave: its centroid rows (none without an ``ok`` choice), status, report row."""

    frame: str
    status: str
    detail: str
    rows: list[list[str]]
    n_blobs: tuple[int | str, int | str] = ("", "")
    used_roi: bool = False
    selection: LedSelection | None = None

    def report_row(self) -> list[str]:
        """The frame's row of the detection report: frame, status, detail, blobs in A, blobs in B."""
        return [self.frame, self.status, self.detail, str(self.n_blobs[0]), str(self.n_blobs[1])]


@dataclass(frozen=True)
class DetectJob:
    """One frame pair to a :class:`DetectedFrame` (a :class:`markercl.frameloop.FrameJob`)."""

    rig_a: Rig
    rig_b: Rig
    config: DetectorConfig
    include_ambiguous: bool = False

    @property
    def sequential(self) -> bool:
        """True when temporal identification is on: the frames must be processed in order."""
        return "temporal" in tuple(self.config.identify)  # labels carried through the whole run

    def process(self, item: SourceFrame, prior: LedSelection | None) -> DetectedFrame:
        """Detect the LEDs in one frame pair; never raises (a failure is the frame's status)."""
        frame = item.frame
        try:
            img_a, img_b = item.images(self.rig_a.camera.size, self.rig_b.camera.size)
            det = detect_pair(img_a, img_b, self.rig_a, self.rig_b, self.config, prior=prior)
        except FrameReadError as exc:
            return DetectedFrame(frame, exc.status, str(exc), [])
        except Exception as exc:  # one bad frame never stops a run
            return DetectedFrame(frame, "error", traceback.format_exception_only(type(exc), exc)[-1].strip(), [])
        sel = det.selection
        keep = sel.ok or (self.include_ambiguous and sel.status == "ambiguous" and sel.has_guess)
        return DetectedFrame(
            frame,
            sel.status,
            sel.detail,
            _rows(frame, sel) if keep else [],
            n_blobs=(len(det.blobs_a), len(det.blobs_b)),
            used_roi=bool(det.used_roi),
            selection=sel,
        )


def _ledger_path(out: Path) -> Path:
    """``OUT.partial.frames``: every frame's status while the run goes on."""
    p = partial_path(out)
    return p.with_name(p.name + ".frames")


def detect_dataset(
    ds: Dataset,
    out: str | os.PathLike,
    config: DetectorConfig = DetectorConfig(),
    *,
    include_ambiguous: bool = False,
    overwrite: bool = False,
    resume: bool = False,
    report: str | os.PathLike | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> DetectSummary:
    """Detect and label the LEDs of every frame pair of ``ds``; write the centroids CSV ``out``.

    Args:
        ds: the dataset (:func:`markercl.dataset.load_dataset`).
        out: the centroids CSV to write.
        config: detection options.
        include_ambiguous: also write the best guess of ``ambiguous`` frames.
        overwrite: replace an existing ``out``.
        resume: continue an interrupted run (``OUT.partial``); its finished frames are not redone.
        report: optional CSV of every frame's status (``frame,status,detail,n_blobs_a,n_blobs_b``).
        workers: worker processes (``None``: all cores).
        progress: called with ``(done, total)`` after each frame.

    Raises:
        MarkerclError: ``out`` exists (without ``overwrite``); the dataset cannot be paired; an
            interrupted run exists (without ``resume`` or ``overwrite``) or had other settings.
        BagError: a bag of the dataset is damaged part way: raised after the frames before the
            damage were detected and written (``exc.summary`` is the :class:`DetectSummary`).
    """
    out = Path(out)
    run = RunOutput(
        out,
        f"detector={config!r}\ninclude_ambiguous={include_ambiguous}\n",
        resume=resume,
        overwrite=overwrite,
        finished_final="is a finished run: there is nothing to resume (pass --overwrite to redo it)",
    )
    t0 = time.perf_counter()
    source = open_source(ds)  # image folders, videos or ROS bags
    run.start()
    ledger_path = _ledger_path(out)
    if not run.continuing:
        ledger_path.unlink(missing_ok=True)
    ledger = RowStream(out, REPORT_COLUMNS, resume=run.continuing, path=ledger_path)
    done_frames = ledger.done
    # rows of a frame whose status was not written yet (the run stopped between the two) are redone
    rows = RowStream(out, DETECT_COLUMNS, resume=run.continuing, keep=done_frames.__contains__)
    statuses: Counter = Counter(r[1] for r in done_frames.values())
    problems = [FrameProblem(r[0], r[1], r[2]) for r in done_frames.values() if r[1] != "ok"]
    counts = {"rows": sum(1 for _ in _data_lines(rows.path)), "roi": 0, "done": len(done_frames)}
    total = len(source)

    def emit(res: DetectedFrame) -> None:
        if res.rows:
            for row in res.rows:
                rows.write(row)
            counts["rows"] += len(res.rows)
        ledger.write(res.report_row())
        statuses[res.status] += 1
        counts["roi"] += int(res.used_roi)
        if res.status != "ok":
            problems.append(FrameProblem(res.frame, res.status, res.detail))
        counts["done"] += 1
        if progress is not None:
            progress(counts["done"], total)

    job = DetectJob(ds.rig_a, ds.rig_b, config, include_ambiguous)
    try:
        run_frames(source.frames(skip=done_frames), total - len(done_frames), job, emit, workers=workers)
    except BaseException:
        rows.close()
        ledger.close()  # both kept: a later --resume continues them
        raise
    rows.finish()
    ledger.close()
    if report is not None:
        atomic_write_text(report, ledger.path.read_text(encoding="utf-8"))
    ledger.path.unlink()
    run.done()
    summary = DetectSummary(
        out=out,
        n_frames=len(source),
        statuses=statuses,
        n_rows=counts["rows"],
        seconds=time.perf_counter() - t0,
        problems=problems,
        pairing=source.report.summary(),
        roi_frames=counts["roi"],
    )
    if source.error is not None:  # a damaged bag: the frames before the damage are written
        source.error.summary = summary
        raise source.error
    return summary


def _data_lines(path: Path):
    """The rows (after the header) of a streamed CSV."""
    with open(path, encoding="utf-8") as f:
        next(f, None)
        for line in f:
            if line.strip():
                yield line
