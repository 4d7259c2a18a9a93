"""Camera calibration files: read the formats of the tools users have, detected from the content, and write them.

Formats (see ``docs/datasets.md``):

OpenCV FileStorage (YAML or XML)
    as written by ``cv::FileStorage``, the OpenCV calibration samples and
    tutorial (``%YAML:1.0``, ``!!opencv-matrix`` nodes, or ``<opencv_storage>``
    XML). Keys, in any capitalisation: ``camera_matrix`` / ``cameraMatrix`` /
    ``K`` / ``intrinsic_matrix`` and ``distortion_coefficients`` / ``distCoeffs``
    / ``dist_coeffs`` / ``D`` (1xN or Nx1), optional ``image_width`` /
    ``image_height`` (the tutorial's ``image_Width``) or ``image_size: [w, h]``,
    and optional ``distortion_model`` (``fisheye`` or ``equidistant`` for the
    fisheye model; default radtan). The same keys in plain YAML are read too.
ROS camera_info YAML
    ``camera_matrix: {rows, cols, data}``, ``distortion_model``
    (``plumb_bob``, ``rational_polynomial``, ``equidistant``),
    ``distortion_coefficients``, ``image_width``, ``image_height``.
Kalibr camchain YAML
    ``cam0: {camera_model: pinhole, intrinsics: [fu, fv, cu, cv],
    distortion_model: radtan|equidistant|none, distortion_coeffs: [...],
    resolution: [w, h]}``; ``cam1``, ... (with or without the ``%YAML:1.0``
    line open_vins puts in front). The camera is picked by name (default:
    ``cam0``, or the only one).
OpenCV stereo calibration
    ``M1, D1, M2, D2`` (``K1, D1, K2, D2`` or ``cameraMatrix1, distCoeffs1,
    ...`` too) and usually ``R, T, E, F``, as OpenCV's ``stereo_calib`` sample
    and most ``cv2.stereoCalibrate`` scripts write them: two cameras, ``1`` (also
    ``left``) and ``2`` (``right``); default ``1``. Such files rarely give the
    image size: a dataset then takes it from its images.

:func:`read_calibration` lists every camera of a file (:class:`CalibrationFile`);
:func:`load_camera` returns one. Every problem is a
:class:`~markercl.errors.CalibrationError` naming the file and the key.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from markercl.camera import Camera
from markercl.errors import CalibrationError
from markercl.io.files import atomic_write_text, read_user_text

__all__ = [
    "load_camera",
    "read_calibration",
    "save_camera",
    "detect_format",
    "describe_calibration",
    "CalibrationFile",
    "CameraEntry",
    "FORMATS",
    "READ_FORMATS",
]

#: The formats :func:`save_camera` writes.
FORMATS = ("opencv", "ros", "kalibr")
#: The formats :func:`read_calibration` recognises.
READ_FORMATS = ("opencv", "ros", "kalibr", "stereo")
FORMAT_NAMES = {
    "opencv": "OpenCV FileStorage",
    "ros": "ROS camera_info",
    "kalibr": "Kalibr camchain",
    "stereo": "OpenCV stereo calibration",
}

_K_KEYS = ("camera_matrix", "cameraMatrix", "K", "intrinsic_matrix")
_D_KEYS = ("distortion_coefficients", "distCoeffs", "dist_coeffs", "D", "distortion")
_W_KEYS = ("image_width", "imageWidth", "width")
_H_KEYS = ("image_height", "imageHeight", "height")
_SIZE_KEYS = ("image_size", "imageSize", "resolution", "cameraResolution")
_STEREO_KEYS = (
    ("M1", "D1", "M2", "D2"),
    ("K1", "D1", "K2", "D2"),
    ("cameraMatrix1", "distCoeffs1", "cameraMatrix2", "distCoeffs2"),
)
_STEREO_ALIASES = {"1": ("left",), "2": ("right",)}

_ROS_MODELS = {
    "plumb_bob": "radtan",
    "rational_polynomial": "radtan",
    "radtan": "radtan",
    "equidistant": "fisheye",
    "fisheye": "fisheye",
}
_KALIBR_MODELS = {"radtan": "radtan", "equidistant": "fisheye", "none": "radtan"}
_FISHEYE_NAMES = ("fisheye", "equidistant", "kannala_brandt")


@dataclass(frozen=True)
class _Invalid:
    """A FileStorage matrix OpenCV could not build: an error if (and only if) a reader needs it."""

    problem: str


@dataclass(frozen=True)
class CameraEntry:
    """One camera of a calibration file.

    Attributes:
        name: its name in the file (``cam0``, ``1``; a single-camera file's
            ``camera_name`` or ``""``).
        camera: the camera, or None when it cannot be used.
        error: why it cannot be used (a :class:`~markercl.errors.CalibrationError`
            naming the file and the key), or None.
        aliases: other names ``camera_name`` accepts for it (``left``).
    """

    name: str
    camera: Camera | None
    error: CalibrationError | None = None
    aliases: tuple[str, ...] = ()


@dataclass(frozen=True)
class CalibrationFile:
    """Every camera a calibration file holds.

    Attributes:
        path: the file.
        format: one of :data:`READ_FORMATS`.
        entries: the cameras, in the file's order.
        default: the camera taken when none is named (None: one must be named).
        notes: what a user should know (e.g. no image size in the file).
    """

    path: Path
    format: str
    entries: tuple[CameraEntry, ...]
    default: str | None
    notes: tuple[str, ...] = ()

    @property
    def is_multi(self) -> bool:
        """True for files that hold or may hold several cameras (Kalibr, stereo)."""
        return self.format in ("kalibr", "stereo")

    def names(self) -> list[str]:
        """The camera names, in the file's order."""
        return [e.name for e in self.entries]

    def entry(self, camera: str | int | None = None) -> CameraEntry:
        """The entry ``camera`` names (a name, an alias, a Kalibr index), or the default.

        Args:
            camera: ``cam1``, ``1``, ``left``...; None for the default.

        Returns:
            The entry (its camera may be None: see :meth:`camera`).

        Raises:
            CalibrationError: no such camera, or several and none named (the
                message lists the cameras).
        """
        listed = ", ".join(self.names())
        if camera is None:
            if self.default is None:
                raise CalibrationError(self.path, f"several cameras ({listed}); say which one (camera_name)")
            camera = self.default
        want = str(camera).strip()
        for e in self.entries:
            if want == e.name or want.lower() in (a.lower() for a in e.aliases):
                return e
        if self.format == "kalibr" and want.isdigit():
            return self.entry(f"cam{int(want)}")
        if not self.is_multi:
            own = self.entries[0].name
            raise CalibrationError(
                self.path,
                f"no camera {want!r}: this {FORMAT_NAMES[self.format]} file holds one camera"
                + (f" (named {own!r})" if own else "")
                + "; leave camera_name out",
            )
        raise CalibrationError(self.path, f"no camera {want!r} (cameras here: {listed})")

    def camera(self, camera: str | int | None = None, name: str | None = None) -> Camera:
        """The :class:`~markercl.camera.Camera` ``camera`` names (see :meth:`entry`), labelled ``name``.

        Args:
            camera: which camera; None for the default.
            name: the label of the returned camera (default: its name in the file, or the file's stem).

        Returns:
            The camera.

        Raises:
            CalibrationError: no such camera, or that camera cannot be used.
        """
        e = self.entry(camera)
        if e.camera is None:
            raise e.error if e.error is not None else CalibrationError(self.path, f"camera {e.name!r} unusable")
        label = name or e.camera.name or self.path.stem
        return e.camera.with_name(label)


def read_calibration(path: str | os.PathLike) -> CalibrationFile:
    """Read every camera of a calibration file, detecting the format from its content.

    Args:
        path: the calibration file.

    Returns:
        A :class:`CalibrationFile`. Cameras of a multi-camera file that cannot
        be used are listed with their error rather than failing the file.

    Raises:
        CalibrationError: a missing or unreadable file, an unknown format, or
            (single-camera files) a missing key, wrong shape or unsupported
            model. The message names the file and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(p, "calibration file not found" if not p.exists() else "not a file")
    text = read_user_text(p, CalibrationError)
    doc, filestorage = _document(p, text)
    fmt = _format_of(p, doc, filestorage)
    if fmt == "kalibr":
        return _kalibr_file(p, doc)
    if fmt == "stereo":
        return _stereo_file(p, doc)
    params = _read_ros(p, doc) if fmt == "ros" else _read_mono(p, doc)
    cam_name = params.pop("name", None)
    cam = _camera(p, params, str(cam_name) if cam_name else "")
    notes = () if cam.size is not None else (_NO_SIZE_NOTE,)
    return CalibrationFile(p, fmt, (CameraEntry(cam.name, cam),), cam.name, notes)


_NO_SIZE_NOTE = "the file gives no image size: a dataset takes it from its images"


def load_camera(path: str | os.PathLike, camera: str | int | None = None, name: str | None = None) -> Camera:
    """Load one camera of a calibration file, detecting the format from the file's content.

    Args:
        path: the calibration file.
        camera: for multi-camera files, which camera (``cam0``, ``cam1``, ...
            for Kalibr; ``1``/``left``, ``2``/``right`` for stereo files);
            None for the default (:attr:`CalibrationFile.default`).
        name: label for the returned camera (default: the file's own name or stem).

    Returns:
        The camera; ``width`` and ``height`` are None where the file does not give them.

    Raises:
        CalibrationError: missing or unreadable file, unknown format, missing
            key, wrong shape, unsupported model, no such camera. The message
            names the file and the key.
    """
    return read_calibration(path).camera(camera, name=name)


def detect_format(text: str) -> str:
    """The format of a calibration file's text: one of :data:`READ_FORMATS`.

    Args:
        text: the file's content.

    Returns:
        ``"opencv"``, ``"ros"``, ``"kalibr"`` or ``"stereo"``.

    Raises:
        ValueError: not a calibration file (the message says why).
    """
    try:
        doc, filestorage = _document(None, text)
        return _format_of(None, doc, filestorage)
    except CalibrationError as exc:
        raise ValueError(exc.problem) from None


# ---------------------------------------------------------------- documents
def _document(p: Path | None, text: str) -> tuple[dict, bool]:
    """The file as a mapping, and whether OpenCV's FileStorage parsed it.

    OpenCV's own files (XML, ``%YAML:1.0``, ``!!opencv-matrix`` nodes) go to
    FileStorage, which PyYAML cannot read; if FileStorage refuses a file whose
    only OpenCV trait is the ``%YAML`` line (Kalibr files from open_vins), PyYAML
    reads it without that line.
    """
    head = text.lstrip()
    opencv_only = head.startswith("<?xml") or "!!opencv-matrix" in text or "type_id=" in text
    if opencv_only or head.startswith("%YAML"):
        try:
            return _filestorage_document(p, text), True
        except CalibrationError as fs_error:
            if opencv_only:
                raise
            try:
                doc = yaml.safe_load(re.sub(r"^\s*%YAML[^\n]*\n", "", text, count=1))
            except yaml.YAMLError:
                raise fs_error from None
            if not isinstance(doc, dict):
                raise fs_error from None
            return doc, False
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CalibrationError(p, f"not valid YAML ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(doc, dict):
        raise CalibrationError(p, "not a calibration file: the top level is not a mapping")
    return doc, False


def _filestorage_document(p: Path | None, text: str) -> dict:
    import cv2  # OpenCV reads its own FileStorage format

    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:  # cv2 wraps its parse errors in SystemError in places
        detail = str(exc.__cause__ or exc).strip().splitlines()
        raise CalibrationError(
            p, "OpenCV cannot parse this FileStorage file" + (f": {detail[-1]}" if detail else "")
        ) from None
    if not fs.isOpened():
        raise CalibrationError(p, "OpenCV cannot open this FileStorage file")
    try:
        doc = _node(fs.root())
    finally:
        fs.release()
    if not isinstance(doc, dict):
        raise CalibrationError(p, "not a calibration file: the top level is not a mapping")
    return doc


def _node(n) -> Any:
    """A FileNode as Python: maps, lists, numbers, text; ``!!opencv-matrix`` nodes as arrays."""
    import cv2

    if n.isMap():
        keys = list(n.keys())
        if {"rows", "cols", "dt", "data"} <= set(keys):
            try:
                m = n.mat()
            except (cv2.error, SystemError):  # e.g. rows x cols that do not match the data
                return _Invalid("not a valid matrix: do rows and cols match the number of data values?")
            if m is not None:
                return np.asarray(m, dtype=np.float64)
        return {k: _node(n.getNode(k)) for k in keys}
    if n.isSeq():
        return [_node(n.at(i)) for i in range(n.size())]
    if n.isInt():
        return int(n.real())
    if n.isReal():
        return float(n.real())
    if n.isString():
        return n.string()
    return None


def _key(doc: dict, keys: tuple[str, ...]) -> str | None:
    """The first of ``keys`` in ``doc``, in any capitalisation (OpenCV's tutorial writes ``image_Width``)."""
    lower = {str(k).lower(): k for k in doc}
    for k in keys:
        if k.lower() in lower and doc[lower[k.lower()]] is not None:
            return lower[k.lower()]
    return None


def _format_of(p: Path | None, doc: dict, filestorage: bool) -> str:
    if any(_is_kalibr_key(k) and isinstance(v, dict) for k, v in doc.items()):
        return "kalibr"
    if _stereo_keys(doc) is not None:
        return "stereo"
    if not filestorage and (isinstance(doc.get("camera_matrix"), dict) or "distortion_model" in doc):
        return "ros"
    if _key(doc, _K_KEYS) is not None or _key(doc, _D_KEYS) is not None:
        return "opencv"
    if filestorage:
        return "opencv"  # an OpenCV file without the camera keys: the reader names the missing key
    raise CalibrationError(
        p, "not a known calibration format (no camera_matrix, no cam0, no M1/M2 of a stereo calibration)"
    )


def _is_kalibr_key(k: Any) -> bool:
    return re.fullmatch(r"cam\d+", str(k)) is not None


def _stereo_keys(doc: dict) -> tuple[str, str, str, str] | None:
    for names in _STEREO_KEYS:
        found = [_key(doc, (k,)) for k in names]
        if found[0] is not None and found[2] is not None:
            return tuple(found)  # type: ignore[return-value]
    return None


# ---------------------------------------------------------------- readers
def _matrix(p: Path | None, key: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A matrix from an array, a ROS ``{rows, cols, data}`` mapping, a nested or flat list."""
    if isinstance(value, _Invalid):
        raise CalibrationError(p, value.problem, key)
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


def _missing(p: Path | None, keys: tuple[str, ...]) -> CalibrationError:
    also = ", ".join(repr(k) for k in keys[1:])
    return CalibrationError(p, f"missing key (also looked for {also}, in any capitalisation)", keys[0])


def _int_or_none(p: Path | None, doc: dict, keys: tuple[str, ...]) -> int | None:
    k = _key(doc, keys)
    if k is None:
        return None
    v = doc[k]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v:
        raise CalibrationError(p, f"expected an integer, got {v!r}", k)
    return int(v)


def _size(p: Path | None, doc: dict) -> tuple[int | None, int | None]:
    """``(width, height)`` from ``image_width``/``image_height`` or ``image_size: [w, h]``; None where absent."""
    w, h = _int_or_none(p, doc, _W_KEYS), _int_or_none(p, doc, _H_KEYS)
    if w is None and h is None:
        k = _key(doc, _SIZE_KEYS)
        if k is not None:
            v = doc[k]
            if isinstance(v, np.ndarray):
                v = v.reshape(-1).tolist()
            if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(float(x) == int(x) for x in v)):
                raise CalibrationError(p, f"expected [width, height], got {v!r}", k)
            w, h = (int(x) for x in v)
    # ROS (and some scripts) write 0 x 0 where the size is unknown
    return (w or None), (h or None)


def _model(doc: dict) -> str:
    k = _key(doc, ("distortion_model", "model", "camera_model"))
    name = str(doc[k]) if k is not None else ""
    return "fisheye" if name.lower() in _FISHEYE_NAMES else "radtan"


def _camera(p: Path, params: dict, name: str) -> Camera:
    try:
        return Camera(name=name, source=str(p), **params)
    except ValueError as exc:
        raise CalibrationError(p, str(exc)) from None


def _read_mono(p: Path | None, doc: dict) -> dict:
    """OpenCV key names (FileStorage or plain YAML): ``K``, distortion, size, model, name."""
    kk = _key(doc, _K_KEYS)
    if kk is None:
        raise _missing(p, _K_KEYS)
    K = _matrix(p, kk, doc[kk], (3, 3))
    dk = _key(doc, _D_KEYS)
    if dk is None:
        raise _missing(p, _D_KEYS)
    D = _matrix(p, dk, doc[dk]).reshape(-1)
    w, h = _size(p, doc)
    nk = _key(doc, ("camera_name", "name"))
    return {"K": K, "dist": D, "model": _model(doc), "width": w, "height": h, "name": doc[nk] if nk else None}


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
    w, h = _size(p, {k: doc[k] for k in ("image_width", "image_height") if k in doc})
    return {"K": K, "dist": D, "model": model, "width": w, "height": h, "name": doc.get("camera_name")}


def _kalibr_file(p: Path, doc: dict) -> CalibrationFile:
    names = [str(k) for k, v in doc.items() if _is_kalibr_key(k) and isinstance(v, dict)]
    entries = []
    for name in names:
        try:
            entries.append(CameraEntry(name, _camera(p, _read_kalibr_camera(p, doc[name], name), name)))
        except CalibrationError as exc:
            entries.append(CameraEntry(name, None, exc))
    default = "cam0" if "cam0" in names else (names[0] if len(names) == 1 else None)
    notes = [f"{e.name}: {_NO_SIZE_NOTE}" for e in entries if e.camera is not None and e.camera.size is None]
    return CalibrationFile(p, "kalibr", tuple(entries), default, tuple(notes))


def _read_kalibr_camera(p: Path, c: dict, camera: str) -> dict:
    def where(key: str) -> str:
        return f"{camera}.{key}"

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
    return {"K": K, "dist": D, "model": model, "width": w, "height": h}


def _stereo_file(p: Path, doc: dict) -> CalibrationFile:
    keys = _stereo_keys(doc)
    assert keys is not None
    w, h = _size(p, doc)
    model = _model(doc)
    entries = []
    for name, kk, dk in (("1", keys[0], keys[1]), ("2", keys[2], keys[3])):
        try:
            if dk is None:
                raise _missing(p, (f"D{name}", f"distCoeffs{name}"))
            K = _matrix(p, kk, doc[kk], (3, 3))
            D = _matrix(p, dk, doc[dk]).reshape(-1)
            cam = _camera(p, {"K": K, "dist": D, "model": model, "width": w, "height": h}, name)
            entries.append(CameraEntry(name, cam, None, _STEREO_ALIASES[name]))
        except CalibrationError as exc:
            entries.append(CameraEntry(name, None, exc, _STEREO_ALIASES[name]))
    notes = []
    rk, tk = _key(doc, ("R",)), _key(doc, ("T",))
    if rk is not None and tk is not None:
        notes.append(f"{rk}, {tk}: camera 2 relative to camera 1 (not used by markercl)")
    if w is None or h is None:
        notes.append(_NO_SIZE_NOTE)
    return CalibrationFile(p, "stereo", tuple(entries), "1", tuple(notes))


# ---------------------------------------------------------------- writers
def save_camera(cam: Camera, path: str | os.PathLike, fmt: str = "opencv") -> Path:
    """Write ``cam`` to ``path`` in ``fmt``, atomically; it reads back with :func:`load_camera` to the same camera.

    Args:
        cam: the camera.
        path: the file.
        fmt: ``opencv`` (FileStorage YAML), ``ros`` (camera_info) or ``kalibr`` (camchain).

    Returns:
        ``path``.

    Raises:
        ValueError: an unknown format, or a camera the format cannot hold (e.g. 8 radtan
            coefficients or skew in a Kalibr camchain).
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


def ros_distortion(cam: Camera) -> tuple[str, np.ndarray]:
    """``(distortion_model, D)`` of ``cam`` as ROS's camera_info writes them: ``equidistant`` for
    fisheye, ``rational_polynomial`` for 8 radtan coefficients, ``plumb_bob`` (5, zero-padded) for
    0, 4 or 5.

    Raises:
        ValueError: a radtan model with another number of coefficients (ROS has none for it).
    """
    if cam.model == "fisheye":
        return "equidistant", cam.dist
    if cam.dist.size == 8:
        return "rational_polynomial", cam.dist
    if cam.dist.size in (0, 4, 5):
        return "plumb_bob", np.pad(cam.dist, (0, 5 - cam.dist.size))
    raise ValueError(f"ROS camera_info has no model for {cam.dist.size} radtan coefficients")


def _ros_text(cam: Camera) -> str:
    dm, D = ros_distortion(cam)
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


# ---------------------------------------------------------------- description
def describe_calibration(cf: CalibrationFile) -> list[str]:
    """Lines for ``markercl info FILE``: the format, every camera (model, fx fy cx cy, distortion,
    image size) and which camera a dataset takes by default.

    Args:
        cf: a file read by :func:`read_calibration`.

    Returns:
        The lines, without trailing newlines.
    """
    n = len(cf.entries)
    lines = [f"calibration file: {cf.path}", f"format: {FORMAT_NAMES[cf.format]}, {n} camera{'s' if n != 1 else ''}"]
    for e in cf.entries:
        label = e.name or "(unnamed)"
        if e.camera is None:
            lines.append(f"  {label}: not usable: {e.error.problem if e.error else 'unknown problem'}")
            continue
        c = e.camera
        size = f"{c.width}x{c.height}" if c.size is not None else "image size not given"
        fov = f", diagonal field of view {np.degrees(c.diagonal_fov()):.1f} deg" if c.size is not None else ""
        alias = f" (also {', '.join(e.aliases)})" if e.aliases else ""
        lines.append(
            f"  {label}{alias}: {c.model}, fx {c.fx:.3f} fy {c.fy:.3f} cx {c.cx:.3f} cy {c.cy:.3f}, "
            f"distortion [{', '.join(f'{d:.6g}' for d in c.dist)}], {size}{fov}"
        )
    if cf.is_multi:
        if cf.default is not None:
            lines.append(
                f"a dataset takes camera {cf.default!r} unless its rigs.X.camera_name names another "
                f"({', '.join(repr(x) for x in cf.names())})"
            )
        else:
            lines.append(f"a dataset must name the camera with rigs.X.camera_name ({', '.join(cf.names())})")
    lines += [f"note: {x}" for x in cf.notes]
    return lines
