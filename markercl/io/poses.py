"""Pose trajectories on disk: markercl's poses CSV and TUM files.

Poses CSV (the output of ``markercl solve``, and the simulator's ground
truth)::

    frame,status,x,y,z,qx,qy,qz,qw[,timestamp,...more columns]

One row per frame pair. ``x,y,z`` is ``t_ab`` (B's camera centre in A's
camera frame, metres), ``qx..qw`` the quaternion of ``R_ab``, scalar last
(``docs/conventions.md``). ``status`` is ``ok`` or a short reason; the pose
cells are empty where there is no pose.

TUM: ``timestamp tx ty tz qx qy qz qw`` separated by spaces, ``#`` comments.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.errors import InputFileError
from markercl.geometry import matrix_from_quat_xyzw, quat_xyzw_from_matrix
from markercl.io.files import atomic_write_text, read_user_text

__all__ = [
    "PoseTable",
    "POSE_COLUMNS",
    "read_poses",
    "parse_tum",
    "write_poses_csv",
    "write_tum",
    "atomic_write_text",
    "format_float",
]

POSE_COLUMNS = ("frame", "status", "x", "y", "z", "qx", "qy", "qz", "qw")


def format_float(x: float | None, digits: int = 9) -> str:
    """Compact text for a float.

    Args:
        x: the number, or None.
        digits: significant digits.

    Returns:
        ``""`` for None and NaN, else the ``.{digits}g`` text.
    """
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    return f"{float(x):.{digits}g}"


@dataclass
class PoseTable:
    """A trajectory of poses ``(R_ab, t_ab)``; rows without a pose hold NaN.

    Attributes:
        frame: frame names (file stems), ``(N,)``.
        status: ``"ok"`` or a failure reason, ``(N,)``.
        t_ab: ``(N, 3)`` positions of B in A (metres).
        quat_xyzw: ``(N, 4)`` quaternions of ``R_ab``.
        timestamp: ``(N,)`` seconds, NaN where unknown.
        columns: the other columns of the file, by name, as text.
    """

    frame: list[str]
    status: list[str]
    t_ab: np.ndarray
    quat_xyzw: np.ndarray
    timestamp: np.ndarray
    columns: dict[str, list[str]] = field(default_factory=dict)
    source: str | None = None

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def R_ab(self) -> np.ndarray:
        """``(N, 3, 3)``; NaN for rows without a pose."""
        return matrix_from_quat_xyzw(np.where(np.isnan(self.quat_xyzw), 0.0, self.quat_xyzw)) * np.where(
            np.isnan(self.quat_xyzw[:, :1, None]), np.nan, 1.0
        )

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of rows with status ``ok`` and a finite pose."""
        return (
            np.array([s == "ok" for s in self.status], dtype=bool)
            & np.all(np.isfinite(self.t_ab), axis=1)
            & np.all(np.isfinite(self.quat_xyzw), axis=1)
        )

    @classmethod
    def from_arrays(
        cls,
        frame: Sequence[str],
        R_ab: np.ndarray,
        t_ab: np.ndarray,
        timestamp: np.ndarray | None = None,
        status: Sequence[str] | None = None,
    ) -> PoseTable:
        """A table from rotation matrices.

        Args:
            frame: ``(N,)`` frame names.
            R_ab: ``(N, 3, 3)`` rotations.
            t_ab: ``(N, 3)`` positions, metres.
            timestamp: ``(N,)`` seconds, or None (unknown).
            status: ``(N,)`` statuses, or None (all ``ok``).

        Returns:
            The table.
        """
        n = len(frame)
        q = quat_xyzw_from_matrix(np.asarray(R_ab, dtype=np.float64))
        ts = np.full(n, np.nan) if timestamp is None else np.asarray(timestamp, dtype=np.float64)
        st = ["ok"] * n if status is None else list(status)
        return cls(
            frame=list(frame),
            status=st,
            t_ab=np.asarray(t_ab, dtype=np.float64).reshape(n, 3),
            quat_xyzw=q.reshape(n, 4),
            timestamp=ts.reshape(n),
        )


def _float_cell(path, lineno, name, s: str) -> float:
    s = s.strip()
    if s == "":
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise InputFileError(path, f"line {lineno}: column {name!r}: {s!r} is not a number") from None


def read_poses(path: str | os.PathLike) -> PoseTable:
    """Read a poses CSV (detected by its header) or a TUM trajectory.

    A poses CSV is read by its column names, in any order and any
    capitalisation, with more columns allowed: ``frame, status, x, y, z, qx, qy,
    qz, qw`` are required, ``timestamp`` is optional.

    Args:
        path: the file.

    Returns:
        The table; rows without a pose hold NaN.

    Raises:
        InputFileError: missing file, unknown layout, a missing column (named),
            a cell that is not a number, or a motion-capture file given where
            estimated poses were expected (the message says POSES and MOCAP may
            be swapped).
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(p, "file not found")
    text = read_user_text(p, InputFileError, encoding="utf-8-sig")
    lines = text.splitlines()
    first = next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
    cells = [c.strip() for c in next(csv.reader([first]))] if first else []
    if cells and cells[0] == "Format Version":
        raise InputFileError(p, f"this is an OptiTrack Motive export (motion capture), not estimated poses; {_SWAPPED}")
    if cells and any(not _is_number(c) for c in first.replace(",", " ").split()):
        return _read_csv(p, lines, first)
    return _read_tum(p, lines)


_SWAPPED = (
    "were POSES and MOCAP given the other way round? (markercl evaluate POSES MOCAP: the estimates first, "
    "then the motion capture)"
)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _read_csv(p: Path, lines: list[str], first: str) -> PoseTable:
    start = lines.index(first)
    reader = csv.reader(lines[start:])
    header = [h.strip() for h in next(reader)]
    idx = {}
    for i, h in enumerate(header):
        idx.setdefault(h.lower(), i)
    missing = [c for c in POSE_COLUMNS if c not in idx]
    if missing:
        names = set(idx)
        mocap_like = bool(names & {"time", "t", "timestamp", "#timestamp"}) and not ({"frame", "status"} & names)
        hint = f"; it looks like a motion-capture trajectory: {_SWAPPED}" if mocap_like else ""
        raise InputFileError(
            p,
            f"a poses CSV needs the columns {','.join(POSE_COLUMNS)}; missing: {','.join(missing)} "
            f"(the header is: {','.join(header)[:200]}){hint}",
        )
    known = set(POSE_COLUMNS) | {"timestamp"}
    extra_names = [h for h in header if h.lower() not in known]
    frames, status, t, q, ts = [], [], [], [], []
    extra: dict[str, list[str]] = {h: [] for h in extra_names}
    n_cols = len(header)
    for lineno, row in enumerate(reader, start=start + 2):
        if not row or all(not c.strip() for c in row):
            continue
        if row[0].lstrip().startswith("#"):
            continue
        row = row + [""] * (n_cols - len(row))
        frames.append(row[idx["frame"]].strip())
        status.append(row[idx["status"]].strip())
        t.append([_float_cell(p, lineno, c, row[idx[c]]) for c in ("x", "y", "z")])
        q.append([_float_cell(p, lineno, c, row[idx[c]]) for c in ("qx", "qy", "qz", "qw")])
        ts.append(_float_cell(p, lineno, "timestamp", row[idx["timestamp"]]) if "timestamp" in idx else math.nan)
        for h in extra_names:
            extra[h].append(row[header.index(h)])
    n = len(frames)
    return PoseTable(
        frame=frames,
        status=status,
        t_ab=np.array(t, dtype=np.float64).reshape(n, 3),
        quat_xyzw=np.array(q, dtype=np.float64).reshape(n, 4),
        timestamp=np.array(ts, dtype=np.float64),
        columns=extra,
        source=str(p),
    )


def parse_tum(p: Path, lines: list[str], error: type[InputFileError] = InputFileError) -> np.ndarray:
    """The rows ``timestamp tx ty tz qx qy qz qw`` of a TUM trajectory.

    ``#`` comments and blank lines are skipped; commas are accepted as separators.

    Args:
        p: the file, for messages.
        lines: its lines.
        error: the :class:`~markercl.errors.InputFileError` class to raise.

    Returns:
        ``(N, 8)`` numbers.

    Raises:
        InputFileError: (``error``) a malformed line (named) or a zero quaternion.
    """
    rows = []
    for lineno, ln in enumerate(lines, start=1):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise error(
                p,
                f"line {lineno}: a TUM trajectory has 8 numbers per line "
                f"(timestamp tx ty tz qx qy qz qw), got {len(parts)}: {s[:80]!r}",
            )
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            raise error(p, f"line {lineno}: not a number in {s[:80]!r}") from None
    a = np.array(rows, dtype=np.float64).reshape(-1, 8)
    if np.any(np.linalg.norm(a[:, 4:8], axis=1) == 0):
        raise error(p, "a zero quaternion: not a rotation")
    return a


def _read_tum(p: Path, lines: list[str]) -> PoseTable:
    a = parse_tum(p, lines)
    n = a.shape[0]
    return PoseTable(
        frame=[format_float(x, 17) for x in a[:, 0]],
        status=["ok"] * n,
        t_ab=a[:, 1:4],
        quat_xyzw=a[:, 4:8],
        timestamp=a[:, 0],
        source=str(p),
    )


def pose_row(frame: str, status: str, t_ab: np.ndarray | None = None, quat_xyzw: np.ndarray | None = None) -> list[str]:
    """The first nine cells of a poses CSV row.

    Args:
        frame, status: the first two cells.
        t_ab: ``(3,)`` metres, or None.
        quat_xyzw: ``(4,)``, or None.

    Returns:
        The cells; the pose cells are empty without a finite pose.
    """
    if t_ab is None or quat_xyzw is None or not (np.all(np.isfinite(t_ab)) and np.all(np.isfinite(quat_xyzw))):
        return [frame, status] + [""] * 7
    return [frame, status] + [format_float(v, 12) for v in t_ab] + [format_float(v, 12) for v in quat_xyzw]


def write_poses_csv(path: str | os.PathLike, table: PoseTable, extra_columns: Iterable[str] = ()) -> Path:
    """Write a :class:`PoseTable` as a poses CSV, atomically; ``timestamp`` is written when known.

    Args:
        path: the file.
        table: the poses.
        extra_columns: names of ``table.columns`` to write after the pose columns.

    Returns:
        ``path``.
    """
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    has_ts = bool(np.any(np.isfinite(table.timestamp)))
    extra = [c for c in extra_columns if c in table.columns]
    w.writerow(list(POSE_COLUMNS) + (["timestamp"] if has_ts else []) + extra)
    for i in range(len(table)):
        row = pose_row(table.frame[i], table.status[i], table.t_ab[i], table.quat_xyzw[i])
        if has_ts:
            row.append(format_float(table.timestamp[i], 17))
        row += [table.columns[c][i] for c in extra]
        w.writerow(row)
    return atomic_write_text(path, buf.getvalue())


def write_tum(path: str | os.PathLike, table: PoseTable) -> Path:
    """Write the rows with a pose as a TUM trajectory, atomically.

    Args:
        path: the file.
        table: the poses; a row without a timestamp gets its row index as its time.

    Returns:
        ``path``.
    """
    lines = ["# timestamp tx ty tz qx qy qz qw  (markercl: pose of B's camera in A's camera frame)"]
    ok = table.ok
    for i in np.flatnonzero(ok):
        t = table.timestamp[i] if np.isfinite(table.timestamp[i]) else float(i)
        vals = [t, *table.t_ab[i], *table.quat_xyzw[i]]
        lines.append(" ".join(format_float(v, 17 if k == 0 else 12) for k, v in enumerate(vals)))
    return atomic_write_text(path, "\n".join(lines) + "\n")
