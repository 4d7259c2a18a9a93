"""A camera's calibration from its ``sensor_msgs/CameraInfo`` topic.

The first message of the topic gives the :class:`markercl.camera.Camera`, as a ROS
``camera_info`` YAML file of the same values gives it (:func:`markercl.io.calibration.load_camera`):

* ``distortion_model``: ``plumb_bob`` (4 or 5 coefficients) and ``rational_polynomial`` (8)
  are OpenCV's pinhole model (``radtan``), ``equidistant`` (4) is ``fisheye``; an empty model
  with no coefficients is a pinhole camera without distortion;
* ``K`` is the intrinsic matrix and ``D`` the coefficients, for the raw image (``image_raw``);
  with ``rectified=True`` (for an ``image_rect`` topic) ``P[:3, :3]`` and no distortion;
* ``width``/``height`` the image size; ``binning_x``/``binning_y`` and a ``roi`` that is not
  the full image are applied as ``image_geometry`` does (the camera of the binned, cropped
  image: ``cx' = (cx - x_offset) / binning_x``, ...).

Later messages that differ from the first (another calibration loaded during the recording)
are counted and reported as a warning; markercl uses the first.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from markercl.errors import CalibrationError
from markercl.ros._bag import Bag, BagError, format_time_ns, open_bag, stamp_ns

if TYPE_CHECKING:
    from markercl.camera import Camera
    from markercl.ros._bag import BagWriter

__all__ = ["CameraInfoResult", "camera_from_camera_info", "read_camera_info", "camera_info_fields", "CAMERA_INFO_TYPE"]

CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"

_MODELS = {"plumb_bob": "radtan", "rational_polynomial": "radtan", "equidistant": "fisheye", "fisheye": "fisheye"}


def _field(msg: Any, name: str):
    """ROS 2 lower-case (``k``) or ROS 1 upper-case (``K``) field."""
    v = getattr(msg, name, None)
    if v is None:
        v = getattr(msg, name.upper())
    return v


def camera_from_camera_info(msg: Any, *, name: str = "", where: str = "", rectified: bool = False) -> Camera:
    """A :class:`~markercl.camera.Camera` from one CameraInfo message (either ROS version).

    Args:
        msg: a deserialised ``sensor_msgs/CameraInfo``.
        name: the camera's label; where: for messages (bag and topic).
        rectified: use ``P`` without distortion (for rectified images) instead of ``K`` and ``D``.

    Raises:
        CalibrationError: an all-zero ``K`` (an uncalibrated camera), an unknown distortion
            model, a coefficient count the model does not take.
    """
    from markercl.camera import Camera

    K = np.asarray(_field(msg, "k"), dtype=np.float64).reshape(3, 3)
    D = np.asarray(_field(msg, "d"), dtype=np.float64).reshape(-1)
    P = np.asarray(_field(msg, "p"), dtype=np.float64).reshape(3, 4)
    model_name = str(msg.distortion_model or "").strip()
    if rectified:
        K, D, model = P[:, :3].copy(), np.zeros(0), "radtan"
    else:
        if not model_name and not np.any(D):
            model = "radtan"
            D = np.zeros(0)
        elif model_name not in _MODELS:
            raise CalibrationError(
                where,
                f"unsupported distortion model {model_name!r} (supported: plumb_bob, rational_polynomial, equidistant)",
                "distortion_model",
            )
        else:
            model = _MODELS[model_name]
            need = {"plumb_bob": (4, 5), "rational_polynomial": (8,), "equidistant": (4,), "fisheye": (4,)}[model_name]
            if D.size not in need:
                raise CalibrationError(
                    where, f"{model_name} takes {' or '.join(map(str, need))} coefficients, got {D.size}", "D"
                )
    if not np.any(K):
        raise CalibrationError(where, "K is all zeros: the camera publishing this camera_info is not calibrated", "K")
    w, h = int(msg.width), int(msg.height)
    bx, by = max(int(msg.binning_x), 1), max(int(msg.binning_y), 1)
    roi = msg.roi
    if int(roi.width) and int(roi.height) and (int(roi.width), int(roi.height)) != (w, h):
        K = K.copy()
        K[0, 2] -= int(roi.x_offset)
        K[1, 2] -= int(roi.y_offset)
        w, h = int(roi.width), int(roi.height)
    if bx > 1 or by > 1:
        K = K.copy()
        K[0, :] /= bx
        K[1, :] /= by
        w, h = w // bx, h // by
    try:
        return Camera(K=K, dist=D, model=model, width=w or None, height=h or None, name=name, source=where or None)
    except ValueError as exc:
        raise CalibrationError(where, str(exc)) from None


def camera_info_fields(msg: Any) -> tuple:
    """The calibration values of a message, for comparing two messages (stamps excluded)."""
    roi = msg.roi
    return (
        int(msg.width),
        int(msg.height),
        str(msg.distortion_model),
        tuple(np.asarray(_field(msg, "d"), dtype=np.float64).tolist()),
        tuple(np.asarray(_field(msg, "k"), dtype=np.float64).tolist()),
        tuple(np.asarray(_field(msg, "p"), dtype=np.float64).tolist()),
        int(msg.binning_x),
        int(msg.binning_y),
        (int(roi.x_offset), int(roi.y_offset), int(roi.width), int(roi.height)),
    )


@dataclass(frozen=True, eq=False)
class CameraInfoResult:
    """:func:`read_camera_info`: the camera, and what the topic's other messages say.

    Attributes:
        camera: from the first message.
        stamp_ns: its header stamp.
        n_messages: messages read (1 with ``check=False``).
        n_differ: later messages whose calibration differs from the first.
        first_differ_ns: the header stamp of the first of those (None if none).
        warning: a sentence for the user, "" if nothing to say.
    """

    camera: Any
    stamp_ns: int
    n_messages: int
    n_differ: int = 0
    first_differ_ns: int | None = None
    warning: str = ""


class CameraInfoChecker:
    """Compares the messages of a camera_info topic with its first (for a pass that reads them anyway)."""

    def __init__(self, bag: Bag, topic: str, name: str = "", rectified: bool = False):
        self.bag, self.topic, self.name, self.rectified = bag, topic, name, rectified
        self.first = None
        self.first_stamp = 0
        self.n = 0
        self.n_differ = 0
        self.first_differ: int | None = None

    def add(self, msgtype: str, raw: bytes) -> None:
        """Take one raw CameraInfo message: the first gives the camera, later ones are compared with it."""
        try:
            m = self.bag.deserialize(raw, msgtype)
        except Exception:  # noqa: S112 - a malformed later message is not a calibration change
            return
        self.n += 1
        if self.first is None:
            self.first = m
            self.first_fields = camera_info_fields(m)
            self.first_stamp = stamp_ns(m.header.stamp)
            return
        if camera_info_fields(m) != self.first_fields:
            self.n_differ += 1
            if self.first_differ is None:
                self.first_differ = stamp_ns(m.header.stamp)

    def result(self) -> CameraInfoResult:
        """The camera of the first message and how many later ones differed; raises ``BagError`` with none."""
        where = f"{self.bag.path}: {self.topic}"
        if self.first is None:
            raise BagError(self.bag.path, f"camera_info topic {self.topic!r} has no readable message")
        cam = camera_from_camera_info(self.first, name=self.name, where=where, rectified=self.rectified)
        warning = ""
        if self.n_differ:
            warning = (
                f"{where}: {self.n_differ} of {self.n} camera_info messages differ from the first "
                f"(first at {format_time_ns(self.first_differ)}); markercl uses the first message's calibration"
            )
        return CameraInfoResult(cam, self.first_stamp, self.n, self.n_differ, self.first_differ, warning)


def read_camera_info(
    path: str | os.PathLike,
    topic: str,
    *,
    name: str = "",
    check: bool = True,
    rectified: bool = False,
) -> CameraInfoResult:
    """The camera of a bag's camera_info topic (see the module docstring).

    Args:
        path: the bag; topic: a ``sensor_msgs/CameraInfo`` topic.
        name: the camera's label (e.g. ``A``).
        check: also read the topic's other messages and report those that differ (this reads
            the part of the bag the topic spans; ``False`` reads only the first message).
        rectified: see :func:`camera_from_camera_info`.

    Raises:
        BagError: no such topic (the message lists the bag's topics), not a CameraInfo topic, no
            readable message.
        CalibrationError: the first message is not a usable calibration.
    """
    with open_bag(path) as bag:
        conns = bag.connections(topic, (CAMERA_INFO_TYPE,), what="camera_info topic")
        chk = CameraInfoChecker(bag, topic, name, rectified)
        try:
            for conn, _, raw in bag.messages(conns):
                chk.add(conn.msgtype, raw)
                if not check and chk.first is not None:
                    break
        except BagError:
            if chk.first is None:
                raise
        return chk.result()


def camera_info_message(writer: BagWriter, cam: Camera, t_ns: int, frame_id: str = "") -> Any:
    """A CameraInfo message of ``cam`` for a :class:`~markercl.ros.BagWriter` (the inverse of
    :func:`camera_from_camera_info`, for test and simulated bags)."""
    from markercl.io.calibration import ros_distortion

    dm, D = ros_distortion(cam)
    P = np.hstack([cam.K, np.zeros((3, 1))])
    roi = writer.msg("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return writer.msg(
        CAMERA_INFO_TYPE,
        header=writer.header(t_ns, frame_id),
        height=int(cam.height or 0),
        width=int(cam.width or 0),
        distortion_model=dm,
        d=np.array(D, dtype=np.float64),
        k=np.array(cam.K, dtype=np.float64).reshape(9),
        r=np.eye(3).reshape(9),
        p=P.reshape(12),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


__all__ += ["camera_info_message", "CameraInfoChecker"]
