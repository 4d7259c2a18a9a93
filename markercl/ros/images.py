"""Camera images from a bag: ``sensor_msgs/Image`` and ``sensor_msgs/CompressedImage``.

Two steps, so that decoding can run in worker processes:

1. reading (main process, needs rosbags): :class:`ImageStream` turns a topic's messages into
   :class:`ImageMessage` (header stamp, receive time, the encoding and the undecoded bytes),
   in receive-time order, streaming: one message in memory at a time (plus a short reorder
   buffer in :meth:`ImageStream.read`). An index pass (:meth:`ImageStream.index`) reads every
   header but decodes no image.
2. decoding (any process, needs only numpy and OpenCV): :func:`decode_image` gives the array
   markercl's detection takes, as :func:`markercl.frames.read_image` gives it for a file:
   ``(H, W)`` grey or ``(H, W, 3)`` BGR, ``uint8`` or ``uint16``, alpha dropped. Problems are a
   :class:`markercl.frames.FrameReadError` whose ``status`` goes into that frame's output row
   (``unsupported_encoding``, ``unreadable_image``, ``empty_image``); never an exception that
   ends a run.

Encodings (``sensor_msgs/image_encodings``): ``mono8``/``8UC1``, ``mono16``/``16UC1``
(``is_bigendian`` honoured), ``bgr8``/``8UC3``, ``rgb8``, ``bgra8``/``8UC4``, ``rgba8``,
``bgr16``/``16UC3``, ``rgb16``, ``bgra16``, ``rgba16``, ``bayer_rggb8``/``bggr8``/``gbrg8``/
``grbg8`` and their 16-bit forms (demosaiced with OpenCV to BGR, or to grey with
``bayer="grey"``), ``yuv422`` (UYVY) and ``yuv422_yuy2`` (YUYV) to BGR. Rows may be padded
(``step`` larger than ``width * bytes per pixel``). CompressedImage: ``format`` ``jpeg``,
``png`` or the ``image_transport`` form ``"rgb8; jpeg compressed bgr8"``, decoded with
``cv2.imdecode`` exactly as an image file is (``compressedDepth`` is not supported).

Frame names: the header stamp in nanoseconds (``str(stamp_ns)``); ``timestamp`` is
``stamp_ns * 1e-9`` seconds. With ``stamp="receive"`` the bag's receive time is used instead
(for drivers that leave ``header.stamp`` at zero).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.ros._bag import Bag, BagError, format_time_ns, normalize_type, open_bag, stamp_ns

__all__ = [
    "ImageMessage",
    "ImageIndex",
    "ImageStream",
    "BagImage",
    "decode_image",
    "iter_images",
    "first_image_size",
    "RAW_ENCODINGS",
    "IMAGE_TYPES",
]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")

# encoding -> (channels, bytes per channel, conversion)
_RAW = {
    "mono8": (1, 1, None),
    "8uc1": (1, 1, None),
    "mono16": (1, 2, None),
    "16uc1": (1, 2, None),
    "bgr8": (3, 1, None),
    "8uc3": (3, 1, None),
    "rgb8": (3, 1, "rgb"),
    "bgra8": (4, 1, None),
    "8uc4": (4, 1, None),
    "rgba8": (4, 1, "rgb"),
    "bgr16": (3, 2, None),
    "16uc3": (3, 2, None),
    "rgb16": (3, 2, "rgb"),
    "bgra16": (4, 2, None),
    "16uc4": (4, 2, None),
    "rgba16": (4, 2, "rgb"),
    "bayer_rggb8": (1, 1, "RGGB"),
    "bayer_bggr8": (1, 1, "BGGR"),
    "bayer_gbrg8": (1, 1, "GBRG"),
    "bayer_grbg8": (1, 1, "GRBG"),
    "bayer_rggb16": (1, 2, "RGGB"),
    "bayer_bggr16": (1, 2, "BGGR"),
    "bayer_gbrg16": (1, 2, "GBRG"),
    "bayer_grbg16": (1, 2, "GRBG"),
    "yuv422": (2, 1, "UYVY"),
    "uyvy": (2, 1, "UYVY"),
    "yuv422_yuy2": (2, 1, "YUY2"),
    "yuyv": (2, 1, "YUY2"),
}
RAW_ENCODINGS = tuple(k for k in _RAW if not k[0].isdigit())

# OpenCV names Bayer patterns by the second row; the RGGB-style aliases (OpenCV >= 4.5) name the
# first row, as ROS does: COLOR_BayerRGGB2BGR == COLOR_BayerBG2BGR, the conversion cv_bridge uses
# for bayer_rggb8.
_BAYER_BGR = {
    "RGGB": "COLOR_BayerBG2BGR",
    "BGGR": "COLOR_BayerRG2BGR",
    "GBRG": "COLOR_BayerGR2BGR",
    "GRBG": "COLOR_BayerGB2BGR",
}
_BAYER_GREY = {k: v.replace("2BGR", "2GRAY") for k, v in _BAYER_BGR.items()}


@dataclass(frozen=True, eq=False)
class ImageMessage:
    """One image message, not yet decoded; picklable, needs no rosbags to decode.

    Attributes:
        stamp_ns: the frame's time (header stamp, or receive time with ``stamp="receive"``).
        log_ns: the bag's receive time of the message.
        topic: the topic; frame_id: ``header.frame_id``.
        compressed: a ``CompressedImage`` (``encoding`` then holds its ``format``).
        encoding, width, height, step, is_bigendian: the ``Image`` fields.
        data: the payload, ``(n,)`` uint8.
        error: why the message could not be deserialised ("" if it could); decoding it gives
            ``unreadable_image``.
        bag: the bag's path (for messages).
    """

    stamp_ns: int
    log_ns: int
    topic: str
    compressed: bool
    encoding: str
    width: int = 0
    height: int = 0
    step: int = 0
    is_bigendian: bool = False
    data: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    frame_id: str = ""
    error: str = ""
    bag: str = ""

    @property
    def name(self) -> str:
        """The frame's name in markercl's outputs: the stamp in nanoseconds."""
        return str(self.stamp_ns)

    @property
    def timestamp(self) -> float:
        """The stamp in seconds."""
        return self.stamp_ns * 1e-9

    @property
    def where(self) -> str:
        """Where the message is, for error messages: bag, topic and stamp."""
        return f"{self.bag}: {self.topic} at {format_time_ns(self.stamp_ns)}"


def _frame_error(status: str, message: str) -> Exception:
    from markercl.frames import FrameReadError

    return FrameReadError(status, message)


def decode_image(msg: ImageMessage, *, bayer: str = "bgr") -> np.ndarray:
    """The image of a message, as :func:`markercl.frames.read_image` gives an image file.

    Args:
        msg: from :class:`ImageStream`.
        bayer: ``"bgr"`` (demosaic to colour, the default) or ``"grey"`` (demosaic to grey).

    Returns:
        ``(H, W)`` or ``(H, W, 3)`` BGR, ``uint8`` or ``uint16``; a fresh array (not a view of
        ``msg.data``).

    Raises:
        FrameReadError: ``unsupported_encoding``, ``unreadable_image`` (malformed message, data
            shorter than ``step * height``, a compressed image OpenCV cannot decode) or
            ``empty_image``.
    """
    import cv2

    where = msg.where
    if msg.error:
        raise _frame_error("unreadable_image", f"{where}: {msg.error}")
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if msg.compressed:
        fmt = msg.encoding.lower()
        if "compresseddepth" in fmt:
            raise _frame_error(
                "unsupported_encoding", f"{where}: CompressedImage format {msg.encoding!r} (depth) is not supported"
            )
        kind = fmt.split(";")[-1].strip().split(" ")[0] if ";" in fmt else fmt.strip()
        if kind not in ("jpeg", "jpg", "png", ""):
            raise _frame_error(
                "unsupported_encoding",
                f"{where}: CompressedImage format {msg.encoding!r}; supported: jpeg, png",
            )
        if data.size == 0:
            raise _frame_error("empty_image", f"{where}: empty CompressedImage")
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if img is None or img.size == 0:
            raise _frame_error("unreadable_image", f"{where}: OpenCV cannot decode this {msg.encoding!r} image")
        if img.ndim == 3 and img.shape[2] == 4:
            img = img[:, :, :3]
        return np.ascontiguousarray(img)
    enc = msg.encoding.strip()
    spec = _RAW.get(enc.lower())
    if spec is None:
        raise _frame_error("unsupported_encoding", f"{where}: encoding {enc!r}; supported: {', '.join(RAW_ENCODINGS)}")
    ch, depth, conv = spec
    w, h, step = int(msg.width), int(msg.height), int(msg.step)
    if w <= 0 or h <= 0:
        raise _frame_error("empty_image", f"{where}: image of {w}x{h} pixels")
    row = w * ch * depth
    if step < row:
        raise _frame_error("unreadable_image", f"{where}: step {step} is less than width x bytes per pixel = {row}")
    if data.size < step * (h - 1) + row:
        raise _frame_error(
            "unreadable_image", f"{where}: {data.size} bytes of data for {h} rows of step {step} (truncated message)"
        )
    if data.size >= step * h:
        rows = data[: step * h].reshape(h, step)[:, :row]
    else:  # the last row without its padding
        rows = np.lib.stride_tricks.as_strided(data, shape=(h, row), strides=(step, 1), writeable=False)
    if depth == 2:  # a native-endian copy
        img = np.ascontiguousarray(rows).view(">u2" if msg.is_bigendian else "<u2").astype(np.uint16)
    else:
        img = rows
    if conv in ("UYVY", "YUY2"):
        if w % 2:
            raise _frame_error("unreadable_image", f"{where}: {enc} needs an even width, got {w}")
        yuv = np.ascontiguousarray(img).reshape(h, w, 2)
        return cv2.cvtColor(yuv, cv2.COLOR_YUV2BGR_UYVY if conv == "UYVY" else cv2.COLOR_YUV2BGR_YUY2)
    img = img.reshape((h, w) if ch == 1 else (h, w, ch))
    if conv in _BAYER_BGR:
        table = _BAYER_GREY if bayer in ("grey", "gray", "mono") else _BAYER_BGR
        return cv2.cvtColor(np.ascontiguousarray(img), getattr(cv2, table[conv]))
    if ch == 4:
        img = img[:, :, :3]
    if conv == "rgb":
        img = img[:, :, ::-1]
    if np.shares_memory(img, data):
        return np.array(img, order="C")
    return np.ascontiguousarray(img)


# ------------------------------------------------------------------------------------- reading
def _message_from(
    bag: Bag, topic: str, msgtype: str, log_ns: int, raw: bytes, stamp: str, decoded=None
) -> ImageMessage:
    """The :class:`ImageMessage` of one raw message (``decoded``: the message already deserialised)."""
    compressed = normalize_type(msgtype) == "sensor_msgs/msg/CompressedImage"
    try:
        m = bag.deserialize(raw, msgtype) if decoded is None else decoded
        t = stamp_ns(m.header.stamp) if stamp == "header" else int(log_ns)
        if compressed:
            return ImageMessage(
                t, int(log_ns), topic, True, str(m.format), data=m.data, frame_id=m.header.frame_id, bag=str(bag.path)
            )
        return ImageMessage(
            t,
            int(log_ns),
            topic,
            False,
            str(m.encoding),
            int(m.width),
            int(m.height),
            int(m.step),
            bool(m.is_bigendian),
            m.data,
            m.header.frame_id,
            bag=str(bag.path),
        )
    except Exception as exc:  # a malformed message: that frame's status, the stream goes on
        detail = " ".join(str(a) for a in getattr(exc, "args", ())) or exc.__class__.__name__
        return ImageMessage(
            int(log_ns),
            int(log_ns),
            topic,
            compressed,
            "",
            error=f"cannot deserialise the message: {detail}",
            bag=str(bag.path),
        )


@dataclass(frozen=True, eq=False)
class ImageIndex:
    """Every message of one image topic, from :meth:`ImageStream.index`: no image decoded.

    Attributes:
        topic, msgtype: the topic and its type.
        stamp_ns: ``(N,)`` int64 frame times (header stamps, or receive times), in receive order,
            duplicates removed (see ``warnings``).
        log_ns: ``(N,)`` int64 receive times of the same messages.
        width, height, encoding: of the first message (0, 0, "" if none could be read).
        warnings: duplicate or zero stamps, stamps that go back in time.
        error: a damaged bag: the message of the :class:`BagError` the index pass ended with
            (the index then holds the messages before the damage), else "".
        damage: that :class:`BagError` itself (None if the bag read to its end).
        camera_info_warnings: what the camera_info topics checked in the same pass say
            (:meth:`ImageStream.index` with ``camera_info``): later messages that differ.
    """

    bag: Path
    topic: str
    msgtype: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    width: int = 0
    height: int = 0
    encoding: str = ""
    warnings: tuple[str, ...] = ()
    error: str = ""
    damage: BagError | None = None
    camera_info_warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @property
    def names(self) -> list[str]:
        """The frame names: each message's stamp in nanoseconds, as text."""
        return [str(int(t)) for t in self.stamp_ns]

    @property
    def timestamps(self) -> np.ndarray:
        """``(N,)`` seconds."""
        return self.stamp_ns * 1e-9


class ImageStream:
    """The image topics of one bag, read in one pass each.

    Args:
        path: the bag (see :func:`markercl.ros.open_bag`).
        topics: image topics (``Image`` or ``CompressedImage``); two rigs in one bag are read
            in one pass.
        stamp: ``"header"`` (default) or ``"receive"``: which time names a frame.
        camera_info: ``sensor_msgs/CameraInfo`` topics to check in the index pass (their later
            messages against the first: a recalibration during the recording is a warning in
            :attr:`ImageIndex.camera_info_warnings`), so that the bag is read once for both.

    Raises:
        BagError: a topic is not in the bag (the message lists the topics there are with their
            types and counts) or is not an image topic.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        topics: Sequence[str],
        *,
        stamp: str = "header",
        camera_info: Sequence[str] = (),
    ):
        from markercl.ros.camera_info import CAMERA_INFO_TYPE

        if stamp not in ("header", "receive"):
            raise ValueError(f"stamp must be 'header' or 'receive', got {stamp!r}")
        self.path = Path(path)
        self.topics = list(dict.fromkeys(topics))
        self.stamp = stamp
        self.camera_info = list(dict.fromkeys(camera_info))
        with open_bag(self.path) as bag:
            for t in self.topics:
                bag.connections(t, IMAGE_TYPES, what="image topic")
            for t in self.camera_info:
                bag.connections(t, (CAMERA_INFO_TYPE,), what="camera_info topic")
            self.types = {t: bag.topic_types()[t] for t in self.topics}
            self.notes = list(bag.notes)
        self._index: dict[str, ImageIndex] | None = None

    # -- the index pass
    def index(self) -> dict[str, ImageIndex]:
        """Read every header of the topics (no image is decoded): stamps and receive times.

        A damaged bag ends the pass; the index then holds the messages before the damage and
        its ``error`` says where (the pipeline processes those frames, then reports it).
        """
        if self._index is not None:
            return self._index
        from markercl.ros.camera_info import CAMERA_INFO_TYPE, CameraInfoChecker

        stamps: dict[str, list[int]] = {t: [] for t in self.topics}
        logs: dict[str, list[int]] = {t: [] for t in self.topics}
        first: dict[str, ImageMessage] = {}
        error = ""
        damage: BagError | None = None
        with open_bag(self.path) as bag:
            conns = [c for t in self.topics for c in bag.connections(t, IMAGE_TYPES)]
            checkers = {t: CameraInfoChecker(bag, t) for t in self.camera_info}
            conns += [c for t in self.camera_info for c in bag.connections(t, (CAMERA_INFO_TYPE,))]
            try:
                for conn, log_ns, raw in bag.messages(conns):
                    chk = checkers.get(conn.topic)
                    if chk is not None:
                        chk.add(conn.msgtype, raw)
                        continue
                    t = self._header_time(bag, conn.msgtype, raw, log_ns)
                    stamps[conn.topic].append(t)
                    logs[conn.topic].append(int(log_ns))
                    if conn.topic not in first:
                        m = _message_from(bag, conn.topic, conn.msgtype, log_ns, raw, self.stamp)
                        if not m.error:
                            first[conn.topic] = m
            except BagError as exc:
                error, damage = str(exc), exc
            if not error:  # messages the reader skipped without an error (a damaged record in a chunk)
                counts = bag.topic_counts()
                short = [(t, counts[t], len(stamps[t])) for t in self.topics if 0 < len(stamps[t]) < counts.get(t, 0)]
                short += [(t, counts[t], 0) for t in self.topics if not stamps[t] and counts.get(t, 0)]
                if short:
                    last = max((lg[-1] for lg in logs.values() if lg), default=None)
                    damage = BagError(
                        self.path,
                        "damaged: "
                        + "; ".join(f"its index lists {n} messages on {t}, {m} could be read" for t, n, m in short)
                        + f" (a record skipped inside the bag; last message read received at {format_time_ns(last)})",
                    )
                    error = str(damage)
            ci_warnings = tuple(c.result().warning for c in checkers.values() if c.first is not None and c.n_differ)
        out = {}
        for t in self.topics:
            s = np.array(stamps[t], dtype=np.int64)
            lg = np.array(logs[t], dtype=np.int64)
            s, lg, warns = _dedupe(s, lg, t, self.stamp)
            f = first.get(t)
            w, h, enc = (0, 0, "") if f is None else (f.width, f.height, f.encoding)
            if f is not None and f.compressed:
                w = h = 0
            out[t] = ImageIndex(self.path, t, self.types[t], s, lg, w, h, enc, tuple(warns), error, damage, ci_warnings)
        self._index = out
        return out

    def _header_time(self, bag: Bag, msgtype: str, raw: bytes, log_ns: int) -> int:
        if self.stamp == "receive":
            return int(log_ns)
        return self._time_of(self._deserialize(bag, msgtype, raw), log_ns)

    @staticmethod
    def _deserialize(bag: Bag, msgtype: str, raw: bytes):
        """The message, or None if it does not deserialise (its frame then reports the problem)."""
        try:
            return bag.deserialize(raw, msgtype)
        except Exception:  # a malformed message keeps its receive time; decoding it reports the problem
            return None

    def _time_of(self, decoded, log_ns: int) -> int:
        """The frame time of a deserialised message (its receive time if it did not deserialise)."""
        if self.stamp == "receive" or decoded is None:
            return int(log_ns)
        try:
            return stamp_ns(decoded.header.stamp)
        except Exception:  # no usable header: as a malformed message
            return int(log_ns)

    # -- streaming
    def messages(self, *, start_stamp_ns: int | None = None, start_log_ns: int | None = None) -> Iterator[ImageMessage]:
        """Every message of the topics in receive order, undecoded.

        Args:
            start_stamp_ns: skip messages whose frame time is earlier (read, not decoded).
            start_log_ns: start reading at this receive time (rosbags seeks there through the
                bag's index: the cheap way to resume, with ``log_ns`` from :meth:`index`).

        Raises:
            BagError: the bag is damaged past some point (after every message before it).
        """
        with open_bag(self.path) as bag:
            conns = [c for t in self.topics for c in bag.connections(t, IMAGE_TYPES)]
            for conn, log_ns, raw in bag.messages(conns, start_ns=start_log_ns):
                if start_stamp_ns is not None and self._header_time(bag, conn.msgtype, raw, log_ns) < start_stamp_ns:
                    continue
                yield _message_from(bag, conn.topic, conn.msgtype, log_ns, raw, self.stamp)

    def read(
        self, wanted: Iterable[tuple[str, int]], *, max_buffered: int = 64
    ) -> Iterator[tuple[tuple[str, int], ImageMessage]]:
        """The messages ``(topic, stamp_ns)`` in the order asked for, reading the bag once.

        ``wanted`` is typically the frame pairs of a run in time order (A's and B's message of
        each pair), without the frames a resumed run has done: reading starts at the earliest
        receive time among them (a seek, not a scan). Messages read ahead of their turn wait in
        a buffer; past ``max_buffered`` the furthest-ahead ones are dropped and fetched again
        by their receive time when their turn comes (so memory stays bounded even when the
        stamp order and the receive order disagree a lot).

        Yields:
            ``((topic, stamp_ns), message)``; a key the bag does not have (not in the index) is
            skipped.

        Raises:
            BagError: the bag is damaged past some point (after every message before it).
        """
        index = self.index()
        pos = {t: {int(s): int(lg) for s, lg in zip(ix.stamp_ns, ix.log_ns)} for t, ix in index.items()}
        order = [(t, int(s)) for t, s in wanted if t in pos and int(s) in pos[t]]
        if not order:
            return
        rank = {k: i for i, k in reversed(list(enumerate(order)))}
        start = min(pos[t][s] for t, s in order)
        buffer: dict[tuple[str, int], ImageMessage] = {}
        dropped: set[tuple[str, int]] = set()
        seen: set[tuple[str, int]] = set()
        damage: BagError | None = None
        i = 0
        with open_bag(self.path) as bag:
            conns = [c for t in self.topics for c in bag.connections(t, IMAGE_TYPES)]
            stream = bag.messages(conns, start_ns=start)
            exhausted = False
            while i < len(order):
                key = order[i]
                if key in buffer:
                    yield key, buffer.pop(key)
                    i += 1
                    continue
                if key in dropped or exhausted:
                    i += 1
                    if damage is None or key in dropped:
                        m = self._fetch(bag, conns, key, pos[key[0]][key[1]])
                        if m is not None:
                            yield key, m
                    continue
                try:
                    conn, log_ns, raw = next(stream)
                except StopIteration:
                    exhausted = True
                    continue
                except BagError as exc:  # yield what was read before the damage, then report it
                    exhausted, damage = True, exc
                    continue
                decoded = self._deserialize(bag, conn.msgtype, raw)
                t = self._time_of(decoded, log_ns)
                k = (conn.topic, t)
                if k not in rank or k in seen or rank[k] < i:
                    continue
                seen.add(k)
                buffer[k] = _message_from(bag, conn.topic, conn.msgtype, log_ns, raw, self.stamp, decoded)
                if len(buffer) > max_buffered:
                    far = max(buffer, key=rank.__getitem__)
                    if far != key:
                        del buffer[far]
                        dropped.add(far)
        if damage is not None:
            raise damage

    def _fetch(self, bag: Bag, conns, key: tuple[str, int], log_ns: int) -> ImageMessage | None:
        """One message again, by its receive time (an indexed seek)."""
        try:
            for conn, lg, raw in bag.messages(
                [c for c in conns if c.topic == key[0]], start_ns=log_ns, stop_ns=log_ns + 1
            ):
                if self._header_time(bag, conn.msgtype, raw, lg) == key[1]:
                    return _message_from(bag, conn.topic, conn.msgtype, lg, raw, self.stamp)
        except BagError:
            return None
        return None


def _dedupe(s: np.ndarray, lg: np.ndarray, topic: str, stamp: str):
    warns = []
    if s.size and stamp == "header" and np.all(s == 0):
        warns.append(
            f"{topic}: every header stamp is 0 (the driver does not stamp its images): "
            "name the frames by receive time instead (stamp: receive)"
        )
    _, first = np.unique(s, return_index=True)
    if first.size < s.size:
        keep = np.zeros(s.size, dtype=bool)
        keep[first] = True
        warns.append(
            f"{topic}: {s.size - first.size} messages repeat the stamp of an earlier one; "
            "only the first of each is used"
        )
        s, lg = s[keep], lg[keep]
    back = int(np.sum(np.diff(s) < 0)) if s.size > 1 else 0
    if back:
        warns.append(f"{topic}: {back} stamps go back in time (frames are still paired by their stamps)")
    return s, lg, warns


@dataclass(frozen=True, eq=False)
class BagImage:
    """One decoded frame of :func:`iter_images`: ``image`` is None where ``status`` is not ``ok``."""

    stamp_ns: int
    image: np.ndarray | None
    status: str = "ok"
    message: str = ""
    log_ns: int = 0

    @property
    def name(self) -> str:
        """The frame's name: its stamp in nanoseconds, as text."""
        return str(self.stamp_ns)

    @property
    def timestamp(self) -> float:
        """The stamp in seconds."""
        return self.stamp_ns * 1e-9


def iter_images(
    path: str | os.PathLike,
    topic: str,
    *,
    start_stamp_ns: int | None = None,
    stamp: str = "header",
    bayer: str = "bgr",
) -> Iterator[BagImage]:
    """Decoded images of one topic in receive order, one at a time (for scripts and ``detect``).

    A frame that cannot be decoded comes with its status and message, and the iteration goes
    on; a damaged bag ends it with :class:`BagError` after the frames before the damage.
    """
    for m in ImageStream(path, [topic], stamp=stamp).messages(start_stamp_ns=start_stamp_ns):
        try:
            img = decode_image(m, bayer=bayer)
        except Exception as exc:
            status = getattr(exc, "status", None)
            if status is None:
                raise
            yield BagImage(m.stamp_ns, None, status, str(exc), m.log_ns)
            continue
        yield BagImage(m.stamp_ns, img, "ok", "", m.log_ns)


def first_image_size(bag: Bag, topic: str, stamp: str = "header") -> tuple[int, int] | None:
    """``(width, height)`` of the first of a topic's first three images that decodes, or None.

    Reads only the start of the topic, in an open bag (for ``dataset.yaml`` loading: the image
    size of a calibration that gives none, and the check of one that does).

    Raises:
        BagError: no such image topic (the message lists the bag's topics).
    """
    from markercl.frames import FrameReadError

    conns = bag.connections(topic, IMAGE_TYPES, what="image topic")
    it = bag.messages(conns)
    try:
        for k, (conn, log_ns, raw) in enumerate(it):
            try:
                img = decode_image(_message_from(bag, conn.topic, conn.msgtype, log_ns, raw, stamp))
            except FrameReadError:
                if k >= 2:
                    return None
                continue
            return int(img.shape[1]), int(img.shape[0])
    except BagError:
        return None
    finally:
        it.close()
    return None
