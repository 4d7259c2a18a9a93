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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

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
    """A rig and where its camera's frames come from."""

    rig: Rig
    images: Path
    timestamps: Path | None = None
    mocap_body: str | None = None

    @property
    def is_video(self) -> bool:
        return self.images.is_file()


@dataclass(frozen=True)
class Dataset:
    """A loaded ``dataset.yaml``. Paths are absolute."""

    path: Path
    a: RigSource
    b: RigSource
    pairing: Pairing = field(default_factory=Pairing)
    groundtruth: Path | None = None
    mocap: Path | None = None
    description: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def root(self) -> Path:
        return self.path.parent

    @property
    def rig_a(self) -> Rig:
        return self.a.rig

    @property
    def rig_b(self) -> Rig:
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
    for name in ("A", "B"):
        if name not in rigs:
            raise _err(p, f"rigs.{name}", "missing")
        sources[name] = _load_rig(p, name, rigs[name])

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
    )


def _load_rig(p: Path, name: str, node: Any) -> RigSource:
    where = f"rigs.{name}"
    if not isinstance(node, dict):
        raise _err(p, where, "expected a mapping with camera, images and markers")
    _check_keys(p, node, _RIG_KEYS, where)
    for k in ("camera", "images", "markers"):
        if k not in node:
            raise _err(p, f"{where}.{k}", "missing")
    cam_path = _file(p, f"{where}.camera", node["camera"])
    cam_name = node.get("camera_name")
    if cam_name is not None and not isinstance(cam_name, str):
        raise _err(p, f"{where}.camera_name", f"expected a camera name such as cam0, got {cam_name!r}")
    camera = load_camera(cam_path, camera=cam_name, name=name)  # CalibrationError names the file
    images = _file(p, f"{where}.images", node["images"], kind="file or folder")
    if images.is_file() and images.suffix.lower() not in VIDEO_EXTENSIONS:
        raise _err(
            p,
            f"{where}.images",
            f"expected a folder of images or a video file ({', '.join(VIDEO_EXTENSIONS)}), got {images}",
        )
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
    return RigSource(rig=rig, images=images, timestamps=ts, mocap_body=body)
