"""Labelled LED centroids CSV: the output of ``markercl detect``, an input of ``markercl solve``.

Format (exactly; more columns after these are allowed)::

    frame,camera,marker,u,v[,more columns]

One row per detected LED. ``frame`` is the file stem, ``camera`` is ``A`` or
``B`` (the camera that took the image), ``marker`` is ``L`` or ``R`` (the
*other* rig's LED that was seen), ``u,v`` are raw (distorted) pixel
coordinates with OpenCV's origin at the centre of the top-left pixel
(``docs/conventions.md``).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.errors import InputFileError

__all__ = ["CENTROID_COLUMNS", "CentroidTable", "read_centroids", "centroid_rows"]

CENTROID_COLUMNS = ("frame", "camera", "marker", "u", "v")
_CAMERAS = ("A", "B")
_MARKERS = ("L", "R")


@dataclass
class CentroidTable:
    """Centroids by frame: ``uv[frame]`` is a ``(2, 2, 2)`` array indexed
    ``[camera A/B, marker L/R, u/v]`` with NaN where an LED was not given.

    ``extra[frame][(camera, marker)]`` holds the additional columns as text.
    ``order`` keeps the frames in the order of first appearance.
    """

    uv: dict[str, np.ndarray]
    order: list[str]
    extra: dict[str, dict[tuple[str, str], dict[str, str]]] = field(default_factory=dict)
    extra_columns: list[str] = field(default_factory=list)
    source: str | None = None

    def __len__(self) -> int:
        return len(self.order)

    def frame_uv(self, frame: str) -> np.ndarray:
        """``(2, 2, 2)`` pixels of one frame (NaN-filled if the frame is absent)."""
        return self.uv.get(frame, np.full((2, 2, 2), np.nan))

    def frame_sigma(self, frame: str) -> np.ndarray:
        """``(2, 2)`` centroid standard deviations (px) ``[camera A/B, marker L/R]`` from a
        ``sigma_px`` column (``markercl detect`` writes one); NaN where not given or not positive."""
        out = np.full((2, 2), np.nan)
        for (cam, mk), cols in self.extra.get(frame, {}).items():
            try:
                s = float(cols.get("sigma_px", "nan"))
            except ValueError:
                continue
            if math.isfinite(s) and s > 0:
                out[_CAMERAS.index(cam), _MARKERS.index(mk)] = s
        return out


def read_centroids(path: str | os.PathLike) -> CentroidTable:
    """Read a centroids CSV.

    Args:
        path: the file (``markercl detect`` output, or any CSV with its first five columns).

    Returns:
        The centroids by frame.

    Raises:
        InputFileError: missing file, a header that does not begin with
            ``frame,camera,marker,u,v``, an unknown camera or marker, a cell
            that is not a number, the same LED given twice for a frame. A blank,
            ``nan`` or infinite ``u``/``v`` means the LED was not found: the frame is
            kept (it gets a status when solved). The
            message names the file and the line.
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(p, "centroids file not found")
    uv: dict[str, np.ndarray] = {}
    order: list[str] = []
    extra: dict[str, dict] = {}
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                raise InputFileError(p, "empty file; expected the header " + ",".join(CENTROID_COLUMNS))
            header = [h.strip() for h in header]
            if tuple(header[:5]) != CENTROID_COLUMNS:
                raise InputFileError(
                    p, f"expected the header to begin with {','.join(CENTROID_COLUMNS)}, got {','.join(header)}"
                )
            more = header[5:]
            for lineno, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) < 5:
                    raise InputFileError(p, f"line {lineno}: expected at least 5 cells, got {len(row)}")
                frame, cam, mk = row[0].strip(), row[1].strip(), row[2].strip()
                if cam not in _CAMERAS:
                    raise InputFileError(p, f"line {lineno}: camera must be A or B, got {cam!r}")
                if mk not in _MARKERS:
                    raise InputFileError(p, f"line {lineno}: marker must be L or R, got {mk!r}")
                try:
                    # blank, nan or inf: the LED was not found (the frame gets its status, the run goes on)
                    u, v = (float(c) if c.strip() else math.nan for c in (row[3], row[4]))
                except ValueError:
                    raise InputFileError(p, f"line {lineno}: u,v must be numbers, got {row[3]!r},{row[4]!r}") from None
                if frame not in uv:
                    uv[frame] = np.full((2, 2, 2), np.nan)
                    order.append(frame)
                if not (math.isfinite(u) and math.isfinite(v)):
                    continue
                ci, mi = _CAMERAS.index(cam), _MARKERS.index(mk)
                if not np.isnan(uv[frame][ci, mi, 0]):
                    raise InputFileError(p, f"line {lineno}: frame {frame!r} camera {cam} marker {mk} given twice")
                uv[frame][ci, mi] = (u, v)
                if more:
                    extra.setdefault(frame, {})[(cam, mk)] = dict(zip(more, row[5:]))
    except OSError as exc:
        raise InputFileError(p, f"cannot read: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(p, f"not a text file: {exc}") from None
    return CentroidTable(uv=uv, order=order, extra=extra, extra_columns=more, source=str(p))


def centroid_rows(frame: str, uv: np.ndarray, extra: dict | None = None) -> list[list[str]]:
    """CSV rows of one frame, one per LED found.

    Args:
        frame: the frame name.
        uv: ``(2, 2, 2)`` ``[camera A/B, marker L/R, u/v]`` pixels, NaN where absent.
        extra: ``(camera, marker)`` to a list of further cells, or None.

    Returns:
        The rows (``frame, camera, marker, u, v`` and the extra cells).
    """
    rows = []
    for ci, cam in enumerate(_CAMERAS):
        for mi, mk in enumerate(_MARKERS):
            u, v = uv[ci, mi]
            if not (np.isfinite(u) and np.isfinite(v)):
                continue
            row = [frame, cam, mk, f"{u:.4f}", f"{v:.4f}"]
            if extra is not None:
                row += list(extra.get((cam, mk), []))
            rows.append(row)
    return rows
