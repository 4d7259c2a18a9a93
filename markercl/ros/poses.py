"""markercl's poses as a bag: ``geometry_msgs/PoseWithCovarianceStamped``, and back.

One message per frame with a pose, on ``/markercl/pose`` (option): ``header.stamp`` = the
frame's timestamp (the exact header stamp of the images when the frames came from a bag:
their names are those stamps in nanoseconds), ``header.frame_id`` = rig A's camera frame
(option, default ``rig_a_camera``), ``pose`` = ``(t_ab, R_ab)``: B's camera in A's camera
frame, ``covariance`` = the solver's 6x6 in ROS order.

Covariance convention. markercl's covariance (``FrameResult.covariance``,
:mod:`markercl.solver.refinement`) is that of the 6-vector ``(dtheta, dt)``: a *left*
rotation-vector perturbation in A's frame, ``R_true = exp([dtheta]x) R_ab``, then
``t_true = t_ab + dt``, rotation block first. ROS's ``PoseWithCovariance`` orders
``(x, y, z, rotation about X, rotation about Y, rotation about Z)`` with the rotations about
the *fixed* axes of the header frame, i.e. the same left perturbation in A's frame (this is
the reading under which ``tf2_geometry_msgs`` transforms a covariance to another frame by
rotating both blocks with the frame's rotation). So the conversion is the block swap
``C_ros = P C P^T`` with ``P = [[0, I], [I, 0]]`` (:func:`covariance_to_ros`); no rotation
of the blocks. A consumer that reads the rotation block in the body (child) frame, ``R_true =
R_ab exp([dphi]x)``, gets it with ``dphi = R_ab^T dtheta``: ``C_phiphi = R^T C_thth R``,
``C_t,phi = C_t,th R``.

Writing is crash-safe: :class:`PoseBagWriter` appends every pose, with its full covariance, to
a journal (``<out>.partial``, one flushed CSV line per frame, like the poses CSV's
``.partial``), and builds the bag from it at :meth:`~PoseBagWriter.close` (with rosbags'
writer, into a temporary file renamed into place). An interrupted run leaves the journal;
``resume=True`` continues it, and nothing written is lost.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl.ros._bag import BagError, BagWriter, open_bag, stamp_ns

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from markercl.io.poses import PoseTable
    from markercl.pipeline import FrameResult

__all__ = [
    "covariance_to_ros",
    "covariance_from_ros",
    "PoseBagWriter",
    "PoseMessages",
    "read_pose_messages",
    "read_poses_bag",
    "POSE_TOPIC",
    "POSE_FRAME_ID",
    "POSE_TYPE",
    "frame_stamp_ns",
]

POSE_TOPIC = "/markercl/pose"
POSE_FRAME_ID = "rig_a_camera"
POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
_SWAP = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])


def covariance_to_ros(cov: ArrayLike) -> np.ndarray:
    """markercl's ``(dtheta, dt)`` covariance ``(..., 6, 6)`` to ROS's ``(x, y, z, rx, ry, rz)``
    (module docstring): the block swap, exact (a permutation of the entries)."""
    c = np.asarray(cov, dtype=np.float64)
    return _SWAP @ c @ _SWAP.T


def covariance_from_ros(cov: ArrayLike) -> np.ndarray:
    """The inverse of :func:`covariance_to_ros` (the swap is its own inverse)."""
    return covariance_to_ros(cov)


def frame_stamp_ns(frame: str, timestamp: float | None) -> int | None:
    """The nanosecond stamp of a row: its frame name when that is the stamp (frames from a bag
    are named by their header stamp in ns, exact where the float seconds are not), else
    ``round(timestamp * 1e9)``; None without a timestamp."""
    if timestamp is None or not math.isfinite(timestamp):
        if frame.isdigit() and len(frame) >= 10:
            return int(frame)
        return None
    if frame.isdigit() and abs(int(frame) * 1e-9 - timestamp) < 1e-6:
        return int(frame)
    return int(round(timestamp * 1e9))


_JOURNAL_HEADER = ["frame", "stamp_ns", "x", "y", "z", "qx", "qy", "qz", "qw"] + [
    f"c{i}{j}" for i in range(6) for j in range(6)
]


class PoseBagWriter:
    """Streams markercl's poses into a bag (see the module docstring).

    Args:
        path: ``.mcap`` or ``.db3`` (one ROS 2 storage file) or ``.bag`` (ROS 1).
        topic: the topic (default ``/markercl/pose``).
        frame_id: ``header.frame_id`` (default ``rig_a_camera``).
        statuses: the row statuses whose pose is written (default ``ok`` and ``partial``, as
            :data:`markercl.pipeline.BAG_STATUSES`: a message on the topic is a pose a consumer
            may use; ``ill_conditioned`` and the other statuses that keep an estimate stay in the
            CSV). ``None`` writes every row with a finite pose.
        resume: continue the journal of an interrupted run (rows of frames already there are
            not written twice); without a journal (a finished run), the poses of the existing
            bag's topic are kept and the new ones added.

    The caller keeps the CSV (every row, with its status); this writer skips rows without a
    pose, with another status, or without a timestamp (counted in :attr:`skipped`).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        topic: str = POSE_TOPIC,
        frame_id: str = POSE_FRAME_ID,
        statuses: Collection[str] | None = ("ok", "partial"),
        resume: bool = False,
    ):
        from markercl.ros._bag import require_rosbags

        require_rosbags()
        self.path = Path(path)
        if self.path.suffix not in (".mcap", ".db3", ".bag"):
            raise BagError(self.path, "a poses bag is a .mcap or .db3 file (ROS 2) or a .bag file (ROS 1)")
        if not topic.startswith("/"):
            topic = "/" + topic
        self.topic, self.frame_id = topic, frame_id
        self.statuses = None if statuses is None else frozenset(statuses)
        self.journal = self.path.with_name(self.path.name + ".partial")
        self.done: set[str] = set()
        self.written = 0
        self.skipped: dict[str, int] = {}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.journal.exists():
            self._recover()
        else:
            seed = self._seed_rows() if resume and self.path.exists() else []
            with open(self.journal, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f, lineterminator="\n")
                w.writerow(_JOURNAL_HEADER)
                w.writerows(seed)
            self.done = {r[0] for r in seed}
            self.written = len(seed)
        self._f = open(self.journal, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._f, lineterminator="\n")

    def _seed_rows(self) -> list[list[str]]:
        """Journal rows of the poses already in the bag (resuming a finished run): frames named by
        their stamps, the covariance as written (ROS order)."""
        pm = read_pose_messages(self.path, self.topic)
        rows = []
        for k in range(len(pm.stamp_ns)):
            c = pm.covariance[k]
            if np.all(np.isfinite(c)):
                c = covariance_to_ros(c)
            else:
                c = np.zeros((6, 6))
                c[0, 0] = -1.0
            vals = [*pm.t_ab[k], *pm.quat_xyzw[k], *c.reshape(36)]
            rows.append([str(int(pm.stamp_ns[k])), str(int(pm.stamp_ns[k]))] + [repr(float(v)) for v in vals])
        return rows

    def _recover(self) -> None:
        data = self.journal.read_bytes().decode("utf-8", errors="replace")
        if data and not data.endswith("\n"):  # a torn last line
            data = data[: data.rfind("\n") + 1]
            self.journal.write_text(data, encoding="utf-8")
        rows = list(csv.reader(data.splitlines()))
        if not rows or rows[0] != _JOURNAL_HEADER:
            raise BagError(self.journal, "cannot resume: not a markercl pose journal")
        self.done = {r[0] for r in rows[1:] if r}
        self.written = len(self.done)

    def write(self, row: FrameResult) -> bool:
        """Write one result row (a :class:`markercl.pipeline.FrameResult` or anything with
        ``frame``, ``status``, ``timestamp``, ``R_ab``, ``t_ab``, ``covariance``); returns
        whether it went into the bag."""
        status = str(getattr(row, "status", "ok"))
        R, t = getattr(row, "R_ab", None), getattr(row, "t_ab", None)
        if R is None or t is None or not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            return self._skip("no pose")
        if self.statuses is not None and status not in self.statuses:
            return self._skip(status)
        return self.write_pose(str(row.frame), getattr(row, "timestamp", None), R, t, getattr(row, "covariance", None))

    def write_pose(
        self,
        frame: str,
        timestamp: float | None,
        R_ab: np.ndarray,
        t_ab: np.ndarray,
        covariance: np.ndarray | None = None,
    ) -> bool:
        """Write one pose; ``covariance`` in markercl's ``(dtheta, dt)`` order (None: unknown,
        written as ROS's "unknown", ``-1`` in the first diagonal entry)."""
        if frame in self.done:
            return False
        t_ns = frame_stamp_ns(frame, timestamp)
        if t_ns is None or t_ns < 0:
            return self._skip("no timestamp" if t_ns is None else "negative timestamp")
        from markercl.geometry import quat_xyzw_from_matrix

        q = quat_xyzw_from_matrix(np.asarray(R_ab, dtype=np.float64))
        if covariance is None or not np.all(np.isfinite(covariance)):
            c = np.zeros((6, 6))
            c[0, 0] = -1.0
        else:
            c = covariance_to_ros(covariance)
        vals = [*np.asarray(t_ab, dtype=np.float64).reshape(3), *q, *c.reshape(36)]
        self._w.writerow([frame, str(t_ns)] + [repr(float(v)) for v in vals])
        self._f.flush()
        self.done.add(frame)
        self.written += 1
        return True

    def _skip(self, why: str) -> bool:
        self.skipped[why] = self.skipped.get(why, 0) + 1
        return False

    def close(self, *, keep_journal: bool = False) -> Path:
        """Build the bag from the journal (in stamp order) and remove the journal."""
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
        rows = []
        with open(self.journal, newline="", encoding="utf-8") as f:
            r = csv.reader(f)
            next(r, None)
            for row in r:
                if len(row) == len(_JOURNAL_HEADER):
                    rows.append((int(row[1]), row))
        rows.sort(key=lambda x: x[0])
        seen: set[int] = set()
        rows = [r for r in rows if not (r[0] in seen or seen.add(r[0]))]  # one pose per stamp, the first
        with BagWriter(self.path, overwrite=True) as bw:
            for t_ns, row in rows:
                v = [float(x) for x in row[2:]]
                pose = bw.msg(
                    "geometry_msgs/msg/Pose",
                    position=bw.msg("geometry_msgs/msg/Point", x=v[0], y=v[1], z=v[2]),
                    orientation=bw.msg("geometry_msgs/msg/Quaternion", x=v[3], y=v[4], z=v[5], w=v[6]),
                )
                pwc = bw.msg("geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=np.array(v[7:]))
                bw.write(self.topic, t_ns, bw.msg(POSE_TYPE, header=bw.header(t_ns, self.frame_id), pose=pwc))
        if not keep_journal:
            self.journal.unlink()
        return self.path

    def summary(self) -> str:
        """One line: the poses written, the topic and the frames left out (by reason)."""
        skipped = ", ".join(f"{n} {why}" for why, n in sorted(self.skipped.items()))
        return f"{self.path}: {self.written} poses on {self.topic}" + (
            f" (not in the bag: {skipped})" if skipped else ""
        )

    def __enter__(self) -> PoseBagWriter:
        return self

    def __exit__(self, exc_type, *exc) -> bool:
        # an interrupted run still gets the bag of what it did, and keeps the journal to resume
        self.close(keep_journal=exc_type is not None)
        return False


@dataclass(frozen=True, eq=False)
class PoseMessages:
    """Poses read from a bag topic: ``stamp_ns`` (N,) int64, ``t_ab`` (N, 3), ``quat_xyzw``
    (N, 4), ``covariance`` (N, 6, 6) in markercl's ``(dtheta, dt)`` order (NaN where the message
    said unknown, or the type has none), ``frame_id``."""

    bag: Path
    topic: str
    stamp_ns: np.ndarray
    t_ab: np.ndarray
    quat_xyzw: np.ndarray
    covariance: np.ndarray
    frame_id: str


def read_pose_messages(path: str | os.PathLike, topic: str = POSE_TOPIC) -> PoseMessages:
    """Every ``PoseWithCovarianceStamped`` (or ``PoseStamped``) of a topic.

    Raises:
        BagError: no such topic (lists the bag's topics), another type, a damaged bag.
    """
    from markercl.ros.mocap import _pose_of

    types = (POSE_TYPE, "geometry_msgs/msg/PoseStamped")
    with open_bag(path) as bag:
        conns = bag.connections(topic, types, what="pose topic")
        st, t, q, c, fid = [], [], [], [], ""
        for conn, _, raw in bag.messages(conns):
            m = bag.deserialize(raw, conn.msgtype)
            p, qq = _pose_of(m, conn.msgtype)
            st.append(stamp_ns(m.header.stamp))
            t.append(p)
            q.append(qq)
            fid = fid or m.header.frame_id
            cov = getattr(getattr(m, "pose", None), "covariance", None)
            if cov is None or np.asarray(cov)[0] == -1:
                c.append(np.full((6, 6), np.nan))
            else:
                c.append(covariance_from_ros(np.asarray(cov, dtype=np.float64).reshape(6, 6)))
    n = len(st)
    order = np.argsort(np.array(st, dtype=np.int64), kind="stable")
    return PoseMessages(
        Path(path),
        topic,
        np.array(st, dtype=np.int64)[order],
        np.array(t, dtype=np.float64).reshape(n, 3)[order],
        np.array(q, dtype=np.float64).reshape(n, 4)[order],
        np.array(c, dtype=np.float64).reshape(n, 6, 6)[order],
        fid,
    )


def read_poses_bag(path: str | os.PathLike, topic: str = POSE_TOPIC) -> PoseTable:
    """A poses bag as markercl's :class:`~markercl.io.poses.PoseTable` (``evaluate`` POSES).

    Frames are named by their stamps in nanoseconds, ``timestamp`` is the stamp in seconds,
    every row is ``ok`` (only poses are in the bag), and the columns ``sigma_pos_m`` and
    ``sigma_rot_rad`` come from the covariance as in the CSV.
    """
    from markercl.io.poses import PoseTable, format_float

    pm = read_pose_messages(path, topic)
    cov = pm.covariance
    sp = np.sqrt(np.einsum("nii->n", cov[:, 3:, 3:]))
    sr = np.sqrt(np.einsum("nii->n", cov[:, :3, :3]))
    n = len(pm.stamp_ns)
    return PoseTable(
        frame=[str(int(s)) for s in pm.stamp_ns],
        status=["ok"] * n,
        t_ab=pm.t_ab,
        quat_xyzw=pm.quat_xyzw,
        timestamp=pm.stamp_ns * 1e-9,
        columns={"sigma_pos_m": [format_float(x, 6) for x in sp], "sigma_rot_rad": [format_float(x, 6) for x in sr]},
        source=str(path),
    )
