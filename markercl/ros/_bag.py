"""Opening, listing, reading and writing ROS bags through ``rosbags`` (no ROS installation).

Every other module of :mod:`markercl.ros` goes through this one. ``rosbags`` is imported
inside the functions, so importing markercl (and ``markercl --help``) never loads it, and a
missing extra is one line: ``pip install "markercl[ros]"``.

What a path may be (:func:`bag_format`):

* a ROS 1 bag, ``*.bag``;
* a ROS 2 bag folder (``metadata.yaml`` and its ``.db3`` or ``.mcap`` files);
* one ROS 2 storage file, ``*.mcap`` or ``*.db3``, with or without the ``metadata.yaml`` of
  its folder (rosbags reads the file's own summary, or, for a ``.db3`` written by Humble and
  older, which stores no message definitions, the types of :data:`DEFAULT_ROS2_STORE`);
* a bag folder whose ``metadata.yaml`` is missing (``ros2 bag record`` killed before it wrote
  it) but that holds exactly one storage file: that file is read, with a note.

Times: every message has the bag's *receive* time (``log_ns``, when the recorder got it) and
most have a ``header.stamp`` (when the data was taken). markercl names frames by the header
stamp; rosbags' ``start=`` seeks by receive time.

Damage: a message that cannot be deserialised is the caller's per-message problem; a
container that cannot be read past some point (a cut file, a bad chunk checksum, a sqlite
page that is not a page) ends the iteration with a :class:`BagError` that names the bag and
the last good time, after every message before it was yielded. A ``.mcap`` file cut short
(the recorder died before it wrote the summary and footer) is read up to its last complete
record by rosbags' own summary-less scan (:class:`_TruncatedMcapReader`), then ends with
that error; a cut ROS 1 bag has lost its index, which rosbags cannot rebuild, so it is an
error at opening that says ``rosbag reindex``.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from markercl.errors import InputFileError, MarkerclError

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

__all__ = [
    "BagError",
    "RosbagsMissing",
    "require_rosbags",
    "bag_format",
    "is_bag_path",
    "Bag",
    "open_bag",
    "TopicInfo",
    "bag_topics",
    "format_topics",
    "BagWriter",
    "BAG_SUFFIXES",
    "DEFAULT_ROS2_STORE",
    "stamp_ns",
    "format_time_ns",
]

INSTALL_HINT = 'pip install "markercl[ros]"'
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
#: typestore for ROS 2 bags that carry no message definitions (sqlite3 bags of Humble and older)
DEFAULT_ROS2_STORE = "ROS2_HUMBLE"
# the rosbag2 format version rosbags writes (8 and 9 are supported by every ROS 2 from Humble on)
_ROS2_VERSION = 8


class BagError(InputFileError):
    """A ROS bag cannot be used: missing, not a bag, damaged, or the topic asked for is not in it."""


class RosbagsMissing(MarkerclError):
    """The optional dependency ``rosbags`` is not installed."""


def require_rosbags() -> None:
    """Raise :class:`RosbagsMissing` (one line, with the install command) if rosbags is missing."""
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise RosbagsMissing(f"reading and writing ROS bags needs the rosbags package: {INSTALL_HINT}") from None


def stamp_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time`` (``sec``, ``nanosec``) from either ROS version."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def format_time_ns(t_ns: int | None) -> str:
    """``1712345678.123456789 s``: exact seconds of a nanosecond time, for messages."""
    if t_ns is None:
        return "?"
    sign = "-" if t_ns < 0 else ""
    s, ns = divmod(abs(int(t_ns)), 1_000_000_000)
    return f"{sign}{s}.{ns:09d} s"


# ------------------------------------------------------------------------------------- opening
@dataclass(frozen=True)
class _Resolved:
    path: Path  # what rosbags opens
    fmt: str  # "ros1", "ros2-dir", "mcap", "db3"
    notes: tuple[str, ...] = ()


def is_bag_path(path: str | os.PathLike) -> bool:
    """Whether a path names a bag (by its suffix, or a folder with ``metadata.yaml``); does not
    open it and needs no rosbags: for deciding between a bag and a folder, CSV or video."""
    p = Path(path)
    if p.suffix in BAG_SUFFIXES or p.name.endswith(".bag.active"):
        return True
    return p.is_dir() and (p / "metadata.yaml").is_file()


def bag_format(path: str | os.PathLike) -> str:
    """``"ros1"``, ``"ros2-dir"``, ``"mcap"`` or ``"db3"`` for a path (see the module docstring).

    Raises:
        BagError: the path does not exist or is not a bag.
    """
    return _resolve(Path(path)).fmt


def _resolve(p: Path) -> _Resolved:
    if not p.exists():
        raise BagError(p, "not found")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return _Resolved(p, "ros2-dir")
        files = sorted(x for x in p.iterdir() if x.suffix in (".mcap", ".db3") and x.is_file())
        if len(files) == 1:
            return _Resolved(
                files[0],
                files[0].suffix[1:],
                (f"{p}: no metadata.yaml (the recorder stopped before writing it?): reading {files[0].name} alone",),
            )
        if files:
            raise BagError(
                p,
                f"no metadata.yaml, and {len(files)} storage files ({', '.join(f.name for f in files[:4])}): "
                "rebuild it with `ros2 bag reindex`, or give one file",
            )
        raise BagError(p, "a folder without metadata.yaml or a .mcap/.db3 file: not a ROS 2 bag")
    name = p.name
    if name.endswith(".bag.active"):
        raise BagError(
            p, "an unfinished ROS 1 recording (.bag.active, no index): run `rosbag reindex` on it, then rename it .bag"
        )
    if p.suffix == ".bag":
        return _Resolved(p, "ros1")
    if p.suffix in (".mcap", ".db3"):
        return _Resolved(p, p.suffix[1:])
    if p.suffix == ".zstd" and Path(p.stem).suffix in (".mcap", ".db3"):
        raise BagError(p, "a compressed storage file of a bag folder: give the folder (with metadata.yaml) instead")
    raise BagError(p, "not a ROS bag: expected a .bag, .mcap or .db3 file or a ROS 2 bag folder (metadata.yaml)")


def _default_typestore(fmt: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if fmt != "ros1":
        return get_typestore(getattr(Stores, DEFAULT_ROS2_STORE))
    ts = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # rosbags' Noetic store has no tf2_msgs
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return ts


_MCAP_MAGIC = b"\x89MCAP0\r\n"


class _TruncatedMcapReader:
    """rosbags' MCAP reader, which also reads a file cut short, up to its last complete record.

    A complete file (the magic at both ends) takes rosbags' ordinary path. A file without its
    footer (the recorder died before writing the summary, or an incomplete copy) is read by
    rosbags' own summary-less scan (``meta_scan``, ``messages_scan``, the path rosbags takes for
    an MCAP file written without a summary) over the bytes up to the end of the last complete
    top-level record. Only the record framing (an opcode byte and an 8-byte length) is walked
    here, to find that end; every record is read by rosbags.
    """

    def __new__(cls, path):
        from rosbags.rosbag2.storage_mcap import McapReader

        class Reader(McapReader):
            truncated_at: int | None = None

            def _open(self) -> None:
                bio = self.bio
                size = os.fstat(bio.fileno()).st_size
                bio.seek(max(size - 8, 0))
                tail = bio.read(8)
                bio.seek(0)
                if size < 17 or tail == _MCAP_MAGIC or bio.read(8) != _MCAP_MAGIC:
                    bio.seek(0)
                    super()._open()  # complete, or not MCAP at all: rosbags' own path and errors
                    return
                op = bio.read(1)
                rec = bio.read(int.from_bytes(bio.read(8), "little"))
                if op != b"\x01" or not rec[4:8] == b"ros2":
                    bio.seek(0)
                    super()._open()
                    return
                self.data_start = pos = bio.tell()
                while pos + 9 <= size:
                    bio.seek(pos)
                    head = bio.read(9)
                    nxt = pos + 9 + int.from_bytes(head[1:], "little")
                    if nxt > size or head[0] in (0x0F, 0x02):  # a cut record; data end; footer
                        break
                    pos = nxt
                self.data_end = self.truncated_at = pos
                self.meta_scan()
                stats = self.statistics
                counts = stats.channel_message_counts
                self.connections = [x._replace(msgcount=counts.get(x.id, 0)) for x in self.connections]
                n = stats.message_count
                self.metadata = self.metadata._replace(
                    duration=stats.end_time - stats.start_time + 1 if n else 0,
                    start_time=stats.start_time if n else 2**63 - 1,
                    end_time=stats.end_time + 1 if n else 0,
                    message_count=n,
                )

        return Reader(path)


class Bag:
    """An open bag (use :func:`open_bag`): its topics, raw messages in receive-time order, and
    deserialisation with the bag's own message definitions.

    Attributes:
        path: the path given; fmt: :func:`bag_format`; notes: remarks for the user (a missing
            metadata.yaml, a cut file); is_ros1.
    """

    def __init__(self, path: str | os.PathLike):
        require_rosbags()
        self.path = Path(path)
        res = _resolve(self.path)
        self.fmt = res.fmt
        self.notes: list[str] = list(res.notes)
        self.is_ros1 = res.fmt == "ros1"
        self._target = res.path
        self._reader = None
        self.truncated_at: int | None = None

    # -- lifetime
    def open(self) -> Bag:
        """Open the bag for reading (also used by ``with``); returns ``self``."""
        from rosbags.highlevel import AnyReader

        try:
            reader = AnyReader([self._target], default_typestore=_default_typestore(self.fmt))
            if self.fmt == "mcap":
                reader.readers[0].storage = _TruncatedMcapReader(self._target)
            elif self.fmt == "ros2-dir":
                plugins = dict(reader.readers[0].storage.STORAGE_PLUGINS)
                plugins["mcap"] = _TruncatedMcapReader
                reader.readers[0].storage.STORAGE_PLUGINS = plugins
            reader.open()
        except BagError:
            raise
        except Exception as exc:  # rosbags' ReaderError, AnyReaderError, apsw, struct, OSError ...
            raise BagError(self.path, self._open_problem(exc)) from None
        self._reader = reader
        self._complete_typestore()
        for st in self._storages():
            cut = getattr(st, "truncated_at", None)
            if cut is not None:
                self.truncated_at = cut
                if not st.metadata.message_count:
                    self.close()
                    raise BagError(
                        self.path,
                        f"the file is cut short (no summary and footer: the recorder stopped, or an incomplete "
                        f"copy) and no complete message is left in its {cut} readable bytes; nothing to read",
                    )
                self.notes.append(
                    f"{self.path}: the file is cut short (no summary and footer: the recorder stopped, or an "
                    f"incomplete copy); reading the {st.metadata.message_count} messages of its first "
                    f"{cut} bytes"
                )
        return self

    def _storages(self):
        for r in self._reader.readers:
            st = getattr(r, "storage", None)
            if st is None:
                continue
            yield from getattr(st, "storages", [st])

    def _open_problem(self, exc: Exception) -> str:
        text = " ".join(str(a) for a in getattr(exc, "args", ())) or exc.__class__.__name__
        low = text.lower()
        if self.is_ros1 and not isinstance(exc, (FileNotFoundError, PermissionError)):
            return (
                f"cannot read this ROS 1 bag ({text}): its index or a chunk header is missing or damaged, as when "
                "a recording is cut short; rebuild it with `rosbag reindex` (ROS 1), then try again"
            )
        if "magic" in low and self.fmt in ("mcap", "ros2-dir"):
            return f"not a readable MCAP file ({text})"
        if self.fmt in ("db3", "ros2-dir") and ("database" in low or "malformed" in low or "not a database" in low):
            return (
                f"not a readable sqlite3 bag ({text}): the file is damaged or cut short (an incomplete copy?); "
                "sqlite cannot open a .db3 that lost its last pages"
            )
        return f"cannot open this bag: {text}"

    def _complete_typestore(self) -> None:
        """Types the bag uses but does not define (a mix of topics with and without definitions)
        come from the default typestore of the bag's ROS version."""
        ts = self._reader.typestore
        missing = {c.msgtype for c in self._reader.connections if c.msgtype not in ts.fielddefs}
        if not missing:
            return
        default = _default_typestore(self.fmt)
        add = {k: v for k, v in default.fielddefs.items() if k not in ts.fielddefs}
        if add:
            ts.register(add)

    def close(self) -> None:
        """Close the reader; safe to call twice (a damaged bag that fails to close again is ignored)."""
        if self._reader is not None:
            reader, self._reader = self._reader, None
            try:
                reader.close()
            except Exception:  # noqa: S110 - closing a damaged bag may fail again; nothing to add
                pass

    def __enter__(self) -> Bag:
        if self._reader is None:
            self.open()
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # -- contents
    @property
    def reader(self) -> AnyReader:
        """The open rosbags reader; raises ``RuntimeError`` when the bag is not open."""
        if self._reader is None:
            raise RuntimeError("the bag is not open")
        return self._reader

    def topic_types(self) -> dict[str, str]:
        """Topic name -> message type (``sensor_msgs/msg/Image``; rosbags writes ROS 1 types the same way)."""
        out = {}
        for c in self.reader.connections:
            out.setdefault(c.topic, c.msgtype)
        return dict(sorted(out.items()))

    def topic_counts(self) -> dict[str, int]:
        """The number of messages on each topic, from the bag's index."""
        out: dict[str, int] = {}
        for c in self.reader.connections:
            out[c.topic] = out.get(c.topic, 0) + max(int(c.msgcount), 0)
        return out

    def describe_topics(self, types: Iterable[str] | None = None) -> str:
        """``/a (sensor_msgs/msg/Image, 120 messages), ...`` for error messages; only ``types`` if given."""
        want = None if types is None else {normalize_type(t) for t in types}
        counts = self.topic_counts()
        items = [
            f"{t} ({ty}, {counts.get(t, 0)} messages)"
            for t, ty in self.topic_types().items()
            if want is None or normalize_type(ty) in want
        ]
        return ", ".join(items) if items else "none"

    def connections(self, topic: str, types: Sequence[str] | None = None, what: str = "topic") -> list:
        """The connections of ``topic``.

        Raises:
            BagError: no such topic (the message lists every topic with type and count), or its
                type is not one of ``types``.
        """
        conns = [c for c in self.reader.connections if c.topic == topic]
        if not conns:
            raise BagError(self.path, f"no {what} {topic!r}; the bag's topics are: {self.describe_topics()}")
        if types is not None:
            want = {normalize_type(t) for t in types}
            bad = {c.msgtype for c in conns if normalize_type(c.msgtype) not in want}
            if bad:
                raise BagError(
                    self.path,
                    f"topic {topic!r} is {', '.join(sorted(bad))}, expected {' or '.join(sorted(want))}; "
                    f"topics of that type: {self.describe_topics(types)}",
                )
        return conns

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """A message object (rosbags' dataclass) from its raw bytes; raises on malformed data."""
        ts = self.reader.typestore
        if self.is_ros1:
            return ts.deserialize_ros1(raw, msgtype)
        return ts.deserialize_cdr(raw, msgtype)

    def messages(
        self, connections: Sequence[Connection], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """``(connection, log_ns, raw)`` in receive-time order, from ``start_ns`` (inclusive, receive time).

        Raises:
            BagError: the bag cannot be read past some point (after every message before it was
                yielded); the message names the bag and the last good time. A file cut short also
                ends this way, after its last complete message.
        """
        it = self.reader.messages(connections=list(connections), start=start_ns, stop=stop_ns)
        last = None
        n = 0
        while True:
            try:
                item = next(it)
            except StopIteration:
                break
            except Exception as exc:  # a damaged chunk or page: everything before it was yielded
                raise self._damage(exc, last, n) from None
            last = item[1]
            n += 1
            yield item
        if self.truncated_at is not None and stop_ns is None:
            raise self._damage(None, last, n)

    def _damage(self, exc: Exception | None, last_ns: int | None, n: int) -> BagError:
        when = f"last good message received at {format_time_ns(last_ns)}" if last_ns is not None else "no message"
        if exc is None:
            what = f"the file is cut short after byte {self.truncated_at} (no summary and footer)"
        else:
            detail = " ".join(str(a) for a in getattr(exc, "args", ())) or exc.__class__.__name__
            what = f"damaged: {detail}"
        return BagError(self.path, f"{what}; {when} ({n} messages read before it in this pass)")

    @property
    def start_ns(self) -> int:
        """The receive time of the bag's first message, nanoseconds."""
        return int(self.reader.start_time)

    @property
    def end_ns(self) -> int:
        """The bag's end time (rosbags' ``end_time``), nanoseconds."""
        return int(self.reader.end_time)


def open_bag(path: str | os.PathLike) -> Bag:
    """Open a bag for reading; use as ``with open_bag(p) as bag: ...``.

    Raises:
        RosbagsMissing: rosbags is not installed.
        BagError: missing path, not a bag, unreadable (the message names the bag and the problem).
    """
    return Bag(path).open()


def normalize_type(t: str) -> str:
    """``sensor_msgs/Image`` and ``sensor_msgs/msg/Image`` -> ``sensor_msgs/msg/Image``."""
    parts = t.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return t.strip()


# ------------------------------------------------------------------------------------- topics
@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag, for ``markercl info BAG``.

    Times are the bag's receive times (nanoseconds); ``rate_hz`` is ``(count - 1) / span``
    (NaN for fewer than two messages).
    """

    name: str
    msgtype: str
    count: int
    first_ns: int | None
    last_ns: int | None

    @property
    def span_s(self) -> float:
        """Seconds from the first to the last message; NaN when unknown."""
        if self.first_ns is None or self.last_ns is None:
            return math.nan
        return (self.last_ns - self.first_ns) * 1e-9

    @property
    def rate_hz(self) -> float:
        """The mean message rate, ``(count - 1) / span_s``, Hz; NaN with fewer than 2 messages."""
        span = self.span_s
        if self.count < 2 or not span > 0:
            return math.nan
        return (self.count - 1) / span


@dataclass(frozen=True)
class BagSummary:
    """:func:`bag_topics`: the bag and its topics."""

    path: Path
    fmt: str
    start_ns: int | None
    end_ns: int | None
    message_count: int
    topics: list[TopicInfo]
    notes: list[str] = field(default_factory=list)


def _first_last(bag: Bag, conns, start: int, end: int) -> tuple[int | None, int | None]:
    """Receive times of a topic's first and last message, reading only near both ends: the first
    from the start; the last from windows before the bag's end, doubling until one has a message."""
    first = None
    for _, t, _ in bag.messages(conns):
        first = t
        break
    if first is None:
        return None, None
    width = 1_000_000_000
    while True:
        lo = max(first, end - width)
        last = None
        for _, t, _ in bag.messages(conns, start_ns=lo, stop_ns=end + 1):
            last = t
        if last is not None or lo <= first:
            return first, last if last is not None else first
        width *= 8


def bag_topics(path: str | os.PathLike) -> BagSummary:
    """Topics of a bag with type, message count, receive-time span and rate.

    Reads the bag's index and, per topic, only the messages near its first and last one (so it
    is quick on a large indexed bag).

    Raises:
        RosbagsMissing, BagError.
    """
    with open_bag(path) as bag:
        types, counts = bag.topic_types(), bag.topic_counts()
        n = sum(counts.values())
        start = bag.start_ns if n else None
        end = bag.end_ns - 1 if n else None
        topics = []
        for name, ty in types.items():
            conns = [c for c in bag.reader.connections if c.topic == name]
            first = last = None
            if counts.get(name, 0) and start is not None:
                try:
                    first, last = _first_last(bag, conns, start, end)
                except BagError as exc:
                    bag.notes.append(exc.problem)
            topics.append(TopicInfo(name, ty, counts.get(name, 0), first, last))
        return BagSummary(Path(path), bag.fmt, start, end, n, topics, list(dict.fromkeys(bag.notes)))


_FORMAT_NAMES = {
    "ros1": "ROS 1 bag",
    "ros2-dir": "ROS 2 bag folder",
    "mcap": "ROS 2 MCAP file",
    "db3": "ROS 2 sqlite3 file",
}


def format_topics(summary: BagSummary) -> str:
    """The text ``markercl info BAG`` prints: the bag, its time span, and a table of topics."""
    lines = [f"{summary.path}: {_FORMAT_NAMES.get(summary.fmt, summary.fmt)}, {summary.message_count} messages"]
    if summary.start_ns is not None:
        span = (summary.end_ns - summary.start_ns) * 1e-9
        lines.append(
            f"time: {format_time_ns(summary.start_ns)} .. {format_time_ns(summary.end_ns)} ({span:.3f} s, receive time)"
        )
    rows = [("topic", "type", "messages", "rate", "span")]
    for t in summary.topics:
        rate = f"{t.rate_hz:.2f} Hz" if math.isfinite(t.rate_hz) else "-"
        span = f"{t.span_s:.3f} s" if math.isfinite(t.span_s) else "-"
        rows.append((t.name, t.msgtype, str(t.count), rate, span))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    for k, r in enumerate(rows):
        cells = [r[0].ljust(widths[0]), r[1].ljust(widths[1])] + [r[i].rjust(widths[i]) for i in (2, 3, 4)]
        lines.append(("  " + "  ".join(cells)).rstrip())
        if k == 0:
            lines.append("  " + "  ".join("-" * w for w in widths))
    lines += [f"note: {n}" for n in summary.notes]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------- writing
_NP_TYPES = {
    "int8": "int8",
    "uint8": "uint8",
    "byte": "uint8",
    "char": "uint8",
    "int16": "int16",
    "uint16": "uint16",
    "int32": "int32",
    "uint32": "uint32",
    "int64": "int64",
    "uint64": "uint64",
    "float32": "float32",
    "float64": "float64",
}


class BagWriter:
    """Write a bag with rosbags' writers: ``.bag`` -> ROS 1; ``.mcap`` / ``.db3`` -> one ROS 2
    storage file (written in a temporary bag folder beside it, then moved into place, so a reader
    never sees half a file); any other path -> a ROS 2 bag folder with ``storage`` (``mcap`` or
    ``sqlite3``).

    Messages are built with :meth:`msg` (the right message classes for the bag's ROS version)
    and written with :meth:`write`. Use as a context manager; on an exception the output is
    not created.

    Args:
        path: the output; must not exist unless ``overwrite``.
        storage: for a bag folder, ``mcap`` (default) or ``sqlite3``.
        overwrite: replace an existing file.
        compress: compressed chunks (ROS 1: lz4; MCAP: zstd); not for sqlite3.
    """

    def __init__(
        self, path: str | os.PathLike, *, storage: str = "mcap", overwrite: bool = False, compress: bool = False
    ):
        require_rosbags()
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise BagError(self.path, "exists already (choose another name, or overwrite)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.is_ros1 = self.path.suffix == ".bag"
        self.typestore = _default_typestore("ros1" if self.is_ros1 else "ros2")
        self._tmp: Path | None = None
        if self.is_ros1:
            self._tmp = Path(tempfile.mkdtemp(prefix="." + self.path.name + ".", dir=self.path.parent))
            self._writer = Writer1(self._tmp / self.path.name)
            if compress:
                self._writer.set_compression(Writer1.CompressionFormat.LZ4)
        else:
            if self.path.suffix in (".mcap", ".db3"):
                plugin = StoragePlugin.MCAP if self.path.suffix == ".mcap" else StoragePlugin.SQLITE3
            else:
                if storage not in ("mcap", "sqlite3"):
                    raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
                plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self._tmp = Path(tempfile.mkdtemp(prefix="." + self.path.name + ".", dir=self.path.parent))
            self._writer = Writer2(self._tmp / "bag", version=_ROS2_VERSION, storage_plugin=plugin)
            if compress:
                if plugin != StoragePlugin.MCAP:
                    raise ValueError("compressed chunks need MCAP storage")
                self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._conns: dict[str, Any] = {}
        self._seq: dict[str, int] = {}
        self.count = 0
        self._closed = False

    def msg(self, msgtype: str, **fields: Any) -> Any:
        """A message of ``msgtype`` (``geometry_msgs/msg/PoseStamped``) for this bag's ROS version.

        Fields not given get ROS's defaults (zeros, empty strings and sequences, default
        sub-messages). ROS 1 spellings of fields that ROS 2 renamed (CameraInfo ``D, K, R, P``)
        are filled from the lower-case names.
        """
        name = normalize_type(msgtype)
        cls = self.typestore.types[name]
        _, defs = self.typestore.fielddefs[name]
        kw = {}
        for field_name, desc in defs:
            if field_name in fields:
                kw[field_name] = fields[field_name]
            elif field_name.lower() in fields:
                kw[field_name] = fields[field_name.lower()]
            else:
                kw[field_name] = self._default(desc)
        return cls(**kw)

    def _default(self, desc):
        import numpy as np

        kind, arg = desc
        kind = int(kind)
        if kind == 1:  # a base type
            t = arg[0]
            return "" if t == "string" else (False if t == "bool" else 0)
        if kind == 2:  # a message
            return self.msg(arg)
        sub, n = arg
        if int(sub[0]) == 1 and sub[1][0] not in ("string", "bool"):
            return np.zeros(n if kind == 3 else 0, dtype=_NP_TYPES.get(sub[1][0], "float64"))
        return [self._default(sub) for _ in range(n if kind == 3 else 0)]

    def header(self, t_ns: int, frame_id: str = "") -> Any:
        """A ``std_msgs/Header`` with ``stamp = t_ns``."""
        if t_ns < 0:
            raise ValueError(f"a ROS time cannot be negative: {t_ns} ns")
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        stamp = self.msg("builtin_interfaces/msg/Time", sec=sec, nanosec=nsec)
        return self.msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def write(self, topic: str, log_ns: int, message: Any) -> None:
        """Serialise ``message`` and write it on ``topic`` with receive time ``log_ns``."""
        msgtype = message.__msgtype__
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._conns[topic] = conn
        if self.is_ros1:
            hdr = getattr(message, "header", None)
            if hdr is not None and hasattr(hdr, "seq"):
                hdr.seq = self._seq.get(topic, 0)
                self._seq[topic] = hdr.seq + 1
            raw = self.typestore.serialize_ros1(message, msgtype)
        else:
            raw = self.typestore.serialize_cdr(message, msgtype)
        self._writer.write(conn, int(log_ns), raw)
        self.count += 1

    def close(self) -> Path:
        """Finish the bag and move it into place; returns its path."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._writer.close()
            if self.is_ros1:
                os.replace(self._tmp / self.path.name, self.path)
            elif self.path.suffix in (".mcap", ".db3"):
                src = next(p for p in (self._tmp / "bag").iterdir() if p.suffix == self.path.suffix)
                os.replace(src, self.path)
            else:
                if self.path.exists():
                    shutil.rmtree(self.path)
                os.replace(self._tmp / "bag", self.path)
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)
        return self.path

    def abort(self) -> None:
        """Drop everything written; the output is not created."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.abort() if hasattr(self._writer, "abort") else None
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type, *exc) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False
