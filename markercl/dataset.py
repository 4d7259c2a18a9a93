"""Dataset description: a folder with ``dataset.yaml``.

The format is documented in ``docs/datasets.md``; this module is its single
implementation. The minimum::

    rigs:
      A:
        camera: cam_a.yaml        # relative to dataset.yaml; any supported format
        images: a                 # rig A's camera images (they show rig B's LEDs)
        markers: {L: [-0.4155, 0.0, 0.0], R: [0.4155, 0.0, 0.0]}
      B:
        camera: cam_b.yaml
        images: b
        markers: {L: [-0.3785, 0.0, 0.0], R: [0.3785, 0.0, 0.0]}

Optional keys are listed in ``_TOP_KEYS`` and ``_RIG_KEYS`` below and in the
docs. Unknown keys, wrong types and missing files are
:class:`~markercl.errors.DatasetError` naming the key or the path.

A rig's images may also be a ROS bag (a ROS 1 ``.bag``, a ROS 2 bag folder, or one ``.db3`` /
``.mcap`` file; ``docs/ros.md``), with ``image_topic`` naming the camera's topic and, instead of
``camera``, ``camera_info_topic`` naming its ``sensor_msgs/CameraInfo`` topic. Frames from a
bag pair by their header stamps (``pairing: {by: timestamp, tolerance: 0.005}`` by default).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from markercl.camera import Camera
from markercl.errors import DatasetError
from markercl.io.calibration import load_camera
from markercl.io.files import read_user_text
from markercl.rig import Rig

__all__ = [
    "Dataset",
    "RigSource",
    "Pairing",
    "load_dataset",
    "is_dataset_file",
    "IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "DATASET_FILE",
    "BAG_PAIRING",
]

DATASET_FILE = "dataset.yaml"
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".pnm")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mjpeg", ".mjpg")

_TOP_KEYS = {"rigs", "pairing", "groundtruth", "mocap", "description", "name", "simulation"}
_RIG_KEYS = {
    "camera",
    "camera_name",
    "images",
    "markers",
    "timestamps",
    "mocap_body",
    "image_topic",
    "camera_info_topic",
    "stamp",
}
_STAMPS = ("header", "receive")
_PAIRING_KEYS = {"by", "tolerance", "unit"}
_TIME_UNITS = ("auto", "s", "ms", "us", "ns")
_PAIRING_MODES = ("stem", "timestamp", "index")


@dataclass(frozen=True)
class Pairing:
    """How images of A and B are paired.

    ``by``: ``stem`` (identical file stems, the default), ``timestamp``
    (nearest timestamps within ``tolerance`` seconds) or ``index`` (the k-th
    frame of each camera; for videos).
    """

    by: str = "stem"
    tolerance: float = 0.005
    unit: str = "auto"  # unit of timestamps parsed from file names: s, ms, us, ns or auto


#: the pairing of a dataset with a ROS bag that does not give one: header stamps within 5 ms
BAG_PAIRING = Pairing(by="timestamp", tolerance=0.005)


@dataclass(frozen=True)
class RigSource:
    """A rig and where its camera's frames come from.

    Attributes:
        rig: the rig (its camera's ``width``/``height`` come from the images when
            the calibration file does not give them).
        images: the folder of images, the video file, or the ROS bag.
        timestamps: the ``frame,timestamp`` file, or None.
        mocap_body: the rig's rigid body in the mocap file (``markercl evaluate``), or None.
        camera_file: the calibration file (None when the camera comes from ``camera_info_topic``).
        camera_name: which camera of that file (``camera_name``; None: the file's default).
        image_size: ``(width, height)`` of the first readable image (or video
            frame, or bag message), or None when there is none.
        image_topic: the bag's ``sensor_msgs/Image`` or ``CompressedImage`` topic (None: not a bag).
        camera_info_topic: the bag's ``sensor_msgs/CameraInfo`` topic the camera came from, or None.
        stamp: what names and times a bag's frames: ``header`` (``header.stamp``) or ``receive``
            (the bag's receive time, for drivers that do not stamp their images).
    """

    rig: Rig
    images: Path
    timestamps: Path | None = None
    mocap_body: str | None = None
    camera_file: Path | None = None
    camera_name: str | None = None
    image_size: tuple[int, int] | None = None
    image_topic: str | None = None
    camera_info_topic: str | None = None
    stamp: str = "header"

    @property
    def is_bag(self) -> bool:
        """True when the frames come from a topic of a ROS bag."""
        return self.image_topic is not None

    @property
    def is_video(self) -> bool:
        """True when the frames come from one video file."""
        return not self.is_bag and self.images.is_file()

    @property
    def camera_source(self) -> str:
        """Where the camera came from, for messages: the file (and camera name), or the topic."""
        if self.camera_file is not None:
            return str(self.camera_file) + (f" (camera {self.camera_name!r})" if self.camera_name is not None else "")
        return f"{self.images}: {self.camera_info_topic} (camera_info)"


@dataclass(frozen=True)
class Dataset:
    """A loaded ``dataset.yaml``. Paths are absolute.

    Attributes:
        path: the ``dataset.yaml``.
        a, b: the two rigs and their frames.
        pairing: how their frames pair.
        groundtruth: a poses CSV of the true poses, or None.
        mocap: the motion-capture export, or None.
        description: free text.
        extra: ``simulation`` and ``name``, as written.
        pairing_given: whether ``dataset.yaml`` sets ``pairing`` (else the default: ``stem``,
            or :data:`BAG_PAIRING` when a rig's images are a bag).
        notes: what was assumed (e.g. an image size taken from the images).
        warnings: what will probably go wrong (e.g. images of another size than
            the calibration's: every frame would be ``wrong_image_size``).
    """

    path: Path
    a: RigSource
    b: RigSource
    pairing: Pairing = field(default_factory=Pairing)
    groundtruth: Path | None = None
    mocap: Path | None = None
    description: str = ""
    extra: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    pairing_given: bool = True

    @property
    def has_bag(self) -> bool:
        """True when a rig's frames come from a ROS bag."""
        return self.a.is_bag or self.b.is_bag

    @property
    def root(self) -> Path:
        """The dataset's folder."""
        return self.path.parent

    @property
    def rig_a(self) -> Rig:
        """Rig A."""
        return self.a.rig

    @property
    def rig_b(self) -> Rig:
        """Rig B."""
        return self.b.rig


# ------------------------------------------------------------------ loading
def _err(path: Path, key: str, problem: str) -> DatasetError:
    return DatasetError(path, problem, key)


def _check_keys(path: Path, node: dict, allowed: set, where: str) -> None:
    unknown = sorted(set(map(str, node)) - allowed)
    if unknown:
        k = f"{where}.{unknown[0]}" if where else unknown[0]
        raise _err(path, k, f"unknown key (allowed here: {', '.join(sorted(allowed))})")


def _vec3(path: Path, key: str, v: Any) -> list[float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise _err(path, key, f"expected a list of 3 numbers (metres), got {v!r}")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise _err(path, key, f"expected a list of 3 finite numbers (metres), got {v!r}")
        out.append(float(x))
    return out


def _file(path: Path, key: str, v: Any, must_exist: bool = True, kind: str = "file") -> Path:
    if not isinstance(v, str) or not v:
        raise _err(path, key, f"expected a path (string), got {v!r}")
    p = Path(v)
    if not p.is_absolute():
        p = path.parent / p
    if must_exist:
        if not p.exists():
            raise _err(path, key, f"{kind} not found: {p}")
        if kind == "file" and not p.is_file():
            raise _err(path, key, f"not a file: {p}")
        if kind == "folder" and not p.is_dir():
            raise _err(path, key, f"not a folder: {p}")
    return p


def _bag_or_file(path: Path, key: str, v: Any) -> Path:
    """A path that must be a file or a ROS 2 bag folder (``mocap``, ``groundtruth`` may be bags)."""
    from markercl.ros._bag import is_bag_path

    f = _file(path, key, v, kind="file or folder")
    if f.is_dir() and not is_bag_path(f):
        raise _err(path, key, f"not a file (nor a ROS 2 bag folder with metadata.yaml): {f}")
    return f


def is_dataset_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a dataset description: a folder with ``dataset.yaml``, a file named
    ``dataset.yaml``, or another ``.yaml`` / ``.yml`` file whose top level has ``rigs`` (such as
    the ``dataset_bag.yaml`` of ``markercl simulate --bag``). Reads at most the file's text."""
    p = Path(path)
    if p.is_dir():
        return (p / DATASET_FILE).is_file()
    if p.name == DATASET_FILE:
        return True
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        return False
    try:
        if p.stat().st_size > 1_000_000:
            return False
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    return isinstance(doc, dict) and isinstance(doc.get("rigs"), dict)


def load_dataset(path: str | os.PathLike) -> Dataset:
    """Load and validate a dataset from its folder or its ``dataset.yaml``.

    A calibration without an image size takes it from the rig's first image;
    images of another size than the calibration's are reported in
    :attr:`Dataset.warnings` (the frames get ``wrong_image_size`` when solved).

    Args:
        path: the dataset's folder or its ``dataset.yaml``.

    Returns:
        The :class:`Dataset`.

    Raises:
        DatasetError: no dataset.yaml, invalid YAML, unknown key, wrong type,
            missing folder or file; for a bag, an unknown topic (the message lists the bag's
            topics with their types and counts). Calibration problems are
            :class:`~markercl.errors.CalibrationError` naming the calibration file (or the
            bag and its camera_info topic).
        RosbagsMissing: a rig's images are a bag and ``rosbags`` is not installed.
    """
    p = Path(path)
    if p.is_dir():
        p = p / DATASET_FILE
    if not p.is_file():
        raise DatasetError(p, f"no {DATASET_FILE} here" if p.name == DATASET_FILE else "file not found")
    p = p.resolve()
    text = read_user_text(p, DatasetError)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DatasetError(p, f"invalid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise DatasetError(p, "the top level must be a mapping with a 'rigs' key")
    _check_keys(p, doc, _TOP_KEYS, "")
    rigs = doc.get("rigs")
    if not isinstance(rigs, dict):
        raise _err(p, "rigs", "missing, or not a mapping with keys A and B")
    for k in rigs:
        if k not in ("A", "B"):
            raise _err(p, f"rigs.{k}", "unknown rig (expected exactly A and B)")
    sources = {}
    notes: list[str] = []
    warnings: list[str] = []
    for name in ("A", "B"):
        if name not in rigs:
            raise _err(p, f"rigs.{name}", "missing")
        sources[name] = _load_rig(p, name, rigs[name], notes, warnings)

    if sources["A"].is_bag and sources["B"].is_bag:
        sa, sb = sources["A"], sources["B"]
        if sa.images.resolve() == sb.images.resolve() and sa.image_topic == sb.image_topic:
            raise _err(
                p,
                "rigs.B.image_topic",
                f"the same topic as rig A ({sa.image_topic!r} of {sa.images}): each rig's camera has its own topic",
            )
    pairing = BAG_PAIRING if (sources["A"].is_bag or sources["B"].is_bag) else Pairing()
    if "pairing" in doc:
        pv = doc["pairing"]
        if isinstance(pv, str):
            pv = {"by": pv}
        if not isinstance(pv, dict):
            raise _err(p, "pairing", f"expected 'stem', 'timestamp', 'index' or a mapping, got {pv!r}")
        _check_keys(p, pv, _PAIRING_KEYS, "pairing")
        by = pv.get("by", "stem")
        if by not in _PAIRING_MODES:
            raise _err(p, "pairing.by", f"expected one of {', '.join(_PAIRING_MODES)}, got {by!r}")
        tol = pv.get("tolerance", Pairing.tolerance)
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not tol >= 0:
            raise _err(p, "pairing.tolerance", f"expected a non-negative number of seconds, got {tol!r}")
        unit = pv.get("unit", "auto")
        if unit not in _TIME_UNITS:
            raise _err(p, "pairing.unit", f"expected one of {', '.join(_TIME_UNITS)}, got {unit!r}")
        pairing = Pairing(by=by, tolerance=float(tol), unit=unit)
    gt = _bag_or_file(p, "groundtruth", doc["groundtruth"]) if doc.get("groundtruth") is not None else None
    mocap = _bag_or_file(p, "mocap", doc["mocap"]) if doc.get("mocap") is not None else None
    desc = doc.get("description", "") or ""
    if not isinstance(desc, str):
        raise _err(p, "description", "expected text")
    extra = {k: doc[k] for k in ("simulation", "name") if k in doc}
    return Dataset(
        path=p,
        a=sources["A"],
        b=sources["B"],
        pairing=pairing,
        groundtruth=gt,
        mocap=mocap,
        description=desc,
        extra=extra,
        notes=tuple(notes),
        warnings=tuple(warnings),
        pairing_given="pairing" in doc,
    )


def _load_rig(p: Path, name: str, node: Any, notes: list[str], warnings: list[str]) -> RigSource:
    where = f"rigs.{name}"
    if not isinstance(node, dict):
        raise _err(p, where, "expected a mapping with camera, images and markers")
    _check_keys(p, node, _RIG_KEYS, where)
    for k in ("images", "markers"):
        if k not in node:
            raise _err(p, f"{where}.{k}", "missing")
    images = _file(p, f"{where}.images", node["images"], kind="file or folder")
    bag = _bag_keys(p, where, node, images, name)
    if "camera" in node and node.get("camera_info_topic") is not None:
        raise _err(
            p,
            f"{where}.camera_info_topic",
            "give either camera (a calibration file) or camera_info_topic (the bag's CameraInfo), not both",
        )
    if "camera" not in node and node.get("camera_info_topic") is None:
        raise _err(
            p,
            f"{where}.camera",
            "missing" + (" (or camera_info_topic: the bag's sensor_msgs/CameraInfo topic)" if bag else ""),
        )
    cam_name = node.get("camera_name")
    if cam_name is not None:
        if isinstance(cam_name, bool) or not isinstance(cam_name, (str, int)):
            raise _err(p, f"{where}.camera_name", f"expected a camera name such as cam0, 1 or left, got {cam_name!r}")
        if "camera" not in node:
            raise _err(p, f"{where}.camera_name", "names a camera of the calibration file: give camera too")
        cam_name = str(cam_name)
    cam_path = None
    if "camera" in node:
        cam_path = _file(p, f"{where}.camera", node["camera"])
        camera = load_camera(cam_path, camera=cam_name, name=name)  # CalibrationError names the file
        cam_label = cam_path.name
    else:
        camera = bag["camera"]
        cam_label = f"the camera_info of {bag['camera_info_topic']}"
    if bag:
        size = bag["size"]
    else:
        if images.is_file() and images.suffix.lower() not in VIDEO_EXTENSIONS:
            raise _err(
                p,
                f"{where}.images",
                f"expected a folder of images, a video file ({', '.join(VIDEO_EXTENSIONS)}) or a ROS bag "
                f"(.bag, .mcap, .db3), got {images}",
            )
        size = _first_image_size(images)
    cam_key = f"{where}.camera" if cam_path is not None else f"{where}.camera_info_topic"
    camera = _camera_with_image_size(camera, size, cam_key, cam_label, notes, warnings)
    markers = node["markers"]
    if not isinstance(markers, dict):
        raise _err(p, f"{where}.markers", "expected a mapping {L: [x, y, z], R: [x, y, z]}")
    _check_keys(p, markers, {"L", "R"}, f"{where}.markers")
    for k in ("L", "R"):
        if k not in markers:
            raise _err(p, f"{where}.markers.{k}", "missing")
    L = _vec3(p, f"{where}.markers.L", markers["L"])
    R = _vec3(p, f"{where}.markers.R", markers["R"])
    try:
        rig = Rig(name=name, camera=camera, L=L, R=R)
    except ValueError as exc:
        raise _err(p, f"{where}.markers", str(exc)) from None
    ts = _file(p, f"{where}.timestamps", node["timestamps"]) if node.get("timestamps") is not None else None
    body = node.get("mocap_body")
    if body is not None and not isinstance(body, str):
        raise _err(p, f"{where}.mocap_body", f"expected a rigid body name, got {body!r}")
    notes.extend(bag.get("notes", ()))
    return RigSource(
        rig=rig,
        images=images,
        timestamps=ts,
        mocap_body=body,
        camera_file=cam_path,
        camera_name=cam_name,
        image_size=size,
        image_topic=bag.get("image_topic"),
        camera_info_topic=bag.get("camera_info_topic"),
        stamp=bag.get("stamp", "header"),
    )


def _topic(p: Path, key: str, v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise _err(p, key, f"expected a topic name such as /camera/image_raw, got {v!r}")
    v = v.strip()
    return v if v.startswith("/") else "/" + v


def _bag_keys(p: Path, where: str, node: dict, images: Path, name: str) -> dict:
    """The bag keys of a rig (empty for image folders and videos), checked against the bag, with
    what the loader needs from it, read in one opening: ``camera`` (from the first message of
    ``camera_info_topic``, when given; the later ones are checked when the frames are indexed,
    :mod:`markercl.ros.source`) and ``size`` (of the first image that decodes).

    Raises:
        DatasetError: bag keys for a folder or video, a bag without ``image_topic`` (the message
            lists its image topics), a topic the bag does not have (it lists every topic), or
            ``timestamps`` for a bag.
        RosbagsMissing: rosbags is not installed.
    """
    from markercl.ros._bag import is_bag_path

    given = [k for k in ("image_topic", "camera_info_topic", "stamp") if node.get(k) is not None]
    if not is_bag_path(images) and node.get("image_topic") is None:
        if given:
            raise _err(p, f"{where}.{given[0]}", f"is for a ROS bag, but images is not one: {images}")
        return {}
    from markercl.ros import BagError, open_bag
    from markercl.ros.camera_info import CAMERA_INFO_TYPE, CameraInfoChecker
    from markercl.ros.images import IMAGE_TYPES, first_image_size

    if node.get("timestamps") is not None:
        raise _err(
            p,
            f"{where}.timestamps",
            "the frames of a bag are timed by their header stamps (or receive times with stamp: receive); "
            "a timestamps file is for image folders and videos",
        )
    stamp = node.get("stamp", "header")
    if stamp not in _STAMPS:
        raise _err(p, f"{where}.stamp", f"expected header or receive, got {stamp!r}")
    out: dict = {"stamp": stamp}
    key = f"{where}.images"
    try:
        with open_bag(images) as bag:
            out["notes"] = list(bag.notes)
            if node.get("image_topic") is None:
                raise _err(
                    p,
                    f"{where}.image_topic",
                    f"missing: {images} is a ROS bag; name the topic of rig {where[-1]}'s camera; its image "
                    f"topics are: {bag.describe_topics(IMAGE_TYPES)}",
                )
            key = f"{where}.image_topic"
            out["image_topic"] = topic = _topic(p, key, node["image_topic"])
            bag.connections(topic, IMAGE_TYPES, what="image topic")
            if node.get("camera_info_topic") is not None:
                key = f"{where}.camera_info_topic"
                out["camera_info_topic"] = ci = _topic(p, key, node["camera_info_topic"])
                conns = bag.connections(ci, (CAMERA_INFO_TYPE,), what="camera_info topic")
                if "camera" not in node:
                    chk = CameraInfoChecker(bag, ci, name)
                    for conn, _, raw in bag.messages(conns):
                        chk.add(conn.msgtype, raw)
                        if chk.first is not None:
                            break
                    out["camera"] = chk.result().camera  # CalibrationError names the bag and topic
            key = f"{where}.image_topic"
            out["size"] = first_image_size(bag, topic, stamp)
    except BagError as exc:
        raise _err(p, key, f"{images}: {exc.problem}") from None
    return out


def _first_image_size(images: Path) -> tuple[int, int] | None:
    """``(width, height)`` of the first readable image of a folder (of the first few), or of a video."""
    from markercl.frames import FrameReadError, VideoReader, list_images, read_image

    if images.is_file():
        return VideoReader.frame_size(images)
    for path in list(list_images(images).values())[:3]:
        try:
            img = read_image(path)
        except FrameReadError:
            continue
        return int(img.shape[1]), int(img.shape[0])
    return None


def _camera_with_image_size(
    camera: Camera, size: tuple[int, int] | None, key: str, label: str, notes: list[str], warnings: list[str]
) -> Camera:
    """The camera with the images' size where its calibration gives none; what does not fit is a
    warning. ``label`` names the calibration in messages (a file name, or a camera_info topic)."""
    if size is None:
        return camera
    w, h = size
    if camera.size is not None:
        if camera.size != size:
            warnings.append(
                f"{key}: the images are {w}x{h} but {label} is a calibration for "
                f"{camera.width}x{camera.height}: every frame will be wrong_image_size (calibrated at another "
                "resolution, or the wrong file?)"
            )
        return camera
    notes.append(f"{key}: {label} gives no image size; taken from the images: {w}x{h}")
    cx, cy = camera.cx, camera.cy
    if not (-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5):
        warnings.append(
            f"{key}: the principal point of {label} ({cx:.1f}, {cy:.1f}) lies outside the {w}x{h} "
            "images: this calibration was made at another resolution"
        )
    elif abs(cx - (w - 1) / 2) > w / 4 or abs(cy - (h - 1) / 2) > h / 4:
        warnings.append(
            f"{key}: the principal point of {label} ({cx:.1f}, {cy:.1f}) is far from the centre of "
            f"the {w}x{h} images: was this calibration made at another resolution?"
        )
    return replace(camera, width=w, height=h)
