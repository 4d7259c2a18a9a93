"""``markercl detect``: every frame pair of a dataset to a labelled centroids CSV.

:func:`detect_dataset` is the one library call behind the command. It pairs
the frames (:func:`markercl.frames.pair_frames`), reads each pair, runs
:func:`markercl.detect.detect_pair` with the last ``ok`` selection of the
previous ``PRIOR_MAX_AGE`` (3) frames as prior (temporal rule, ROI), and
streams the rows to the output: exactly the
centroids format of :mod:`markercl.io.centroids` (``frame,camera,marker,u,v``)
followed by the extra columns ``sigma_px,status,labels_by,margin,chi2``.
One row per labelled LED; frames without an ``ok`` choice give no rows
(``include_ambiguous`` also writes the best guess of ``ambiguous`` frames,
marked in the ``status`` column), and are reported: unreadable or missing
images, no LEDs, inconsistent, ambiguous. A problem frame never stops the
run. The file is written to a temporary name and renamed at the end.
"""

from __future__ import annotations

import csv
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
from markercl.errors import MarkerclError
from markercl.frames import FrameReadError, VideoReader, pair_frames, read_image
from markercl.io.centroids import CENTROID_COLUMNS, centroid_rows
from markercl.io.files import atomic_open

__all__ = ["detect_dataset", "DetectSummary", "FrameProblem", "DETECT_COLUMNS"]

DETECT_COLUMNS = CENTROID_COLUMNS + ("sigma_px", "status", "labels_by", "margin", "chi2")
PRIOR_MAX_AGE = 3  # frames: the last ok selection is the prior (temporal rule, ROI) for this many frames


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
        return self.statuses.get("ok", 0)

    def text(self, max_problems: int = 10) -> str:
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


def detect_dataset(
    ds: Dataset,
    out: str | os.PathLike,
    config: DetectorConfig = DetectorConfig(),
    *,
    include_ambiguous: bool = False,
    overwrite: bool = False,
    report: str | os.PathLike | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> DetectSummary:
    """Detect and label the LEDs of every frame pair of ``ds``; write the centroids CSV ``out``.

    Args:
        ds: the dataset (:func:`markercl.dataset.load_dataset`).
        out: the centroids CSV to write.
        config: detection options.
        include_ambiguous: also write the best guess of ``ambiguous`` frames.
        overwrite: replace an existing ``out``.
        report: optional CSV of every frame's status (``frame,status,detail,n_blobs_a,n_blobs_b``).
        progress: called with ``(done, total)`` after each frame.

    Raises:
        MarkerclError: ``out`` exists (without ``overwrite``); the dataset cannot be paired.
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise MarkerclError(f"{out} exists: pass --overwrite to replace it")
    t0 = time.perf_counter()
    pairing = pair_frames(ds)
    pairs = pairing.pairs
    sizes = (ds.rig_a.camera.size, ds.rig_b.camera.size)
    readers: dict = {}
    statuses: Counter = Counter()
    problems: list[FrameProblem] = []
    n_rows = 0
    roi_frames = 0
    out.parent.mkdir(parents=True, exist_ok=True)
    rep_f = open(report, "w", newline="", encoding="utf-8") if report is not None else None
    try:
        rep_w = csv.writer(rep_f, lineterminator="\n") if rep_f is not None else None
        if rep_w is not None:
            rep_w.writerow(["frame", "status", "detail", "n_blobs_a", "n_blobs_b"])
        with atomic_open(out, "w") as f:  # the project's atomic write: an ordinary file mode, fsync, rename
            w = csv.writer(f, lineterminator="\n")
            w.writerow(DETECT_COLUMNS)
            prior, prior_age = None, 0
            for k, pair in enumerate(pairs):
                nblobs = ("", "")
                try:
                    imgs = []
                    for which, ref, size in (("A", pair.a, sizes[0]), ("B", pair.b, sizes[1])):
                        if ref is None:
                            raise FrameReadError("missing_image", f"no image from camera {which} for this frame")
                        if ref.is_video:
                            r = readers.get(ref.path)
                            if r is None:
                                r = readers[ref.path] = VideoReader(ref.path)
                            from markercl.frames import check_image

                            imgs.append(check_image(r.read(ref.index), f"{ref.path}#{ref.index}", size))
                        else:
                            imgs.append(read_image(ref.path, size))
                    det = detect_pair(imgs[0], imgs[1], ds.rig_a, ds.rig_b, config, prior=prior)
                    sel = det.selection
                    roi_frames += int(det.used_roi)
                    nblobs = (len(det.blobs_a), len(det.blobs_b))
                    status, detail = sel.status, sel.detail
                    if sel.ok or (include_ambiguous and sel.status == "ambiguous" and sel.has_guess):
                        rows = _rows(pair.frame, sel)
                        w.writerows(rows)
                        n_rows += len(rows)
                    if sel.ok:
                        prior, prior_age = sel, 0
                except FrameReadError as exc:
                    status, detail = exc.status, str(exc)
                except Exception as exc:  # one bad frame never stops a run
                    status = "error"
                    detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
                # the last ok selection stays the prior through a few frames without one
                prior_age += 1
                if prior_age > PRIOR_MAX_AGE:
                    prior = None
                statuses[status] += 1
                if status != "ok":
                    problems.append(FrameProblem(pair.frame, status, detail))
                if rep_w is not None:
                    rep_w.writerow([pair.frame, status, detail, nblobs[0], nblobs[1]])
                if progress is not None:
                    progress(k + 1, len(pairs))
    finally:
        if rep_f is not None:
            rep_f.close()
        for r in readers.values():
            r.close()
    return DetectSummary(
        out=out,
        n_frames=len(pairs),
        statuses=statuses,
        n_rows=n_rows,
        seconds=time.perf_counter() - t0,
        problems=problems,
        pairing=pairing.summary(),
        roi_frames=roi_frames,
    )
