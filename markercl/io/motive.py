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
mocap files); the reader (:func:`read_motive_csv`) takes every 1.2x variant
listed in ``docs/evaluation.md`` and keys on the header rows' labels.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.errors import MocapFormatError
from markercl.io.files import atomic_open
from markercl.io.trajectory import BodyTrajectory, make_trajectory

__all__ = [
    "MotiveBody",
    "write_motive_csv",
    "write_motive_csv_chunks",
    "LENGTH_UNITS",
    "MotiveTake",
    "read_motive_csv",
    "read_motive_body",
    "METRES_PER_UNIT",
    "EULER_ORDERS",
]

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


def write_motive_csv(
    path: str | Path,
    times: np.ndarray,
    bodies: list[MotiveBody],
    *,
    version: str = "1.23",
    frame_rate: float = 120.0,
    length_units: str = "Meters",
    take_name: str = "markercl simulation",
    start_time: str = "2026-01-01 10.00.00.000 AM",
    start_frame: int = 0,
    crlf: bool = False,
) -> Path:
    """Write a Motive-style CSV export of rigid bodies (atomically).

    Args:
        times: ``(N,)`` seconds from the start of the take.
        bodies: rigid bodies; a body's row is blank where its position is NaN.
        version: ``"1.21"`` (unlabelled header rows, ``Time``) or ``"1.23"``
            (labelled ``Type``/``Name``/``ID`` rows, ``Time (Seconds)``).
        frame_rate: the ``Capture``/``Export Frame Rate`` stated in the header (Hz).
        length_units: ``Meters``, ``Centimeters`` or ``Millimeters``.
        take_name, start_time, start_frame: header fields.
        crlf: Windows line endings, as Motive on Windows writes them.

    Returns:
        ``path``.

    Raises:
        ValueError: an unknown version or unit.
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    return write_motive_csv_chunks(
        path,
        times.size,
        [(times, bodies)],
        version=version,
        frame_rate=frame_rate,
        length_units=length_units,
        take_name=take_name,
        start_time=start_time,
        start_frame=start_frame,
        crlf=crlf,
    )


def write_motive_csv_chunks(
    path: str | Path,
    n: int,
    chunks: Iterable[tuple[np.ndarray, list[MotiveBody]]],
    *,
    version: str = "1.23",
    frame_rate: float = 120.0,
    length_units: str = "Meters",
    take_name: str = "markercl simulation",
    start_time: str = "2026-01-01 10.00.00.000 AM",
    start_frame: int = 0,
    crlf: bool = False,
) -> Path:
    """:func:`write_motive_csv`, streamed: ``chunks`` yields ``(times, bodies)`` pieces of the take.

    Every chunk has the same bodies (names, ids, marker counts) in the same
    order; ``n`` is the total number of rows (the header states it). The file
    is written to a temporary name and renamed into place, so memory stays
    flat however long the take.

    Args:
        path: the file to write.
        n: the total number of rows.
        chunks: ``(times (k,), bodies)`` pieces; the options are those of :func:`write_motive_csv`.

    Returns:
        ``path``.

    Raises:
        ValueError: an unknown version or unit, or chunks that do not add up to ``n`` rows
            (the partial file is removed).
    """
    if version not in ("1.21", "1.23"):
        raise ValueError("version must be '1.21' or '1.23'")
    if length_units not in LENGTH_UNITS:
        raise ValueError(f"length_units must be one of {list(LENGTH_UNITS)}")
    scale = LENGTH_UNITS[length_units]
    eol = "\r\n" if crlf else "\n"
    p = Path(path)
    written = 0
    with atomic_open(p, "w") as f:
        header_done = False
        for times, bodies in chunks:
            times = np.asarray(times, dtype=np.float64).reshape(-1)
            if not header_done:
                f.write(
                    eol.join(
                        _motive_header(n, bodies, version, frame_rate, length_units, take_name, start_time, start_frame)
                    )
                    + eol
                )
                header_done = True
            buf = io.StringIO()
            _motive_rows(buf, times, bodies, start_frame + written, scale, eol)
            f.write(buf.getvalue())
            written += times.size
        if not header_done:
            f.write(
                eol.join(_motive_header(n, [], version, frame_rate, length_units, take_name, start_time, start_frame))
                + eol
            )
        if written != n:  # raised inside the block: the partial file is removed
            raise ValueError(f"write_motive_csv_chunks: the header says {n} rows but {written} were given")
    return p


def _motive_header(n, bodies, version, frame_rate, length_units, take_name, start_time, start_frame) -> list[str]:
    labelled = version != "1.21"
    err_name = "Mean Marker Error" if labelled else "Error Per Marker"
    meta = ["Format Version", version, "Take Name", take_name]
    if labelled:
        meta += ["Take Notes", ""]
    meta += [
        "Capture Frame Rate",
        f"{frame_rate:.6f}",
        "Export Frame Rate",
        f"{frame_rate:.6f}",
        "Capture Start Time",
        start_time,
    ]
    if labelled:
        meta += ["Capture Start Frame", str(start_frame)]
    meta += [
        "Total Frames in Take",
        str(n),
        "Total Exported Frames",
        str(n),
        "Rotation Type",
        "Quaternion",
        "Length Units",
        length_units,
        "Coordinate Space",
        "Global",
    ]

    types, names, ids, kinds, axes = [], [], [], [], []
    for b in bodies:
        types += ["Rigid Body"] * 8
        names += [b.name] * 8
        ids += [b.id] * 8
        kinds += ["Rotation"] * 4 + ["Position"] * 3 + [err_name]
        axes += ["X", "Y", "Z", "W", "X", "Y", "Z", ""]
    # as in real exports: the rigid body's markers ("Rigid Body Marker", named
    # <body>_<k>, with a quality column), then the markers themselves
    # ("Marker", named <body>:Marker<k>)
    for b in bodies:
        if b.markers is None:
            continue
        for m in range(b.markers.shape[1]):
            types += ["Rigid Body Marker"] * 4
            names += [f"{b.name}_{m + 1}"] * 4
            ids += [b.id] * 4
            kinds += ["Position"] * 3 + ["Marker Quality"]
            axes += ["X", "Y", "Z", ""]
    for b in bodies:
        if b.markers is None:
            continue
        for m in range(b.markers.shape[1]):
            types += ["Marker"] * 3
            names += [f"{b.name}:Marker{m + 1}"] * 3
            ids += [b.id] * 3
            kinds += ["Position"] * 3
            axes += ["X", "Y", "Z"]
    lead = ["", "Type"] if labelled else ["", ""]
    return [
        ",".join(meta),
        "",
        ",".join(lead + types),
        ",".join((["", "Name"] if labelled else ["", ""]) + names),
        ",".join((["", "ID"] if labelled else ["", ""]) + ids),
        ",".join(["", ""] + kinds),
        ",".join(["Frame", "Time (Seconds)" if labelled else "Time"] + axes),
    ]


def _motive_rows(buf, times, bodies, first_frame: int, scale: float, eol: str) -> None:
    for k in range(times.size):
        cells = [str(first_frame + k), f"{times[k]:.6f}"]
        for b in bodies:
            p = b.position[k]
            if not np.all(np.isfinite(p)):
                cells += [""] * 8
                continue
            q = b.quat_xyzw[k]
            err = b.mean_error[k] if b.mean_error is not None else 0.0
            cells += [_num(v) for v in q] + [_num(v, scale) for v in p] + [_num(err, scale)]
        marker_cells = []
        for b in bodies:
            if b.markers is None:
                continue
            tracked = np.all(np.isfinite(b.position[k]))
            for m in range(b.markers.shape[1]):
                mp = b.markers[k, m]
                if not tracked or not np.all(np.isfinite(mp)):
                    cells += [""] * 4
                    marker_cells += [""] * 3
                else:
                    cells += [_num(v, scale) for v in mp] + ["1.000000"]
                    marker_cells += [_num(v, scale) for v in mp]
        buf.write(",".join(cells + marker_cells) + eol)


# ---------------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------------

#: Length units a Motive export may state, in metres per unit.
METRES_PER_UNIT = {"meters": 1.0, "centimeters": 0.01, "millimeters": 0.001, "inches": 0.0254}
#: The Euler orders Motive offers (``Rotation Type`` in the first row).
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_HEADER_LABELS = ("type", "name", "id", "parent")
_MAX_HEADER_ROWS = 30


@dataclass(frozen=True)
class MotiveTake:
    """What :func:`read_motive_csv` found in a Motive export.

    Attributes:
        path: the file.
        version: ``Format Version`` (e.g. ``"1.23"``).
        metadata: the first row's key/value pairs, as text.
        length_units: the file's ``Length Units`` (positions are converted to metres).
        rotation_type: ``"Quaternion"`` or an Euler order such as ``"XYZ"``.
        n_rows: data rows in the file.
        bodies: the 6-DoF assets (rigid bodies, bones) by name, as
            :class:`~markercl.io.trajectory.BodyTrajectory` in the mocap world.
        body_types: each body's ``Type`` cell (``Rigid Body``, ``Bone``...).
        markers: names of the position-only assets (markers, rigid body markers).
        warnings: things the reader assumed or skipped.
        time_s: ``(n_rows,)`` the Time column of every data row (seconds).
    """

    path: str
    version: str
    metadata: dict
    length_units: str
    rotation_type: str
    n_rows: int
    bodies: dict
    body_types: dict
    markers: tuple
    warnings: tuple = ()
    time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def frame_rate_hz(self) -> float | None:
        """``Export Frame Rate`` (else ``Capture Frame Rate``) from the header, or None."""
        for key in ("Export Frame Rate", "Capture Frame Rate"):
            try:
                rate = float(self.metadata.get(key, ""))
            except ValueError:
                continue
            if math.isfinite(rate) and rate > 0:
                return rate
        return None

    def describe_bodies(self) -> str:
        """Which rigid bodies the file holds, or, without any, what it holds instead."""
        if self.bodies:
            return "the rigid bodies in this file are: " + ", ".join(repr(n) for n in self.bodies)
        what = (
            f"only {len(self.markers)} position-only markers"
            if self.markers
            else "no assets at all (only Frame and Time columns)"
        )
        return (
            f"this file has no rigid bodies: it holds {what}; export the take from Motive with 'Rigid Bodies' enabled"
        )

    def body(self, name: str) -> BodyTrajectory:
        """The trajectory of the body ``name``.

        Args:
            name: the asset name (case-sensitive, as Motive writes it).

        Returns:
            Its tracked samples in the mocap world.

        Raises:
            MocapFormatError: no such body; the message lists the bodies there are.
        """
        if name in self.bodies:
            return self.bodies[name]
        close = [n for n in self.bodies if n.strip().lower() == str(name).strip().lower()]
        hint = f" (did you mean {close[0]!r}? names are case-sensitive)" if close else ""
        if name in self.markers:
            hint = f" ({name!r} is a marker: it has a position but no orientation)"
        raise MocapFormatError(self.path, f"no rigid body named {name!r}{hint}; {self.describe_bodies()}")


def _csv_cells(line: str) -> list[str]:
    if '"' in line:
        return next(csv.reader([line]))
    return line.split(",")


def _euler_order(value: str) -> str | None:
    m = re.fullmatch(r"\s*(?:euler\s*)?([xyzXYZ]{3})\s*", value or "")
    if not m:
        return None
    order = m.group(1).upper()
    return order if order in EULER_ORDERS else None


@dataclass
class _Header:
    """The header block of an export: where the columns are and what they hold."""

    axis_at: int  # line index (0-based) of the 'Frame,Time,...' row
    axes: list[str]
    kinds: list[str]
    rows: dict[str, list[str]]  # 'type', 'name', 'id', 'parent' rows by label
    time_col: int
    time_scale: float

    def cell(self, label: str, j: int) -> str:
        row = self.rows.get(label) if label != "kind" else self.kinds
        return row[j] if row is not None and j < len(row) else ""


@dataclass
class _Assets:
    """The columns of the 6-DoF bodies, the markers, and which markers belong to which body."""

    bodies: dict[str, tuple[list[int], list[int]]]  # name -> (rotation columns, position columns)
    body_types: dict[str, str]
    markers: list[str]
    marker_cols: dict[str, list[int]]  # body name -> the position columns of its own markers


def _read_lines(p: Path) -> list[str]:
    if not p.is_file():
        raise MocapFormatError(p, "file not found")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise MocapFormatError(p, f"cannot read: {exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # a locale-specific start time or take name
    lines = text.splitlines()  # LF, CRLF and CR alike
    if not lines:
        raise MocapFormatError(p, "empty file")
    return lines


def _metadata(p: Path, first_line: str) -> dict[str, str]:
    row0 = [c.strip() for c in _csv_cells(first_line)]
    if not row0 or row0[0] != "Format Version":
        raise MocapFormatError(
            p,
            "not an OptiTrack Motive CSV export: its first row does not begin with "
            "'Format Version' (a Motive export with 'Header Information' on does)",
        )
    return {row0[k]: row0[k + 1] for k in range(0, len(row0) - 1, 2) if row0[k]}


def _header(p: Path, lines: list[str], version: str) -> _Header:
    """The header rows, keyed on their labels (1.23 on) or their order (1.21)."""
    axis_at = None
    for i in range(1, min(len(lines), _MAX_HEADER_ROWS)):
        if lines[i].split(",", 1)[0].strip().strip('"').lower() == "frame":
            axis_at = i
            break
    if axis_at is None:
        raise MocapFormatError(
            p,
            f"Motive export (format {version}) without its column row "
            f"'Frame,Time,...' in the first {_MAX_HEADER_ROWS} rows",
        )
    axes = [c.strip() for c in _csv_cells(lines[axis_at])]
    labelled: dict[str, list[str]] = {}
    unlabelled: list[list[str]] = []
    for i in range(1, axis_at):
        if not lines[i].strip():
            continue
        cells = [c.strip() for c in _csv_cells(lines[i])]
        label = ""
        if len(cells) > 1 and cells[0] == "" and cells[1].lower() in _HEADER_LABELS:
            label = cells[1].lower()
        elif cells[0].lower() in _HEADER_LABELS:
            label = cells[0].lower()
        if label:
            labelled[label] = cells
        else:
            unlabelled.append(cells)
    if unlabelled:
        kinds = unlabelled[-1]  # the row right above the axes (',,Rotation,...'), unlabelled in every version
    elif len(axes) <= 2:
        kinds = []
    else:
        raise MocapFormatError(
            p, "no row of measurement kinds (Rotation, Position, ...) above the 'Frame,Time,...' row"
        )
    order = [k for k in ("type", "name", "id") if k not in labelled]
    for k, cells in zip(order, unlabelled[:-1]):  # format 1.21: unlabelled Type, Name, ID rows, in that order
        labelled[k] = cells
    if len(axes) > 2 and ("type" not in labelled or "name" not in labelled):
        raise MocapFormatError(p, f"cannot find the Type and Name rows of this Motive export (format {version})")
    lower = [a.lower() for a in axes]
    time_col = next(
        (j for j, a in enumerate(lower) if a == "time" or a.startswith("time (") or a.startswith("time(")), None
    )
    if time_col is None:
        raise MocapFormatError(p, f"no Time column in the row {lines[axis_at][:80]!r}")
    time_scale = 1.0
    if "millisecond" in lower[time_col]:
        time_scale = 1e-3
    elif "(" in lower[time_col] and "second" not in lower[time_col]:
        raise MocapFormatError(p, f"unknown time unit in column {axes[time_col]!r}")
    return _Header(axis_at, axes, kinds, labelled, time_col, time_scale)


def _units_and_rotation(p: Path, meta: dict[str, str], warnings: list[str]) -> tuple[str, float, str | None]:
    """``(length units, metres per unit, Euler order or None for quaternions)`` from the first row."""
    units = meta.get("Length Units", "")
    if units:
        if units.lower() not in METRES_PER_UNIT:
            raise MocapFormatError(
                p,
                f"Length Units {units!r} not understood (known: Meters, Centimeters, Millimeters, Inches)",
                key="Length Units",
            )
        to_m = METRES_PER_UNIT[units.lower()]
    else:
        units, to_m = "Meters", 1.0
        warnings.append("no 'Length Units' in the header: positions taken as metres")
    rot_text = meta.get("Rotation Type", "")
    euler = None
    if rot_text and rot_text.lower() != "quaternion":
        euler = _euler_order(rot_text)
        if euler is None:
            raise MocapFormatError(
                p,
                f"Rotation Type {rot_text!r} not understood (Quaternion or an Euler order: {', '.join(EULER_ORDERS)})",
                key="Rotation Type",
            )
    return units, to_m, euler


def _rotation_columns(p: Path, t: str, n: str, c: dict, euler: str | None, rot_text: str) -> list[int]:
    """A body's rotation columns in reading order (``X, Y, Z, W``, or ``X, Y, Z`` for Euler angles)."""
    if euler is None:
        need = ("X", "Y", "Z", "W")
        if not all(("rotation", a) in c for a in need):
            if rot_text:
                raise MocapFormatError(
                    p, f"{t} {n!r}: Rotation Type is Quaternion but its rotation columns are not labelled X, Y, Z, W"
                )
            raise MocapFormatError(
                p,
                f"{t} {n!r}: rotation columns without W and no Rotation Type in the header: "
                "cannot tell the Euler order",
            )
        return [c[("rotation", a)] for a in need]
    if ("rotation", "W") in c or not all(("rotation", a) in c for a in "XYZ"):
        raise MocapFormatError(
            p, f"{t} {n!r}: Rotation Type is {rot_text} but the rotation columns are not labelled X, Y, Z"
        )
    return [c[("rotation", a)] for a in "XYZ"]


def _assets(p: Path, h: _Header, euler: str | None, rot_text: str) -> _Assets:
    """Group the columns by asset (``Type``, ``Name``): bodies have rotation and position, markers position only."""
    lower_axes = [a.lower() for a in h.axes]
    groups: dict[tuple[str, str], dict] = {}
    for j in range(len(h.axes)):
        if j in (0, h.time_col) or lower_axes[j].startswith("timecode"):
            continue
        t, n = h.cell("type", j), h.cell("name", j)
        if not t and not n:
            continue  # e.g. the TimeCode column's empty header cells
        g = groups.setdefault((t, n), {"cols": {}, "id": h.cell("id", j)})
        g["cols"].setdefault((h.cell("kind", j).lower(), h.axes[j].upper()), j)
    bodies: dict[str, tuple[list[int], list[int]]] = {}
    body_types: dict[str, str] = {}
    body_ids: dict[str, str] = {}
    markers: list[tuple[str, str, str, list[int]]] = []  # (type, name, id, position columns)
    for (t, n), g in groups.items():
        c = g["cols"]
        has_rot = any(k == "rotation" for k, _ in c)
        has_pos = all(("position", a) in c for a in "XYZ")
        if has_rot and has_pos:
            if n in bodies:
                raise MocapFormatError(p, f"two assets named {n!r} ({body_types[n]} and {t})")
            bodies[n] = (_rotation_columns(p, t, n, c, euler, rot_text), [c[("position", a)] for a in "XYZ"])
            body_types[n] = t
            body_ids[n] = g["id"]
        elif has_pos:
            markers.append((t, n, g["id"], [c[("position", a)] for a in "XYZ"]))
    # a body's own markers: its "Rigid Body Marker"s (named <body>_<k>, with the body's ID) and its
    # labelled "Marker"s (named <body>:<marker>)
    marker_cols: dict[str, list[int]] = {n: [] for n in bodies}
    for t, mn, mid, cols in markers:
        for n in bodies:
            rb_marker = t.lower() == "rigid body marker" and (mn.startswith(n + "_") or (mid and mid == body_ids[n]))
            if rb_marker or mn.startswith(n + ":"):
                marker_cols[n] += cols
    return _Assets(bodies, body_types, [m[1] for m in markers], marker_cols)


def _data(p: Path, lines: list[str], h: _Header, wanted: list[int]) -> tuple[np.ndarray, list[str], np.ndarray]:
    """The data rows: ``(time_s (N,), frame cells, values (N, len(wanted)) with NaN for blank cells)``."""
    from operator import itemgetter

    times, frames, values, linenos = [], [], [], []
    pick = itemgetter(*wanted) if len(wanted) > 1 else (lambda cells: (cells[wanted[0]],)) if wanted else None
    last = max(wanted) if wanted else -1
    for lineno in range(h.axis_at + 2, len(lines) + 1):
        ln = lines[lineno - 1]
        if not ln.strip():
            continue
        cells = _csv_cells(ln)
        if len(cells) <= h.time_col:
            raise MocapFormatError(p, f"line {lineno}: {len(cells)} cells, no Time")
        try:
            times.append(float(cells[h.time_col]))
        except ValueError:
            raise MocapFormatError(p, f"line {lineno}: Time {cells[h.time_col]!r} is not a number") from None
        frames.append(cells[0].strip())
        if pick is None:
            values.append(())
        elif len(cells) > last:
            values.append(pick(cells))
        else:  # a short row (trailing cells left out): blank
            values.append([cells[j] if j < len(cells) else "" for j in wanted])
        linenos.append(lineno)
    n_rows = len(times)
    time_s = np.array(times, dtype=np.float64) * h.time_scale
    if not np.all(np.isfinite(time_s)):
        k = int(np.flatnonzero(~np.isfinite(time_s))[0])
        raise MocapFormatError(p, f"line {linenos[k]}: Time is not finite")
    if not wanted:
        return time_s, frames, np.zeros((n_rows, 0))
    arr = np.char.strip(np.array(values, dtype=str).reshape(n_rows, len(wanted)))
    blank = arr == ""
    try:
        return time_s, frames, np.where(blank, "nan", arr).astype(np.float64)
    except ValueError:
        pass
    for r in range(n_rows):  # find the cell that is not a number, to name it
        for k, s in enumerate(arr[r]):
            try:
                if s:
                    float(s)
            except ValueError:
                j = wanted[k]
                raise MocapFormatError(
                    p,
                    f"line {linenos[r]}: column {j + 1} ({h.cell('name', j)} {h.cell('kind', j)} {h.axes[j]}): "
                    f"{str(s)!r} is not a number",
                ) from None
    raise AssertionError("unreachable: a cell failed to convert but every cell converts")


def _tracked_rows(
    n: str, r: np.ndarray, t: np.ndarray, marks: np.ndarray | None, euler: str | None, warnings: list[str]
) -> np.ndarray:
    """``(N,)`` the rows where body ``n`` was tracked, from its rotation ``r``, position ``t`` (NaN blank)
    and its own markers' cells ``marks`` (None when the export has none), with a warning per kind of
    untracked row that is not simply blank."""
    tracked = np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(t), axis=1)
    partial = ~tracked & (np.any(np.isfinite(r), axis=1) | np.any(np.isfinite(t), axis=1))
    if np.any(partial):
        warnings.append(f"{n!r}: {int(partial.sum())} rows with some but not all cells blank: untracked")
    if euler is None:
        norm = np.linalg.norm(np.where(tracked[:, None], r, 1.0), axis=1)
        bad = tracked & ((norm < 0.5) | (norm > 1.5))
        if np.any(bad):
            warnings.append(
                f"{n!r}: {int(bad.sum())} rows with a quaternion far from unit norm (e.g. all zeros): untracked"
            )
            tracked &= ~bad
        identity = np.all(r[:, :3] == 0, axis=1) & (np.abs(r[:, 3]) == 1)
    else:
        identity = np.all(r == 0, axis=1)
    # Some exports write an untracked body as position 0,0,0 and rotation 0,0,0,1 (or Euler 0,0,0) while
    # all of its markers are blank: not a pose at the origin. Without marker columns the exact zero pose
    # is taken the same way (measurement noise never gives exact zeros in 6 decimals).
    zero = tracked & identity & np.all(t == 0, axis=1)
    if marks is not None and marks.shape[1]:
        zero &= np.all(~np.isfinite(marks), axis=1)
    if np.any(zero):
        why = "and all of its markers blank" if marks is not None and marks.shape[1] else "(no marker columns)"
        warnings.append(
            f"{n!r}: {int(zero.sum())} rows at exactly position 0,0,0 with no rotation {why}: "
            "Motive's way of writing an untracked frame; read as untracked"
        )
        tracked &= ~zero
    return tracked


def read_motive_csv(path: str | os.PathLike) -> MotiveTake:
    """Read an OptiTrack Motive CSV export (format versions 1.2x).

    The header is keyed on its labels, not on fixed offsets: the first row's
    key/value pairs (``Format Version``, ``Rotation Type``, ``Length Units``...),
    the ``Type``/``Name``/``ID``/``Parent`` rows (labelled from 1.23 on; in 1.21
    they are unlabelled and come in that order), the row of measurement kinds
    (``Rotation``, ``Position``, ...) and the ``Frame,Time,...`` row of axes.
    Columns the axes row marks as ``TimeCode`` (1.24) or that have no asset are
    ignored. A body is any asset with both ``Rotation`` and ``Position`` columns
    (rigid bodies; skeleton bones too); markers are listed, not read.

    Convention (``docs/evaluation.md``): positions are converted to metres from
    ``Length Units``; quaternions are read from the columns labelled
    ``X, Y, Z, W`` (any sign); Euler angles (``Rotation Type`` ``XYZ`` ...) are
    degrees about the columns labelled ``X, Y, Z``, composed as Motive
    documents them: *relative* (intrinsic) rotations in the stated order, e.g.
    ``XYZ`` gives ``R = Rx(x) Ry(y) Rz(z)``. Rows where any of a body's cells are
    blank (tracking lost) are not samples of that body: they are counted and
    their times kept in ``untracked_time_s``, never read as zeros; so are rows
    at exactly the origin with no rotation while the body's markers are blank
    (how some exports write an untracked frame), with a warning.

    Args:
        path: the export.

    Returns:
        A :class:`MotiveTake` with every body's trajectory.

    Raises:
        MocapFormatError: not a Motive export, a header that cannot be
            understood, a cell that is not a number (with its line and column).
    """
    p = Path(path)
    lines = _read_lines(p)
    meta = _metadata(p, lines[0])
    version = meta.get("Format Version", "")
    warnings: list[str] = []
    h = _header(p, lines, version)
    units, to_m, euler = _units_and_rotation(p, meta, warnings)
    rot_text = meta.get("Rotation Type", "")
    assets = _assets(p, h, euler, rot_text)

    wanted = sorted(
        {j for rot, pos in assets.bodies.values() for j in rot + pos}
        | {j for cols in assets.marker_cols.values() for j in cols}
    )
    time_s, frames, num = _data(p, lines, h, wanted)
    n_rows = time_s.size
    try:
        frame_no = np.array([int(f) for f in frames], dtype=np.int64)
    except ValueError:
        frame_no = None
        warnings.append("the Frame column is not all integers: frame numbers ignored")
    col_of = {j: k for k, j in enumerate(wanted)}
    space = meta.get("Coordinate Space", "Global")
    bodies = {}
    for n, (rot, pos) in assets.bodies.items():
        r = num[:, [col_of[j] for j in rot]]
        t = num[:, [col_of[j] for j in pos]] * to_m
        mk = num[:, [col_of[j] for j in assets.marker_cols[n]]] if assets.marker_cols[n] else None
        tracked = _tracked_rows(n, r, t, mk, euler, warnings)
        if euler is None:
            q = r
        else:
            from scipy.spatial.transform import Rotation

            q = np.full((n_rows, 4), np.nan)
            if np.any(tracked):
                by_axis = {a: r[tracked, k] for k, a in enumerate("XYZ")}
                angles = np.stack([by_axis[a] for a in euler], axis=1)
                q[tracked] = Rotation.from_euler(euler, angles, degrees=True).as_quat()
        bodies[n] = make_trajectory(
            n,
            time_s,
            np.where(tracked[:, None], t, np.nan),
            np.where(tracked[:, None], q, np.nan),
            frame=frame_no,
            source=p,
            reference=f"Motive world ({space})",
            kind=assets.body_types[n] or "Rigid Body",
        )
    return MotiveTake(
        path=str(p),
        version=version,
        metadata=meta,
        length_units=units,
        rotation_type=euler or "Quaternion",
        n_rows=n_rows,
        bodies=bodies,
        body_types=assets.body_types,
        markers=tuple(assets.markers),
        warnings=tuple(warnings),
        time_s=time_s,
    )


def read_motive_body(path: str | os.PathLike, name: str) -> BodyTrajectory:
    """The trajectory of the rigid body ``name`` in a Motive export (see :func:`read_motive_csv`).

    Args:
        path: the export.
        name: the rigid body's name.

    Returns:
        Its tracked samples in the mocap world.

    Raises:
        MocapFormatError: as :func:`read_motive_csv`, or no such body (the
            message lists the rigid bodies in the file).
    """
    return read_motive_csv(path).body(name)
