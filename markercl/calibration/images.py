"""Finding and reading the calibration images a user names.

``IMAGES`` on the command line may mix files, folders (their image files,
sorted by name, not recursive) and glob patterns (``"calib/*.png"``, for
shells that do not expand them). Problems are collected, not raised: a
missing file or an undecodable image is listed with its reason and the
calibration goes on with the rest.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

__all__ = ["IMAGE_EXTENSIONS", "collect_images", "read_gray"]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pbm", ".webp", ".jp2")


def collect_images(args: Iterable[str | os.PathLike]) -> tuple[list[Path], list[tuple[str, str]]]:
    """Expand files, folders and glob patterns into image paths.

    Returns:
        ``(paths, problems)``: the paths in the order given (folders and
        patterns sorted by name, duplicates dropped), and ``(argument,
        reason)`` for arguments that name nothing usable.
    """
    paths: list[Path] = []
    problems: list[tuple[str, str]] = []
    seen: set[Path] = set()

    def add(p: Path):
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            paths.append(p)

    for arg in args:
        p = Path(arg)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS)
            if not found:
                problems.append((str(p), f"folder has no image files ({', '.join(IMAGE_EXTENSIONS)})"))
            for q in found:
                add(q)
        elif p.exists():
            add(p)
        elif glob.has_magic(str(arg)):
            found = sorted(Path(q) for q in glob.glob(str(arg)) if Path(q).is_file())
            if not found:
                problems.append((str(arg), "pattern matches no files"))
            for q in found:
                add(q)
        else:
            problems.append((str(p), "no such file or folder"))
    return paths, problems


def read_gray(path: str | os.PathLike) -> tuple[np.ndarray | None, str]:
    """An 8-bit grey image ``(H, W)`` from a file, or ``(None, reason)``.

    Colour images are converted to grey; 16-bit images are scaled to their
    maximum. Decoding goes through ``cv2.imdecode`` on the file's bytes, so
    paths with any characters work on every platform.
    """
    import cv2

    p = Path(path)
    try:
        data = np.fromfile(p, dtype=np.uint8)
    except OSError as exc:
        return None, f"cannot read: {exc.strerror or exc}"
    if data.size == 0:
        return None, "empty file"
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        return None, "not an image OpenCV can decode"
    if img.ndim == 3:
        code = {3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}.get(img.shape[2])
        if code is None:
            return None, f"unsupported number of channels ({img.shape[2]})"
        img = cv2.cvtColor(img, code)
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img), ""
    if img.dtype in (np.uint16, np.int16, np.float32, np.float64):
        a = img.astype(np.float64)
        finite = np.isfinite(a)
        top = float(a[finite].max()) if np.any(finite) else 0.0
        if top <= 0:
            return None, "image is black (no positive pixel values)"
        a = np.where(finite, a, 0.0)
        return np.clip(np.rint(a * (255.0 / top)), 0, 255).astype(np.uint8), ""
    return None, f"unsupported pixel type {img.dtype}"
