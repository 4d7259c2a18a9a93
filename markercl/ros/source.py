"""The frames of a dataset's ROS bag rigs, for :class:`markercl.frames.DatasetSource`.

:class:`BagRigs` holds, for each rig whose ``images`` is a bag, the index of its
``image_topic`` (:meth:`markercl.ros.ImageStream.index`: every header read, no image decoded),
with both rigs of one bag indexed in one pass, and the camera_info topics the cameras came from
checked in that same pass (a later message that differs is a warning). Its frames are
:class:`markercl.frames.FrameRef` items named by their stamps in nanoseconds.

:meth:`BagRigs.reader` then reads the messages of the frames a run does, in the run's order
(one :meth:`~markercl.ros.ImageStream.read` pass per bag: a seek to the first frame not done,
then forward, with a bounded reorder buffer), and gives each frame its undecoded
:class:`~markercl.ros.ImageMessage`. A bag damaged part way is read up to the damage; the
frames before it are given, and :attr:`BagRigs.damage` / :attr:`_PairReader.damage` is the
error to report once the run's outputs are written.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from markercl.ros._bag import BagError, format_time_ns
from markercl.ros.images import ImageIndex, ImageMessage, ImageStream

if TYPE_CHECKING:
    from markercl.dataset import Dataset

__all__ = ["BagRigs"]


class BagRigs:
    """The bag rigs of a dataset, indexed (module docstring).

    Args:
        ds: a :class:`markercl.dataset.Dataset` with at least one rig from a bag.

    Attributes:
        index: rig name (``"A"``, ``"B"``) -> its topic's :class:`~markercl.ros.ImageIndex`.
        warnings: duplicate or zero stamps, stamps going back, camera_info messages that differ.
        notes: remarks of the bags (a missing ``metadata.yaml``, a cut file).
        damage: the :class:`BagError` of a bag the index pass could not read to its end (its
            frames before the damage are indexed), else None.

    Raises:
        BagError: a bag that cannot be opened.
    """

    def __init__(self, ds: Dataset):
        rigs = {name: src for name, src in (("A", ds.a), ("B", ds.b)) if src.is_bag}
        groups: dict[tuple[Path, str], list[str]] = {}
        for name, src in rigs.items():
            groups.setdefault((Path(src.images).resolve(), src.stamp), []).append(name)
        self.streams: dict[tuple[Path, str], ImageStream] = {}
        self.rig_stream: dict[str, tuple[Path, str]] = {}
        self.index: dict[str, ImageIndex] = {}
        self.topic: dict[str, str] = {}
        self.warnings: list[str] = []
        self.notes: list[str] = []
        self.damage: BagError | None = None
        for key, names in groups.items():
            srcs = [rigs[n] for n in names]
            st = ImageStream(
                srcs[0].images,
                [s.image_topic for s in srcs],
                stamp=key[1],
                camera_info=[s.camera_info_topic for s in srcs if s.camera_info_topic and s.camera_file is None],
            )
            self.streams[key] = st
            ix = st.index()
            self.notes += st.notes
            for n, s in zip(names, srcs):
                self.rig_stream[n] = key
                self.index[n] = ix[s.image_topic]
                self.topic[n] = s.image_topic
                self.warnings += [f"{s.images}: {w}" for w in ix[s.image_topic].warnings]
            first = ix[srcs[0].image_topic]
            self.warnings += list(first.camera_info_warnings)
            if first.damage is not None and self.damage is None:
                self.damage = _damage_error(first.damage, [ix[s.image_topic] for s in srcs])

    def refs(self, name: str) -> list:
        """Rig ``name``'s frames, in stamp order: :class:`~markercl.frames.FrameRef` with
        ``stem`` = the stamp in ns, ``timestamp`` = it in seconds, ``topic`` and ``stamp_ns``."""
        from markercl.frames import FrameRef

        ix = self.index[name]
        path = self.streams[self.rig_stream[name]].path
        return [
            FrameRef(path=path, stem=str(int(t)), timestamp=int(t) * 1e-9, topic=ix.topic, stamp_ns=int(t))
            for t in sorted(int(x) for x in ix.stamp_ns)
        ]

    def reader(self, pairs: Iterable) -> _PairReader:
        """A reader of the messages of ``pairs`` (:class:`~markercl.frames.FramePair`), in their order."""
        return _PairReader(self, list(pairs))


def _damage_error(exc: BagError, indexes: list[ImageIndex]) -> BagError:
    """The error a run ends with on a damaged bag: the bag, the damage and the last good time
    (receive time, from the reader), and the last frame read (its stamp)."""
    last = max((int(ix.stamp_ns.max()) for ix in indexes if len(ix)), default=None)
    tail = f"; the frames up to {format_time_ns(last)} (header stamp) were read and written" if last is not None else ""
    return BagError(exc.path, f"{exc.problem}{tail}")


class _PairReader:
    """The messages of a run's frames in order: one :meth:`ImageStream.read` per bag."""

    def __init__(self, bags: BagRigs, pairs: list):
        self.bags = bags
        wanted: dict[tuple[Path, str], list[tuple[str, int]]] = {k: [] for k in bags.streams}
        for p in pairs:
            for ref in (p.a, p.b):
                if ref is not None and ref.is_bag:
                    wanted[self._stream_of(ref)].append((ref.topic, int(ref.stamp_ns)))
        self.rank = {k: {key: i for i, key in enumerate(w)} for k, w in wanted.items()}
        self.iters = {k: iter(bags.streams[k].read(w)) for k, w in wanted.items() if w}
        self.peek: dict[tuple[Path, str], tuple | None] = {}
        self.damage: BagError | None = None

    def _stream_of(self, ref) -> tuple[Path, str]:
        for name, topic in self.bags.topic.items():
            key = self.bags.rig_stream[name]
            if topic == ref.topic and self.bags.streams[key].path == ref.path:
                return key
        raise KeyError(ref)

    def take(self, ref) -> tuple[ImageMessage | None, Exception | None]:
        """``(message, None)`` for a frame's ref, or ``(None, FrameReadError)`` if the bag did not give it."""
        from markercl.frames import FrameReadError

        k = self._stream_of(ref)
        key = (ref.topic, int(ref.stamp_ns))
        rank = self.rank[k]
        it = self.iters.get(k)
        while it is not None:
            item = self.peek.pop(k, None)
            if item is None:
                try:
                    item = next(it)
                except StopIteration:
                    self.iters[k] = None
                    break
                except BagError as exc:  # after every message before the damage
                    self.iters[k] = None
                    if self.damage is None:
                        self.damage = _damage_error(exc, [self.bags.index[n] for n in self.bags.index])
                    break
            got, msg = item
            if got == key:
                return msg, None
            if rank.get(got, -1) > rank[key]:  # the reader skipped this one: keep what it gave for later
                self.peek[k] = item
                break
        return None, FrameReadError("unreadable_image", f"{ref.where}: this message could not be read from the bag")

    def close(self) -> None:
        for it in self.iters.values():
            if it is not None and hasattr(it, "close"):
                it.close()
        self.iters.clear()
