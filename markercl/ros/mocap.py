"""Motion-capture trajectories from a bag, as :class:`markercl.io.mocap.BodyTrajectory`.

A body is named by:

* a topic of ``geometry_msgs/PoseStamped`` (``vrpn_client_ros``, ``natnet_ros``),
  ``geometry_msgs/TransformStamped`` (``vicon_bridge``), ``nav_msgs/Odometry``,
  ``geometry_msgs/PoseWithCovarianceStamped`` or ``geometry_msgs/PointStamped`` (position only);
* ``tf:CHILD``: the transforms of child frame ``CHILD`` in ``/tf`` and ``/tf_static``
  (``tf2_msgs/TFMessage``), ``T_parent_child``; ``tf:PARENT/CHILD`` picks one parent where
  the child has several.

Times are the header stamps (seconds); positions metres, as ROS (REP 103) has them. The
trajectory's frame is the messages' ``header.frame_id`` (the parent frame for tf). A sample
with a non-finite value or an all-zero quaternion (how some drivers mark a lost body) is
untracked. An unknown body is a :class:`~markercl.errors.MocapFormatError` that lists the
pose-like topics and the tf child frames of the bag.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl.errors import MocapFormatError
from markercl.ros._bag import BagError, normalize_type, open_bag, stamp_ns

if TYPE_CHECKING:
    from markercl.io.trajectory import BodyTrajectory

__all__ = ["read_bag_trajectory", "list_bag_bodies", "POSE_TYPES", "TF_TOPICS"]

POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/PointStamped",
)
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf", "/tf_static")


def _pose_of(msg, msgtype: str):
    """``(position (3,), quaternion xyzw (4,) or None)`` of a pose-like message."""
    t = normalize_type(msgtype)
    if t == "geometry_msgs/msg/TransformStamped":
        tr = msg.transform
        p, q = tr.translation, tr.rotation
    elif t == "nav_msgs/msg/Odometry" or t == "geometry_msgs/msg/PoseWithCovarianceStamped":
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
    elif t == "geometry_msgs/msg/PointStamped":
        p, q = msg.point, None
    else:
        p, q = msg.pose.position, msg.pose.orientation
    pos = (float(p.x), float(p.y), float(p.z))
    quat = None if q is None else (float(q.x), float(q.y), float(q.z), float(q.w))
    return pos, quat


def _tracked(pos, quat) -> bool:
    if not all(math.isfinite(v) for v in pos):
        return False
    if quat is None:
        return True
    return all(math.isfinite(v) for v in quat) and any(v != 0.0 for v in quat)


def list_bag_bodies(path: str | os.PathLike) -> list[str]:
    """What can name a body in this bag: the pose-like topics, then ``tf:CHILD`` for each tf
    child frame (this reads the tf topics)."""
    with open_bag(path) as bag:
        return _bodies(bag)


def _bodies(bag) -> list[str]:
    want = set(POSE_TYPES)
    out = [t for t, ty in bag.topic_types().items() if normalize_type(ty) in want]
    tf = [c for c in bag.reader.connections if c.topic in TF_TOPICS and normalize_type(c.msgtype) == TF_TYPE]
    children: dict[str, set[str]] = {}
    if tf:
        try:
            for conn, _, raw in bag.messages(tf):
                try:
                    m = bag.deserialize(raw, conn.msgtype)
                except Exception:  # noqa: S112 - a malformed tf message names no frame
                    continue
                for tr in m.transforms:
                    children.setdefault(tr.child_frame_id.lstrip("/"), set()).add(tr.header.frame_id.lstrip("/"))
        except BagError:
            pass
    for child in sorted(children):
        parents = children[child]
        out.append(f"tf:{child}" if len(parents) == 1 else ", ".join(f"tf:{p}/{child}" for p in sorted(parents)))
    return out


def read_bag_trajectory(path: str | os.PathLike, body: str) -> BodyTrajectory:
    """One body's trajectory from a bag (see the module docstring).

    Args:
        path: the bag.
        body: a pose-like topic, or ``tf:CHILD`` / ``tf:PARENT/CHILD``.

    Returns:
        a :class:`~markercl.io.mocap.BodyTrajectory` (``make_trajectory``): times are header
        stamps in seconds, sorted; untracked samples kept aside.

    Raises:
        MocapFormatError: no such topic or tf frame (the message lists those there are), a topic
            of another type, no sample, a damaged bag (with the last good time).
    """
    from markercl.io.mocap import make_trajectory

    p = Path(path)
    with open_bag(p) as bag:
        times: list[float] = []
        pos: list[tuple] = []
        quat: list[tuple] = []
        untracked: list[float] = []
        frame_ids: set[str] = set()
        has_q = True
        if body.startswith("tf:"):
            spec = body[3:].strip().strip("/")
            parent, _, child = spec.rpartition("/")
            conns = [c for c in bag.reader.connections if c.topic in TF_TOPICS and normalize_type(c.msgtype) == TF_TYPE]
            if not conns:
                raise MocapFormatError(p, f"no /tf topic for {body!r}; bodies in this bag: {_listing(bag)}")
            parents: set[str] = set()
            try:
                for conn, _, raw in bag.messages(conns):
                    m = bag.deserialize(raw, conn.msgtype)
                    for tr in m.transforms:
                        if tr.child_frame_id.lstrip("/") != child:
                            continue
                        par = tr.header.frame_id.lstrip("/")
                        parents.add(par)
                        if parent and par != parent:
                            continue
                        _add(
                            times,
                            pos,
                            quat,
                            untracked,
                            stamp_ns(tr.header.stamp),
                            *_pose_of(tr, "geometry_msgs/msg/TransformStamped"),
                        )
                        frame_ids.add(par)
            except BagError as exc:
                raise MocapFormatError(p, exc.problem) from None
            if not times and not untracked:
                why = f"no child frame {child!r} in /tf" + (f" with parent {parent!r}" if parent and parents else "")
                raise MocapFormatError(p, f"{why}; bodies in this bag: {_listing(bag)}")
            if len(frame_ids) > 1:
                raise MocapFormatError(
                    p,
                    f"tf frame {child!r} has several parents ({', '.join(sorted(frame_ids))}); "
                    f"name one: {', '.join(f'tf:{x}/{child}' for x in sorted(frame_ids))}",
                )
            kind = "tf frame"
            name = child
        else:
            conns = [c for c in bag.reader.connections if c.topic == body]
            if not conns:
                raise MocapFormatError(p, f"no topic {body!r}; bodies in this bag: {_listing(bag)}")
            types = {normalize_type(c.msgtype) for c in conns}
            if not types <= set(POSE_TYPES):
                raise MocapFormatError(
                    p,
                    f"topic {body!r} is {', '.join(sorted(types))}, not a pose "
                    f"({', '.join(t.split('/')[-1] for t in POSE_TYPES)}); bodies in this bag: {_listing(bag)}",
                )
            has_q = "geometry_msgs/msg/PointStamped" not in types
            try:
                for conn, _, raw in bag.messages(conns):
                    m = bag.deserialize(raw, conn.msgtype)
                    _add(times, pos, quat, untracked, stamp_ns(m.header.stamp), *_pose_of(m, conn.msgtype))
                    frame_ids.add(m.header.frame_id.lstrip("/"))
            except BagError as exc:
                raise MocapFormatError(p, exc.problem) from None
            kind = types.pop().split("/")[-1] if len(types) == 1 else "pose topic"
            name = body
        if not times:
            raise MocapFormatError(p, f"{body!r}: no tracked sample ({len(untracked)} untracked)")
        ref = ", ".join(sorted(f for f in frame_ids if f)) or "the messages' frame"
        return make_trajectory(
            name,
            np.array(times),
            np.array(pos),
            np.array(quat) if has_q else None,
            untracked_time_s=np.array(untracked),
            source=p,
            reference=f"ROS frame {ref!r}" if frame_ids - {""} else ref,
            kind=kind,
        )


def _add(times, pos, quat, untracked, t_ns: int, p, q) -> None:
    t = t_ns * 1e-9
    if not _tracked(p, q):
        untracked.append(t)
        return
    times.append(t)
    pos.append(p)
    quat.append(q if q is not None else (math.nan,) * 4)


def _listing(bag) -> str:
    names = _bodies(bag)
    return ", ".join(names) if names else "none (no PoseStamped, TransformStamped, Odometry, PointStamped or tf)"
