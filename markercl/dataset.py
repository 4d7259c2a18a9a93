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

__all__ = ["Dataset", "RigSource", "Pairing", "load_dataset", "IMAGE_EXTENSIONS", "VIDEO_EXTENSIONS", "DATASET_FILE"]

DATASET_FILE = "dataset.yaml"
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".pnm")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mjpeg", ".mjpg")

_TOP_KEYS = {"rigs", "pairing", "groundtruth", "mocap", "description", "name", "simulation"}
_RIG_KEYS = {"camera", "camera_name", "images", "markers", "timestamps", "mocap_body"}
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


@dataclass(frozen=True)
class RigSource:
    """A rig and where its camera's frames come from.

    Attributes:
        rig: the rig (its camera's ``width``/``height`` come from the images when
            the calibration file does not give them).
        images: the folder of images, or the video file.
        timestamps: the ``frame,timestamp`` file, or None.
        mocap_body: the rig's rigid body in the mocap file (``markercl evaluate``), or None.
        camera_file: the calibration file.
        camera_name: which camera of that file (``camera_name``; None: the file's default).
        image_size: ``(width, height)`` of the first readable image (or video
            frame), or None when there is none.
    """

    rig: Rig
    images: Path
    timestamps: Path | None = None
    mocap_body: str | None = None
    camera_file: Path | None = None
    camera_name: str | None = None
    image_size: tuple[int, int] | None = None

    @property
    def is_video(self) -> bool:
        """True when the frames come from one video file."""
        return self.images.is_file()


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
            missing folder or file. Calibration problems are
            :class:`~markercl.errors.CalibrationError` naming the calibration file.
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

    pairing = Pairing()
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
    gt = _file(p, "groundtruth", doc["groundtruth"]) if doc.get("groundtruth") is not None else None
    mocap = _file(p, "mocap", doc["mocap"]) if doc.get("mocap") is not None else None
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
    )


def _load_rig(p: Path, name: str, node: Any, notes: list[str], warnings: list[str]) -> RigSource:
    where = f"rigs.{name}"
    if not isinstance(node, dict):
        raise _err(p, where, "expected a mapping with camera, images and markers")
    _check_keys(p, node, _RIG_KEYS, where)
    for k in ("camera", "images", "markers"):
        if k not in node:
            raise _err(p, f"{where}.{k}", "missing")
    cam_path = _file(p, f"{where}.camera", node["camera"])
    cam_name = node.get("camera_name")
    if cam_name is not None:
        if isinstance(cam_name, bool) or not isinstance(cam_name, (str, int)):
            raise _err(p, f"{where}.camera_name", f"expected a camera name such as cam0, 1 or left, got {cam_name!r}")
        cam_name = str(cam_name)
    camera = load_camera(cam_path, camera=cam_name, name=name)  # CalibrationError names the file
    images = _file(p, f"{where}.images", node["images"], kind="file or folder")
    if images.is_file() and images.suffix.lower() not in VIDEO_EXTENSIONS:
        raise _err(
            p,
            f"{where}.images",
            f"expected a folder of images or a video file ({', '.join(VIDEO_EXTENSIONS)}), got {images}",
        )
    size = _first_image_size(images)
    camera = _camera_with_image_size(camera, size, f"{where}.camera", cam_path, notes, warnings)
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
    return RigSource(
        rig=rig,
        images=images,
        timestamps=ts,
        mocap_body=body,
        camera_file=cam_path,
        camera_name=cam_name,
        image_size=size,
    )


def _first_image_size(images: Path) -> tuple[int, int] | None:
    """``(width, height)`` of the first readable image of a folder (of the first few), or of a video."""
    from markercl.frames import FrameReadError, list_images, read_image

    if images.is_file():
        import cv2

        cap = cv2.VideoCapture(str(images))
        try:
            if not cap.isOpened():
                return None
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        finally:
            cap.release()
        return (w, h) if w > 0 and h > 0 else None
    for path in list(list_images(images).values())[:3]:
        try:
            img = read_image(path)
        except FrameReadError:
            continue
        return int(img.shape[1]), int(img.shape[0])
    return None


def _camera_with_image_size(
    camera: Camera, size: tuple[int, int] | None, key: str, cam_path: Path, notes: list[str], warnings: list[str]
) -> Camera:
    """The camera with the images' size where its file gives none; what does not fit is a warning."""
    if size is None:
        return camera
    w, h = size
    if camera.size is not None:
        if camera.size != size:
            warnings.append(
                f"{key}: the images are {w}x{h} but {cam_path.name} is a calibration for "
                f"{camera.width}x{camera.height}: every frame will be wrong_image_size (calibrated at another "
                "resolution, or the wrong file?)"
            )
        return camera
    notes.append(f"{key}: {cam_path.name} gives no image size; taken from the images: {w}x{h}")
    cx, cy = camera.cx, camera.cy
    if not (-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5):
        warnings.append(
            f"{key}: the principal point of {cam_path.name} ({cx:.1f}, {cy:.1f}) lies outside the {w}x{h} "
            "images: this calibration was made at another resolution"
        )
    elif abs(cx - (w - 1) / 2) > w / 4 or abs(cy - (h - 1) / 2) > h / 4:
        warnings.append(
            f"{key}: the principal point of {cam_path.name} ({cx:.1f}, {cy:.1f}) is far from the centre of "
            f"the {w}x{h} images: was this calibration made at another resolution?"
        )
    return replace(camera, width=w, height=h)
