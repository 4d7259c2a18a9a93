"""Camera calibration files: read three formats, detected from the content, and write them.

Formats (see ``docs/datasets.md``):

OpenCV FileStorage YAML
    ``%YAML:1.0`` with ``!!opencv-matrix`` nodes, as written by
    ``cv::FileStorage`` and the OpenCV calibration samples. Keys
    ``camera_matrix`` / ``Camera_Matrix`` / ``cameraMatrix`` / ``K`` and
    ``distortion_coefficients`` / ``Distortion_Coefficients`` /
    ``distCoeffs`` / ``dist_coeffs`` / ``D`` (1xN or Nx1), optional
    ``image_width`` / ``image_height``, and optional ``distortion_model``
    (``fisheye`` or ``equidistant`` for the fisheye model; default radtan).
ROS camera_info YAML
    ``camera_matrix: {rows, cols, data}``, ``distortion_model``
    (``plumb_bob``, ``rational_polynomial``, ``equidistant``),
    ``distortion_coefficients``, ``image_width``, ``image_height``.
Kalibr camchain YAML
    ``cam0: {camera_model: pinhole, intrinsics: [fu, fv, cu, cv],
    distortion_model: radtan|equidistant|none, distortion_coeffs: [...],
    resolution: [w, h]}``; ``cam1``, ... The camera is picked by name
    (default: the only one, or ``cam0``).

Every problem is reported as a :class:`~markercl.errors.CalibrationError`
naming the file and the key.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from markercl.camera import Camera
from markercl.errors import CalibrationError
from markercl.io.files import atomic_write_text, read_user_text

__all__ = ["load_camera", "save_camera", "detect_format", "FORMATS"]

FORMATS = ("opencv", "ros", "kalibr")

_K_KEYS = ("camera_matrix", "Camera_Matrix", "cameraMatrix", "CameraMatrix", "K", "intrinsic_matrix")
_D_KEYS = (
    "distortion_coefficients",
    "Distortion_Coefficients",
    "distCoeffs",
    "dist_coeffs",
    "DistCoeffs",
    "D",
    "distortion",
)
_W_KEYS = ("image_width", "Image_Width", "imageWidth", "width")
_H_KEYS = ("image_height", "Image_Height", "imageHeight", "height")

_ROS_MODELS = {
    "plumb_bob": "radtan",
    "rational_polynomial": "radtan",
    "radtan": "radtan",
    "equidistant": "fisheye",
    "fisheye": "fisheye",
}
_KALIBR_MODELS = {"radtan": "radtan", "equidistant": "fisheye", "none": "radtan"}


def detect_format(text: str) -> str:
    """``"opencv"``, ``"ros"`` or ``"kalibr"`` from a file's text (raises ``ValueError``)."""
    head = text.lstrip()
    if head.startswith("%YAML") or "!!opencv-matrix" in text or head.startswith("<?xml"):
        return "opencv"
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"not valid YAML ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(doc, dict):
        raise ValueError("not a calibration file: the top level is not a mapping")
    if any(re.fullmatch(r"cam\d+", str(k)) and isinstance(v, dict) for k, v in doc.items()):
        return "kalibr"
    if isinstance(doc.get("camera_matrix"), dict) or "distortion_model" in doc:
        return "ros"
    if any(k in doc for k in _K_KEYS):
        return "opencv"  # plain YAML with OpenCV key names
    raise ValueError("not a known calibration format (no camera_matrix, no cam0)")


def load_camera(path: str | os.PathLike, camera: str | None = None, name: str | None = None) -> Camera:
    """Load a camera calibration, detecting the format from the file's content.

    Args:
        path: the calibration file.
        camera: for Kalibr camchains, which camera (``cam0``, ``cam1``, ...).
        name: label for the returned camera (default: the file's own name or stem).

    Raises:
        CalibrationError: missing or unreadable file, unknown format, missing
            key, wrong shape, unsupported model. The message names the file
            and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(p, "calibration file not found" if not p.exists() else "not a file")
    text = read_user_text(p, CalibrationError)
    try:
        fmt = detect_format(text)
    except ValueError as exc:
        raise CalibrationError(p, str(exc)) from None
    if fmt == "opencv":
        params = _read_opencv(p, text)
    elif fmt == "ros":
        params = _read_ros(p, yaml.safe_load(text))
    else:
        params = _read_kalibr(p, yaml.safe_load(text), camera)
    label = name or params.pop("name", None) or p.stem
    params.pop("name", None)
    try:
        return Camera(name=label, source=str(p), **params)
    except ValueError as exc:
        raise CalibrationError(p, str(exc)) from None


# ---------------------------------------------------------------- readers
def _matrix(p: Path, key: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A matrix from a ROS ``{rows, cols, data}`` mapping, a nested or flat list."""
    if isinstance(value, dict):
        if "data" not in value:
            raise CalibrationError(p, "matrix has no 'data'", key)
        data = value["data"]
        rows, cols = value.get("rows"), value.get("cols")
    else:
        data, rows, cols = value, None, None
    try:
        arr = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(p, f"not a numeric matrix: {data!r}", key) from None
    if rows is not None and cols is not None:
        if arr.size != int(rows) * int(cols):
            raise CalibrationError(p, f"{arr.size} values for a {rows}x{cols} matrix", key)
        arr = arr.reshape(int(rows), int(cols))
    if shape is not None:
        if arr.size != int(np.prod(shape)):
            raise CalibrationError(p, f"expected {shape[0]}x{shape[1]} values, got {arr.size}", key)
        arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(p, "contains non-finite values", key)
    return arr


def _first(doc: dict, keys: tuple[str, ...]):
    for k in keys:
        if k in doc and doc[k] is not None:
            return k, doc[k]
    return None, None


def _missing(p: Path, keys: tuple[str, ...]) -> CalibrationError:
    also = ", ".join(repr(k) for k in keys[1:])
    return CalibrationError(p, f"missing key (also looked for {also})", keys[0])


def _read_opencv(p: Path, text: str) -> dict:
    import cv2  # only the camera layer talks to OpenCV

    if (
        not text.lstrip().startswith("%YAML")
        and "!!opencv-matrix" not in text
        and not text.lstrip().startswith("<?xml")
    ):
        # plain YAML that uses OpenCV's key names
        return _read_plain_opencv_yaml(p, yaml.safe_load(text))
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # cv2 wraps its parse errors in SystemError in places
        detail = str(exc.__cause__ or exc).strip().splitlines()
        raise CalibrationError(
            p, "OpenCV cannot parse this FileStorage file" + (f": {detail[-1]}" if detail else "")
        ) from None
    if not fs.isOpened():
        raise CalibrationError(p, "OpenCV cannot open this FileStorage file")

    def node(keys):
        for k in keys:
            n = fs.getNode(k)
            if not n.empty():
                return k, n
        return None, None

    def mat(key, n):
        try:
            if n.isMap():
                return n.mat()
            if n.isSeq():
                return np.asarray([n.at(i).real() for i in range(n.size())])
        except (cv2.error, SystemError):  # e.g. rows x cols that do not match the data
            raise CalibrationError(
                p, "not a valid matrix: do rows and cols match the number of data values?", key
            ) from None
        return None

    try:
        kk, kn = node(_K_KEYS)
        if kn is None:
            raise _missing(p, _K_KEYS)
        K = mat(kk, kn)
        if K is None:
            raise CalibrationError(p, "not a matrix", kk)
        K = _matrix(p, kk, K, (3, 3))
        dk, dn = node(_D_KEYS)
        if dn is None:
            raise _missing(p, _D_KEYS)
        D = mat(dk, dn)
        if D is None:
            raise CalibrationError(p, "not a matrix", dk)
        D = _matrix(p, dk, D).reshape(-1)
        w = h = None
        for keys in (_W_KEYS, _H_KEYS):
            _, n = node(keys)
            val = None if n is None else int(n.real())
            if keys is _W_KEYS:
                w = val
            else:
                h = val
        _, mn = node(("distortion_model", "model", "camera_model"))
        model_name = mn.string() if mn is not None else ""
        _, cn = node(("camera_name", "name"))
        cam_name = cn.string() if cn is not None else None
    finally:
        fs.release()
    model = "fisheye" if model_name.lower() in ("fisheye", "equidistant", "kannala_brandt") else "radtan"
    return {"K": K, "dist": D, "model": model, "width": w, "height": h, "name": cam_name}


def _read_plain_opencv_yaml(p: Path, doc: dict) -> dict:
    kk, K = _first(doc, _K_KEYS)
    if K is None:
        raise _missing(p, _K_KEYS)
    K = _matrix(p, kk, K, (3, 3))
    dk, D = _first(doc, _D_KEYS)
    if D is None:
        raise _missing(p, _D_KEYS)
    D = _matrix(p, dk, D).reshape(-1)
    model_name = str(doc.get("distortion_model", "") or "")
    model = "fisheye" if model_name.lower() in ("fisheye", "equidistant") else "radtan"
    return {
        "K": K,
        "dist": D,
        "model": model,
        "width": _int_or_none(p, doc, _W_KEYS),
        "height": _int_or_none(p, doc, _H_KEYS),
        "name": doc.get("camera_name"),
    }


def _int_or_none(p: Path, doc: dict, keys) -> int | None:
    k, v = _first(doc, keys)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v:
        raise CalibrationError(p, f"expected an integer, got {v!r}", k)
    return int(v)


def _read_ros(p: Path, doc: dict) -> dict:
    if "camera_matrix" not in doc:
        raise CalibrationError(p, "missing key", "camera_matrix")
    K = _matrix(p, "camera_matrix", doc["camera_matrix"], (3, 3))
    model_name = doc.get("distortion_model")
    if model_name is None:
        raise CalibrationError(p, "missing key", "distortion_model")
    model = _ROS_MODELS.get(str(model_name))
    if model is None:
        raise CalibrationError(
            p, f"unsupported distortion model {model_name!r} (supported: {', '.join(_ROS_MODELS)})", "distortion_model"
        )
    if "distortion_coefficients" not in doc:
        raise CalibrationError(p, "missing key", "distortion_coefficients")
    D = _matrix(p, "distortion_coefficients", doc["distortion_coefficients"]).reshape(-1)
    if model_name == "plumb_bob" and D.size not in (4, 5):
        raise CalibrationError(p, f"plumb_bob takes 5 coefficients, got {D.size}", "distortion_coefficients")
    if model_name == "rational_polynomial" and D.size != 8:
        raise CalibrationError(p, f"rational_polynomial takes 8 coefficients, got {D.size}", "distortion_coefficients")
    # ROS writes 0 x 0 where the size is unknown
    w = _int_or_none(p, doc, ("image_width",)) or None
    h = _int_or_none(p, doc, ("image_height",)) or None
    return {"K": K, "dist": D, "model": model, "width": w, "height": h, "name": doc.get("camera_name")}


def _read_kalibr(p: Path, doc: dict, camera: str | None) -> dict:
    cams = [k for k, v in doc.items() if re.fullmatch(r"cam\d+", str(k)) and isinstance(v, dict)]
    if camera is None:
        camera = "cam0" if "cam0" in cams else (cams[0] if len(cams) == 1 else None)
        if camera is None:
            raise CalibrationError(p, f"several cameras ({', '.join(cams)}); say which one")
    if camera not in doc or not isinstance(doc[camera], dict):
        raise CalibrationError(p, f"no camera {camera!r} (cameras here: {', '.join(cams)})")
    c = doc[camera]
    where = lambda key: f"{camera}.{key}"  # noqa: E731
    cm = c.get("camera_model", "pinhole")
    if cm != "pinhole":
        raise CalibrationError(p, f"camera model {cm!r} is not supported (only pinhole)", where("camera_model"))
    if "intrinsics" not in c:
        raise CalibrationError(p, "missing key", where("intrinsics"))
    intr = _matrix(p, where("intrinsics"), c["intrinsics"]).reshape(-1)
    if intr.size != 4:
        raise CalibrationError(p, f"expected [fu, fv, cu, cv], got {intr.size} values", where("intrinsics"))
    fu, fv, cu, cv_ = intr
    dm = str(c.get("distortion_model", "none"))
    model = _KALIBR_MODELS.get(dm)
    if model is None:
        raise CalibrationError(
            p, f"unsupported distortion model {dm!r} (supported: radtan, equidistant, none)", where("distortion_model")
        )
    D = np.zeros(4)
    if dm != "none":
        if "distortion_coeffs" not in c:
            raise CalibrationError(p, "missing key", where("distortion_coeffs"))
        D = _matrix(p, where("distortion_coeffs"), c["distortion_coeffs"]).reshape(-1)
        if D.size != 4:
            raise CalibrationError(p, f"expected 4 coefficients, got {D.size}", where("distortion_coeffs"))
    w = h = None
    if "resolution" in c:
        res = c["resolution"]
        if not (isinstance(res, (list, tuple)) and len(res) == 2 and all(isinstance(x, int) for x in res)):
            raise CalibrationError(p, f"expected [width, height], got {res!r}", where("resolution"))
        w, h = res
    K = np.array([[fu, 0, cu], [0, fv, cv_], [0, 0, 1.0]])
    return {"K": K, "dist": D, "model": model, "width": w, "height": h, "name": camera}


# ---------------------------------------------------------------- writers
def save_camera(cam: Camera, path: str | os.PathLike, fmt: str = "opencv") -> Path:
    """Write ``cam`` to ``path`` in ``fmt`` (``opencv``, ``ros``, ``kalibr``), atomically.

    The file reads back with :func:`load_camera` to the same camera.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown calibration format {fmt!r}; expected one of {FORMATS}")
    p = Path(path)
    if fmt == "opencv":
        text = _opencv_text(cam)
    elif fmt == "ros":
        text = _ros_text(cam)
    else:
        text = _kalibr_text(cam)
    return atomic_write_text(p, text)


def _fmt(x: float) -> str:
    return repr(float(x))


def _opencv_text(cam: Camera) -> str:
    def mat(name, a):
        a = np.atleast_2d(a)
        vals = ", ".join(_fmt(v) for v in a.ravel())
        return f"{name}: !!opencv-matrix\n   rows: {a.shape[0]}\n   cols: {a.shape[1]}\n   dt: d\n   data: [ {vals} ]\n"

    lines = ["%YAML:1.0", "---"]
    if cam.width is not None:
        lines.append(f"image_width: {cam.width}")
    if cam.height is not None:
        lines.append(f"image_height: {cam.height}")
    if cam.name:
        lines.append(f'camera_name: "{cam.name}"')
    lines.append(f'distortion_model: "{"fisheye" if cam.model == "fisheye" else "radtan"}"')
    dist = cam.dist if cam.dist.size else np.zeros(5)
    body = "\n".join(lines) + "\n" + mat("camera_matrix", cam.K) + mat("distortion_coefficients", dist.reshape(-1, 1))
    return body


def _ros_text(cam: Camera) -> str:
    if cam.model == "fisheye":
        dm, D = "equidistant", cam.dist
    elif cam.dist.size == 8:
        dm, D = "rational_polynomial", cam.dist
    elif cam.dist.size in (0, 4, 5):
        dm, D = "plumb_bob", np.pad(cam.dist, (0, 5 - cam.dist.size))
    else:
        raise ValueError(f"ROS camera_info has no model for {cam.dist.size} radtan coefficients")
    P = np.hstack([cam.K, np.zeros((3, 1))])
    doc = {
        "image_width": cam.width or 0,
        "image_height": cam.height or 0,
        "camera_name": cam.name or "camera",
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in cam.K.ravel()]},
        "distortion_model": dm,
        "distortion_coefficients": {"rows": 1, "cols": int(D.size), "data": [float(v) for v in D]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).ravel()]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P.ravel()]},
    }
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def _kalibr_text(cam: Camera) -> str:
    if cam.model == "fisheye":
        dm, D = "equidistant", cam.dist
    else:
        if cam.dist.size > 4 and np.any(cam.dist[4:] != 0):
            raise ValueError("Kalibr's radtan model has 4 coefficients; this camera uses more")
        dm, D = "radtan", np.pad(cam.dist, (0, max(0, 4 - cam.dist.size)))[:4]
    if cam.K[0, 1] != 0:
        raise ValueError("Kalibr's pinhole model has no skew")
    doc = {
        "cam0": {
            "camera_model": "pinhole",
            "intrinsics": [cam.fx, cam.fy, cam.cx, cam.cy],
            "distortion_model": dm,
            "distortion_coeffs": [float(v) for v in D],
        }
    }
    if cam.size is not None:
        doc["cam0"]["resolution"] = [cam.width, cam.height]
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
