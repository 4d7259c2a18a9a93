"""OptiTrack Motive CSV exports.

Layout of a Motive export (format versions 1.2x), one header block then data::

    Format Version,1.23,Take Name,...,Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global
    <blank>
    ,Type,Rigid Body,Rigid Body,...,Rigid Body Marker,...,Marker,...
    ,Name,RigB,RigB,...
    ,ID,1,1,...
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,...
    0,0.000000,...

Format 1.21 leaves the labels of the header rows empty (``,,Rigid Body``)
and names the time column ``Time``; 1.24 adds a ``TimeCode`` column after
the time; 1.25 adds a ``,Parent`` row. Cells are blank where a body was not
tracked. The writer here produces 1.21 and 1.23 layouts (the simulator's
mocap files).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.io.poses import atomic_write_text

__all__ = ["MotiveBody", "write_motive_csv", "LENGTH_UNITS"]

LENGTH_UNITS = {"Meters": 1.0, "Centimeters": 100.0, "Millimeters": 1000.0}


@dataclass
class MotiveBody:
    """One rigid body's track in the mocap world frame.

    Attributes:
        name: the asset name (``Name`` header row).
        position: ``(N, 3)`` metres; NaN rows are written blank (untracked).
        quat_xyzw: ``(N, 4)`` orientation of the body in the world, any sign.
        markers: optional ``(N, M, 3)`` positions of the body's markers (metres).
        mean_error: optional ``(N,)`` mean marker error (metres).
        id: the ``ID`` header cell (Motive writes a number or a GUID).
    """

    name: str
    position: np.ndarray
    quat_xyzw: np.ndarray
    markers: np.ndarray | None = None
    mean_error: np.ndarray | None = None
    id: str = ""
    extra: dict = field(default_factory=dict)


def _num(x: float, scale: float = 1.0) -> str:
    if x is None or not math.isfinite(x):
        return ""
    return f"{x * scale:.6f}"


def write_motive_csv(path: str | Path, times: np.ndarray, bodies: list[MotiveBody], *,
                     version: str = "1.23", frame_rate: float = 120.0, length_units: str = "Meters",
                     take_name: str = "markercl simulation", start_time: str = "2026-01-01 10.00.00.000 AM",
                     start_frame: int = 0, crlf: bool = False) -> Path:
    """Write a Motive-style CSV export of rigid bodies (atomically).

    Args:
        times: ``(N,)`` seconds from the start of the take.
        bodies: rigid bodies; a body's row is blank where its position is NaN.
        version: ``"1.21"`` (unlabelled header rows, ``Time``) or ``"1.23"``
            (labelled ``Type``/``Name``/``ID`` rows, ``Time (Seconds)``).
        length_units: ``Meters``, ``Centimeters`` or ``Millimeters``.
        crlf: Windows line endings, as Motive on Windows writes them.
    """
    if version not in ("1.21", "1.23"):
        raise ValueError("version must be '1.21' or '1.23'")
    if length_units not in LENGTH_UNITS:
        raise ValueError(f"length_units must be one of {list(LENGTH_UNITS)}")
    scale = LENGTH_UNITS[length_units]
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    n = times.size
    labelled = version != "1.21"
    err_name = "Mean Marker Error" if labelled else "Error Per Marker"

    meta = ["Format Version", version, "Take Name", take_name]
    if labelled:
        meta += ["Take Notes", ""]
    meta += ["Capture Frame Rate", f"{frame_rate:.6f}", "Export Frame Rate", f"{frame_rate:.6f}",
             "Capture Start Time", start_time]
    if labelled:
        meta += ["Capture Start Frame", str(start_frame)]
    meta += ["Total Frames in Take", str(n), "Total Exported Frames", str(n), "Rotation Type", "Quaternion",
             "Length Units", length_units, "Coordinate Space", "Global"]

    types, names, ids, kinds, axes = [], [], [], [], []
    for b in bodies:
        types += ["Rigid Body"] * 8
        names += [b.name] * 8
        ids += [b.id] * 8
        kinds += ["Rotation"] * 4 + ["Position"] * 3 + [err_name]
        axes += ["X", "Y", "Z", "W", "X", "Y", "Z", ""]
    for b in bodies:
        if b.markers is None:
            continue
        for m in range(b.markers.shape[1]):
            types += ["Rigid Body Marker"] * 4
            names += [f"{b.name}:Marker{m + 1}"] * 4
            ids += [b.id] * 4
            kinds += ["Position"] * 3 + ["Marker Quality"]
            axes += ["X", "Y", "Z", ""]
    lead = ["", "Type"] if labelled else ["", ""]
    rows = [
        ",".join(meta),
        "",
        ",".join(lead + types),
        ",".join((["", "Name"] if labelled else ["", ""]) + names),
        ",".join((["", "ID"] if labelled else ["", ""]) + ids),
        ",".join(["", ""] + kinds),
        ",".join(["Frame", "Time (Seconds)" if labelled else "Time"] + axes),
    ]
    buf = io.StringIO()
    eol = "\r\n" if crlf else "\n"
    buf.write(eol.join(rows) + eol)
    for k in range(n):
        cells = [str(start_frame + k), f"{times[k]:.6f}"]
        for b in bodies:
            p = b.position[k]
            if not np.all(np.isfinite(p)):
                cells += [""] * 8
                continue
            q = b.quat_xyzw[k]
            err = b.mean_error[k] if b.mean_error is not None else 0.0
            cells += [_num(v) for v in q] + [_num(v, scale) for v in p] + [_num(err, scale)]
        for b in bodies:
            if b.markers is None:
                continue
            tracked = np.all(np.isfinite(b.position[k]))
            for m in range(b.markers.shape[1]):
                mp = b.markers[k, m]
                if not tracked or not np.all(np.isfinite(mp)):
                    cells += [""] * 4
                else:
                    cells += [_num(v, scale) for v in mp] + ["1.000000"]
        buf.write(",".join(cells) + eol)
    return atomic_write_text(path, buf.getvalue())
