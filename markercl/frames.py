"""Frames of a dataset: listing, timestamps, pairing A with B, reading images and videos.

Pairing (``dataset.yaml`` ``pairing``, ``docs/datasets.md``):

``stem`` (default)
    ``a/000123.png`` pairs with ``b/000123.png``. A stem present in one folder
    only still yields a pair with the partner missing.
``timestamp``
    Each A frame pairs with the B frame nearest in time, one to one, when
    they are within ``tolerance`` seconds. Timestamps come from the rig's
    ``timestamps`` file (``frame,timestamp``), from a video's frame times,
    or from the file names (the last number in the stem, in ``unit``).
``index``
    The k-th frame of A with the k-th frame of B (sorted by name; the usual
    choice for two videos started together).

Sources: a run walks a :class:`FrameSource`, a stream of :class:`SourceFrame` items (the
frame's name, each camera's own timestamp, and each image or a reference to read it).
:class:`DatasetSource` is the source of a ``dataset.yaml`` with image folders, videos or ROS
bags (any mix: each rig's frames come from its own kind); another source (a live camera)
yields the same items, and nothing after it changes.

ROS bags (``docs/ros.md``): a rig's frames are the messages of its ``image_topic``, named by
their header stamp in nanoseconds (``frame`` ``1712345678123456789``), timed by it in seconds.
An index pass reads every header first (no image decoded, :mod:`markercl.ros.source`); then
the messages of the frames to do are read in the frames' order, one pass, and handed
undecoded to whoever processes the frame (the workers decode them).

Reading: images in PNG, JPEG, TIFF, BMP, PNM, 8 or 16 bit, grey or colour;
videos through OpenCV's ``VideoCapture``. Problems are reported as a
:class:`FrameReadError` whose ``status`` is the machine-readable reason that
goes into the output (``missing_image``, ``unreadable_image``,
``empty_image``, ``wrong_image_size``), never as an exception that stops a run.
"""

from __future__ import annotations

import bisect
import csv
import math
import os
import re
from abc import ABC, abstractmethod
from collections.abc import Container, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl.dataset import IMAGE_EXTENSIONS, Dataset, RigSource
from markercl.errors import DatasetError

if TYPE_CHECKING:
    from markercl.ros.source import BagRigs

__all__ = [
    "FrameRef",
    "FramePair",
    "PairingReport",
    "FrameReadError",
    "natural_key",
    "list_images",
    "read_timestamps",
    "timestamp_from_stem",
    "pair_frames",
    "read_image",
    "check_image",
    "VideoReader",
    "SourceFrame",
    "FrameSource",
    "DatasetSource",
    "open_source",
]


# ------------------------------------------------------------------ listing
_NUM = re.compile(r"(\d+)")


def natural_key(s: str) -> list[tuple[int, int, str]]:
    """Sort key that orders ``frame2`` before ``frame10``."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t.lower()) for t in _NUM.split(s)]


def list_images(folder: Path) -> dict[str, Path]:
    """Image files of a folder by stem, naturally sorted.

    Raises:
        DatasetError: two images share a stem (``0001.png`` and ``0001.jpg``).
    """
    out: dict[str, Path] = {}
    with os.scandir(folder) as it:
        entries = [e for e in it if not e.name.startswith(".")]
    for e in entries:
        stem, ext = os.path.splitext(e.name)
        if ext.lower() not in IMAGE_EXTENSIONS or not e.is_file():
            continue
        if stem in out:
            raise DatasetError(folder, f"two images with the stem {stem!r}: {out[stem].name} and {e.name}")
        out[stem] = Path(e.path)
    return dict(sorted(out.items(), key=lambda kv: natural_key(kv[0])))


def read_timestamps(path: Path) -> dict[str, float]:
    """A timestamps file: CSV with header ``frame,timestamp`` (seconds); ``frame`` = file stem
    (or frame index for a video)."""
    out: dict[str, float] = {}
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None or [h.strip() for h in header[:2]] != ["frame", "timestamp"]:
                raise DatasetError(path, f"expected the header 'frame,timestamp', got {header!r}")
            for lineno, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) < 2:
                    raise DatasetError(path, f"line {lineno}: expected frame,timestamp, got {row!r}")
                try:
                    t = float(row[1])
                except ValueError:
                    raise DatasetError(path, f"line {lineno}: timestamp {row[1]!r} is not a number") from None
                if not math.isfinite(t):
                    raise DatasetError(path, f"line {lineno}: timestamp {row[1]!r} is not finite")
                key = row[0].strip()
                if key in out:
                    raise DatasetError(path, f"line {lineno}: frame {key!r} appears twice")
                out[key] = t
    except OSError as exc:
        raise DatasetError(path, f"cannot read: {exc}") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(path, f"not a text file: {exc}") from None
    return out


_FLOAT = re.compile(r"\d+(?:\.\d+)?")
_UNIT_SCALE = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def timestamp_from_stem(stem: str, unit: str = "auto") -> float | None:
    """Seconds from the last number in a file stem, or ``None`` if there is none.

    ``unit="auto"``: a number with a decimal point is seconds; an integer with
    19 digits is nanoseconds, 16 microseconds, 13 milliseconds (Unix epoch
    times as cameras and ROS write them), anything else seconds.
    """
    nums = _FLOAT.findall(stem)
    if not nums:
        return None
    s = nums[-1]
    if unit == "auto":
        if "." in s:
            unit = "s"
        else:
            n = len(s.lstrip("0")) or 1
            unit = "ns" if n >= 18 else "us" if n >= 15 else "ms" if n >= 12 else "s"
    if "." not in s and unit != "s":
        return int(s) * _UNIT_SCALE[unit]  # exact integer arithmetic before scaling
    return float(s) * _UNIT_SCALE[unit]


# ------------------------------------------------------------------ pairing
@dataclass(frozen=True)
class FrameRef:
    """Where one camera frame comes from: an image file, frame ``index`` of a video, or the
    message of ``topic`` stamped ``stamp_ns`` in the bag ``path`` (``stem`` is then that stamp
    in nanoseconds, ``timestamp`` in seconds)."""

    path: Path
    stem: str
    index: int | None = None  # video frame index
    timestamp: float | None = None
    topic: str | None = None  # bag topic
    stamp_ns: int | None = None  # bag message stamp (header.stamp, or the receive time)

    @property
    def is_video(self) -> bool:
        """True when the frame is one of a video's frames (it has an ``index``)."""
        return self.index is not None

    @property
    def is_bag(self) -> bool:
        """True when the frame is a message of a bag's image topic."""
        return self.topic is not None

    @property
    def where(self) -> str:
        """The frame's place for messages: the file, ``video#index``, or ``bag: topic at stamp``."""
        if self.is_bag:
            from markercl.ros._bag import format_time_ns

            return f"{self.path}: {self.topic} at {format_time_ns(self.stamp_ns)}"
        return f"{self.path}#{self.index}" if self.is_video else str(self.path)


@dataclass(frozen=True)
class FramePair:
    """One row of a run: A's and B's frame (either may be missing)."""

    frame: str
    a: FrameRef | None
    b: FrameRef | None
    timestamp: float | None = None
    skew: float | None = None  # t_b - t_a (seconds) when both are known

    @property
    def image_a(self) -> Path | None:
        """Rig A's image file of this pair (the video or bag for those), or None when A has no frame."""
        return None if self.a is None else self.a.path

    @property
    def image_b(self) -> Path | None:
        """Rig B's image file of this pair (the video or bag for those), or None when B has no frame."""
        return None if self.b is None else self.b.path


@dataclass
class PairingReport:
    """The pairs, and what could not be paired."""

    pairs: list[FramePair]
    mode: str
    unmatched_a: list[str] = field(default_factory=list)
    unmatched_b: list[str] = field(default_factory=list)
    tolerance: float | None = None
    warnings: list[str] = field(default_factory=list)  # e.g. a video that decodes fewer frames than it announces

    @property
    def n_complete(self) -> int:
        """The number of pairs with both images."""
        return sum(1 for p in self.pairs if p.a is not None and p.b is not None)

    def skew_stats(self) -> dict | None:
        """Median and largest absolute pairing skew (seconds), when timestamps are known."""
        s = np.array([abs(p.skew) for p in self.pairs if p.skew is not None])
        if s.size == 0:
            return None
        return {"median_abs_s": float(np.median(s)), "max_abs_s": float(np.max(s)), "n": int(s.size)}

    def summary(self) -> str:
        """One line on the pairing (frames, unmatched, skew), then one line per warning."""
        parts = [f"{len(self.pairs)} frames by {self.mode}, {self.n_complete} with both images"]
        if self.unmatched_a or self.unmatched_b:
            parts.append(f"unmatched: {len(self.unmatched_a)} of A, {len(self.unmatched_b)} of B")
        st = self.skew_stats()
        if st is not None:
            parts.append(f"pairing skew median {st['median_abs_s'] * 1e3:.3f} ms, max {st['max_abs_s'] * 1e3:.3f} ms")
        return "; ".join(parts) + "".join(f"\nWARNING: {w}" for w in self.warnings)


def _refs(src: RigSource, unit: str) -> list[FrameRef]:
    """The frames of one camera, in order, with their timestamps where known."""
    ts = read_timestamps(src.timestamps) if src.timestamps else {}
    if src.is_video:
        times = VideoReader.frame_times(src.images)
        refs = []
        for k, t in enumerate(times):
            stem = f"{k:06d}"
            t_file = ts.get(stem, ts.get(str(k)))
            refs.append(FrameRef(path=src.images, stem=stem, index=k, timestamp=t_file if t_file is not None else t))
        return refs
    refs = []
    for stem, path in list_images(src.images).items():
        refs.append(FrameRef(path=path, stem=stem, timestamp=ts.get(stem)))
    return refs


def _with_stem_times(refs: list[FrameRef], unit: str, where: str, timestamps_file=None) -> list[FrameRef]:
    """Every frame with a timestamp: from the timestamps file when the rig has one (then every image
    must be in it: mixing the file's clock with numbers in file names would pair wrongly), else from
    the number in the file name."""
    if timestamps_file is not None:
        missing = [r.stem for r in refs if r.timestamp is None]
        if missing:
            more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
            raise DatasetError(
                timestamps_file,
                f"pairing by timestamp: no line for image(s) "
                f"{', '.join(missing[:3])}{more}; every image needs its timestamp",
            )
        return refs
    out = []
    for r in refs:
        if r.timestamp is not None:
            out.append(r)
            continue
        t = timestamp_from_stem(r.stem, unit)
        if t is None:
            raise DatasetError(
                where,
                f"pairing by timestamp: no timestamp for frame {r.stem!r} "
                "(no timestamps file entry and no number in the file name)",
            )
        out.append(FrameRef(path=r.path, stem=r.stem, index=r.index, timestamp=t))
    return out


def _video_warning(src: RigSource, n_decoded: int) -> list[str]:
    """A video whose decoder drops damaged frames shifts every later frame: say so."""
    if not src.is_video:
        return []
    announced = VideoReader.announced_frames(src.images)
    if announced is None or announced <= n_decoded:
        return []
    return [
        f"{src.images}: its header announces {announced} frames but only {n_decoded} decode (damaged frames "
        f"are dropped by the decoder): the frames after the damage may be paired with the wrong frames of "
        f"the other camera; check the video, or pair by timestamps from a timestamps file"
    ]


def pair_frames(ds: Dataset, bags: BagRigs | None = None) -> PairingReport:
    """Pair A's and B's frames as ``ds.pairing`` says. See the module docstring.

    Args:
        ds: the dataset.
        bags: the :class:`markercl.ros.source.BagRigs` of its bag rigs, when it has any (made
            here if not given: it reads each bag's image headers once).
    """
    if ds.has_bag and bags is None:
        from markercl.ros.source import BagRigs

        bags = BagRigs(ds)
    refs_a = bags.refs("A") if ds.a.is_bag else _refs(ds.a, ds.pairing.unit)
    refs_b = bags.refs("B") if ds.b.is_bag else _refs(ds.b, ds.pairing.unit)
    report = _pair_refs(ds, refs_a, refs_b)
    report.warnings.extend(_video_warning(ds.a, len(refs_a)) + _video_warning(ds.b, len(refs_b)))
    if bags is not None:
        report.warnings.extend(bags.warnings)
    return report


def _pair_refs(ds: Dataset, refs_a: list[FrameRef], refs_b: list[FrameRef]) -> PairingReport:
    mode = ds.pairing.by
    if mode == "stem":
        if ds.a.is_video or ds.b.is_video:
            mode = "index"
        else:
            da, db = {r.stem: r for r in refs_a}, {r.stem: r for r in refs_b}
            stems = sorted(set(da) | set(db), key=natural_key)
            pairs = [_pair(s, da.get(s), db.get(s)) for s in stems]
            return PairingReport(
                pairs=pairs,
                mode="stem",
                unmatched_a=[s for s in da if s not in db],
                unmatched_b=[s for s in db if s not in da],
            )
    if mode == "index":
        n = max(len(refs_a), len(refs_b))
        pairs = []
        for k in range(n):
            ra = refs_a[k] if k < len(refs_a) else None
            rb = refs_b[k] if k < len(refs_b) else None
            name = ra.stem if ra is not None else rb.stem
            pairs.append(_pair(name, ra, rb))
        return PairingReport(
            pairs=pairs,
            mode="index",
            unmatched_a=[r.stem for r in refs_a[len(refs_b) :]],
            unmatched_b=[r.stem for r in refs_b[len(refs_a) :]],
        )
    # by timestamp
    refs_a = _with_stem_times(
        refs_a, ds.pairing.unit, str(ds.a.timestamps or ds.a.images), ds.a.timestamps if not ds.a.is_video else None
    )
    refs_b = _with_stem_times(
        refs_b, ds.pairing.unit, str(ds.b.timestamps or ds.b.images), ds.b.timestamps if not ds.b.is_video else None
    )
    return _pair_by_time(refs_a, refs_b, ds.pairing.tolerance)


def _pair(name: str, ra: FrameRef | None, rb: FrameRef | None) -> FramePair:
    ta = ra.timestamp if ra is not None else None
    tb = rb.timestamp if rb is not None else None
    skew = (tb - ta) if (ta is not None and tb is not None) else None
    if ra is not None and rb is not None and ra.stamp_ns is not None and rb.stamp_ns is not None:
        skew = (rb.stamp_ns - ra.stamp_ns) * 1e-9  # exact: epoch seconds as floats keep 0.2 us
    return FramePair(frame=name, a=ra, b=rb, timestamp=ta if ta is not None else tb, skew=skew)


def _pair_by_time(refs_a: list[FrameRef], refs_b: list[FrameRef], tol: float) -> PairingReport:
    """One-to-one nearest-time pairing within ``tol``: candidate pairs are taken
    in order of increasing time difference (greedy optimal for 1-D nearest matching)."""
    a = sorted(refs_a, key=lambda r: r.timestamp)
    b = sorted(refs_b, key=lambda r: r.timestamp)
    tb = [r.timestamp for r in b]
    cands = []
    for i, r in enumerate(a):
        k = bisect.bisect_left(tb, r.timestamp - tol)
        while k < len(b) and tb[k] <= r.timestamp + tol:
            cands.append((abs(tb[k] - r.timestamp), i, k))
            k += 1
    cands.sort()
    match_a: dict[int, int] = {}
    used_b: set[int] = set()
    for _, i, k in cands:
        if i in match_a or k in used_b:
            continue
        match_a[i] = k
        used_b.add(k)
    pairs = []
    for i, r in enumerate(a):
        pairs.append(_pair(r.stem, r, b[match_a[i]] if i in match_a else None))
    names = {p.frame for p in pairs}
    for k, r in enumerate(b):
        if k not in used_b:
            name = r.stem if r.stem not in names else f"B:{r.stem}"
            pairs.append(_pair(name, None, r))
    pairs.sort(key=lambda p: p.timestamp)
    return PairingReport(
        pairs=pairs,
        mode="timestamp",
        tolerance=tol,
        unmatched_a=[r.stem for i, r in enumerate(a) if i not in match_a],
        unmatched_b=[r.stem for k, r in enumerate(b) if k not in used_b],
    )


# ------------------------------------------------------------------ reading
class FrameReadError(Exception):
    """A frame that cannot be used; ``status`` goes into the output row."""

    def __init__(self, status: str, message: str):
        self.status = status
        super().__init__(message)


def read_image(path: Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read an image file as it is stored (8 or 16 bit, grey ``(H, W)`` or colour ``(H, W, 3)`` BGR).

    An alpha channel is dropped. ``expected_size`` is ``(width, height)`` from
    the calibration.

    Raises:
        FrameReadError: ``missing_image``, ``empty_image``, ``unreadable_image``
            (corrupt, truncated, not an image, unsupported depth) or
            ``wrong_image_size``.
    """
    import cv2

    p = Path(path)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise FrameReadError("missing_image", f"{p}: file not found") from None
    except OSError as exc:
        raise FrameReadError("unreadable_image", f"{p}: {exc}") from None
    if size == 0:
        raise FrameReadError("empty_image", f"{p}: empty file")
    try:
        data = np.fromfile(str(p), dtype=np.uint8)
    except OSError as exc:
        raise FrameReadError("unreadable_image", f"{p}: {exc}") from None
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise FrameReadError("unreadable_image", f"{p}: not a readable image (corrupt, truncated or unknown format)")
    return check_image(img, p, expected_size)


def check_image(img: np.ndarray, where: Path | str, expected_size: tuple[int, int] | None) -> np.ndarray:
    """Normalise channels (drop alpha) and check depth and size; see :func:`read_image`."""
    if img.dtype not in (np.uint8, np.uint16):
        if img.dtype == np.float32 or img.dtype == np.float64:
            pass  # float TIFFs: accepted as they are (linear intensities)
        else:
            raise FrameReadError("unreadable_image", f"{where}: unsupported pixel type {img.dtype}")
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[:, :, :3]
        elif img.shape[2] == 1:
            img = img[:, :, 0]
        elif img.shape[2] != 3:
            raise FrameReadError("unreadable_image", f"{where}: {img.shape[2]} channels")
    elif img.ndim != 2:
        raise FrameReadError("unreadable_image", f"{where}: not a 2-D image (shape {img.shape})")
    if img.ndim == 3:
        img = _grey_if_channels_equal(img)
    if expected_size is not None:
        w, h = expected_size
        if img.shape[1] != w or img.shape[0] != h:
            raise FrameReadError(
                "wrong_image_size", f"{where}: image is {img.shape[1]}x{img.shape[0]}, the calibration is for {w}x{h}"
            )
    return img


def _grey_if_channels_equal(img: np.ndarray) -> np.ndarray:
    """One channel of a grey picture stored with three equal channels (BMP, JPEG or PPM exports, most
    decoded videos), so that detection does not count three copies of the same noise as three
    independent measurements (which made its uncertainties too small). Colour images come back as they are.
    A few rows are compared first, so a colour image costs almost nothing."""
    rows = img[:: max(1, img.shape[0] // 16)]
    if not (np.array_equal(rows[..., 0], rows[..., 1]) and np.array_equal(rows[..., 0], rows[..., 2])):
        return img
    if img.dtype in (np.uint8, np.uint16):
        import cv2

        b, g, r = cv2.split(img)
        if cv2.norm(b, g, cv2.NORM_INF) == 0 and cv2.norm(b, r, cv2.NORM_INF) == 0:
            return b
    elif np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 0], img[..., 2]):
        return np.ascontiguousarray(img[..., 0])
    return img


class VideoReader:
    """Sequential reading of a video file (one per camera) with OpenCV."""

    def __init__(self, path: Path):
        import cv2

        self.path = Path(path)
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise DatasetError(self.path, "OpenCV cannot open this video")
        self._next = 0

    @staticmethod
    def frame_times(path: Path) -> list[float | None]:
        """Timestamps (seconds) of every frame, from the container; ``None`` where unknown.

        This decodes the whole video once (grab only, no conversion)."""
        import cv2

        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise DatasetError(path, "OpenCV cannot open this video")
        times = []
        try:
            while cap.grab():
                ms = cap.get(cv2.CAP_PROP_POS_MSEC)
                times.append(ms / 1000.0 if ms is not None and ms >= 0 else None)
        finally:
            cap.release()
        if not times:
            raise DatasetError(path, "the video has no readable frames")
        return times

    @staticmethod
    def announced_frames(path: Path) -> int | None:
        """The frame count the container's header gives, or ``None`` if it gives none."""
        import cv2

        cap = cv2.VideoCapture(str(path))
        try:
            n = cap.get(cv2.CAP_PROP_FRAME_COUNT) if cap.isOpened() else 0
        finally:
            cap.release()
        return int(n) if n and n > 0 else None

    @staticmethod
    def frame_size(path: Path) -> tuple[int, int] | None:
        """``(width, height)`` the container's header gives, or ``None`` (not a video OpenCV opens)."""
        import cv2

        cap = cv2.VideoCapture(str(path))
        try:
            if not cap.isOpened():
                return None
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        finally:
            cap.release()
        return (w, h) if w > 0 and h > 0 else None

    def read(self, index: int) -> np.ndarray:
        """Frame ``index``; frames must be requested in increasing order (skips forward)."""
        import cv2

        if index < self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            self._next = index
        while self._next < index:
            if not self._cap.grab():
                raise FrameReadError("unreadable_image", f"{self.path}: frame {index} is beyond the end")
            self._next += 1
        ok, img = self._cap.read()
        self._next += 1
        if not ok or img is None:
            raise FrameReadError("unreadable_image", f"{self.path}: cannot decode frame {index}")
        return img

    def close(self) -> None:
        """Release the video file."""
        self._cap.release()


# ------------------------------------------------------------------ sources
@dataclass(frozen=True, eq=False)
class SourceFrame:
    """One item of a :class:`FrameSource`: a frame pair as a run sees it.

    ``pair`` names the frame and gives each camera's :class:`FrameRef` with that image's own
    timestamp (``pair.a.timestamp``, ``pair.b.timestamp``; ``pair.timestamp`` is the pair's, A's
    when known). An image is either already decoded (``image_a`` / ``image_b``: videos and other
    sources that must be decoded in order, in the process that reads them) or read later from its
    reference by :meth:`images` (image files: read by the worker that processes the frame).
    ``error_a`` / ``error_b`` hold a decoding failure of the source, reported when the frame is
    processed. ``message_a`` / ``message_b`` are a bag's undecoded messages
    (:class:`markercl.ros.ImageMessage`: picklable, decoded by :meth:`images` wherever the frame
    is processed, with numpy and OpenCV only).
    """

    pair: FramePair
    image_a: np.ndarray | None = None
    image_b: np.ndarray | None = None
    error_a: FrameReadError | None = None
    error_b: FrameReadError | None = None
    message_a: object | None = None
    message_b: object | None = None

    @property
    def frame(self) -> str:
        """The frame's name (the pair's ``frame``)."""
        return self.pair.frame

    @property
    def time_a(self) -> float | None:
        """Rig A's image time (seconds), when known."""
        return None if self.pair.a is None else self.pair.a.timestamp

    @property
    def time_b(self) -> float | None:
        """Rig B's image time (seconds), when known."""
        return None if self.pair.b is None else self.pair.b.timestamp

    def images(self, size_a: tuple[int, int] | None, size_b: tuple[int, int] | None) -> tuple[np.ndarray, np.ndarray]:
        """Both images, checked against the calibrations' ``(width, height)``.

        Raises:
            FrameReadError: an image is missing, unreadable, empty or of the wrong size.
        """
        return (
            _one_image("A", self.pair.a, self.image_a, self.error_a, size_a, self.message_a),
            _one_image("B", self.pair.b, self.image_b, self.error_b, size_b, self.message_b),
        )


def _one_image(which: str, ref: FrameRef | None, img, error, size, message=None) -> np.ndarray:
    if ref is None:
        raise FrameReadError("missing_image", f"no image from camera {which} for this frame")
    if error is not None:
        raise error
    if img is not None:
        return check_image(img, ref.where, size)
    if message is not None:
        from markercl.ros.images import decode_image

        return check_image(decode_image(message), ref.where, size)
    if ref.is_video:
        raise FrameReadError("unreadable_image", f"{ref.path}: frame {ref.index} was not decoded")
    if ref.is_bag:
        raise FrameReadError("unreadable_image", f"{ref.where}: the message was not read")
    return read_image(ref.path, size)


class FrameSource(ABC):
    """A stream of frame pairs, in the order they are to be processed (time order).

    A source knows its frames before it is read (:attr:`report`: the pairs, their number, what
    could not be paired), and :meth:`frames` yields them as :class:`SourceFrame` items, decoding
    in order what cannot be read at random (videos, bags). Frames named in ``skip`` (those a
    resumed run already has) are yielded by no one and cost (almost) nothing.
    """

    report: PairingReport
    #: an error to raise once the run's outputs are finished: the source could not give every
    #: frame (a damaged bag; read up to the damage). Set by the time :meth:`frames` ends.
    error: Exception | None = None

    def __len__(self) -> int:
        return len(self.report.pairs)

    @property
    def decodes_in_order(self) -> bool:
        """Whether :meth:`frames` decodes images itself (then it runs in the main process and
        hands the pixels to the workers); ``False``: workers read the files."""
        return False

    @abstractmethod
    def frames(self, skip: Container[str] = ()) -> Iterator[SourceFrame]:
        """The frames not in ``skip``, in order."""


class DatasetSource(FrameSource):
    """The frames of a ``dataset.yaml``: image folders, videos or ROS bags, paired as
    ``ds.pairing`` says.

    Video frames are decoded here, in order, one reader per video; image files are left to be
    read by whoever processes the frame; a bag's messages are read here, in the frames' order
    (one pass per bag, both rigs of one bag together), and decoded by whoever processes the
    frame. A damaged bag gives the frames before the damage, then :attr:`error`.

    Raises:
        BagError: a bag that cannot be opened, or damaged before its first image.
    """

    def __init__(self, ds: Dataset, report: PairingReport | None = None):
        self.dataset = ds
        self.bags = None
        self.error = None
        if ds.has_bag:
            from markercl.ros.source import BagRigs

            self.bags = BagRigs(ds)  # the index pass: every image header, no image decoded
            self.error = self.bags.damage
        self.report = pair_frames(ds, self.bags) if report is None else report

    @property
    def decodes_in_order(self) -> bool:
        """True when a rig reads a video or a bag: those frames are decoded here, in order."""
        return self.dataset.a.is_video or self.dataset.b.is_video or self.dataset.has_bag

    def frames(self, skip: Container[str] = ()) -> Iterator[SourceFrame]:
        """The frame pairs not in ``skip``, in order."""
        if not self.decodes_in_order:
            for p in self.report.pairs:
                if p.frame not in skip:
                    yield SourceFrame(p)
            return
        pairs = [p for p in self.report.pairs if p.frame not in skip]
        readers: dict[Path, VideoReader] = {}
        bag_reader = None if self.bags is None else self.bags.reader(pairs)
        try:
            for p in pairs:
                decoded = []
                for ref in (p.a, p.b):
                    if ref is None:
                        decoded.append((None, None, None))
                    elif ref.is_bag:
                        decoded.append((None, *bag_reader.take(ref)))
                    elif ref.is_video:
                        r = readers.get(ref.path)
                        if r is None:
                            r = readers[ref.path] = VideoReader(ref.path)
                        try:
                            decoded.append((r.read(ref.index), None, None))
                        except FrameReadError as exc:
                            decoded.append((None, None, exc))
                    else:
                        decoded.append((None, None, None))
                (ia, ma, ea), (ib, mb, eb) = decoded
                yield SourceFrame(p, image_a=ia, image_b=ib, error_a=ea, error_b=eb, message_a=ma, message_b=mb)
        finally:
            for r in readers.values():
                r.close()
            if bag_reader is not None:
                bag_reader.close()
                if self.error is None:
                    self.error = bag_reader.damage


def open_source(ds: Dataset) -> DatasetSource:
    """The frames of a dataset, paired (:class:`DatasetSource`; for bags, after the index pass).

    Raises:
        DatasetError: a dataset without a single frame.
        BagError: a bag that cannot be read at all.
    """
    source = DatasetSource(ds)
    if not source.report.pairs:
        parts = []
        for k, src in (("A", ds.a), ("B", ds.b)):
            if src.is_bag:
                parts.append(f"rig {k}: no message on {src.image_topic} in {src.images}")
            else:
                parts.append(f"rig {k}: no images in {src.images}")
        if source.error is not None:
            raise source.error
        raise DatasetError(ds.path, "no frames to solve: " + "; ".join(parts))
    return source
