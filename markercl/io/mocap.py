"""Motion-capture trajectories from any supported file, as one type.

:class:`BodyTrajectory` is what ``markercl evaluate`` compares against: the
timed poses ``T_w_body(t)`` of one tracked body in the file's reference frame
``w`` (the mocap world for a Motive export), tracked samples only, with the
times of the samples where tracking was lost kept aside (so the evaluation
can say *why* a frame has no ground truth). Conventions: ``docs/conventions.md``
("Motion capture"); file formats: ``docs/evaluation.md``.

:func:`read_mocap` recognises, by content rather than by file extension:

* an OptiTrack **Motive** CSV export (first cell ``Format Version``), read by
  :func:`markercl.io.motive.read_motive_csv`; ``body`` names the rigid body;
* a markercl **poses CSV** (header ``frame,status,x,y,z,qx,qy,qz,qw,timestamp``,
  e.g. the simulator's ``groundtruth.csv``): rows with status ``ok``, a pose
  and a timestamp;
* a **generic CSV** with a header row naming a time column (``timestamp``,
  ``time``, ``t``; ``_ns``/``_ms``/``_us`` suffixes or ``[ns]``-style unit
  brackets, as in EuRoC ground truth), positions (``x,y,z``, ``tx,ty,tz``,
  ``px,py,pz``, ``p_RS_R_x``...) and optionally a quaternion (``qx,qy,qz,qw``,
  any column order) and a ``body`` column when several bodies share the file;
  positions in metres;
* a **TUM** trajectory (``timestamp tx ty tz qx qy qz qw``).

Every problem is a :class:`~markercl.errors.MocapFormatError` naming the file.
"""

from __future__ import annotations

import csv
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.errors import InputFileError, MocapFormatError
from markercl.geometry import matrix_from_quat_xyzw
from markercl.io.poses import parse_tum

__all__ = ["BodyTrajectory", "read_mocap", "list_bodies", "mocap_kind"]


@dataclass(frozen=True)
class BodyTrajectory:
    """Timed poses ``T_w_body(t)`` of one tracked body; tracked samples only.

    Convention: ``X_w = R_w_body @ X_body + t_w_body``; ``w`` is the file's
    reference frame (``reference``), metres, seconds, quaternions scalar last
    (``docs/conventions.md``).

    Attributes:
        name: the body's name (Motive asset name; ``""`` for single-body files).
        time_s: ``(N,)`` sample times, strictly increasing, in the file's clock.
        t_w_body: ``(N, 3)`` positions of the body's origin in ``w`` (metres).
        quat_xyzw: ``(N, 4)`` unit quaternions of ``R_w_body`` (``qw >= 0`` not
            guaranteed; either sign is the same rotation). All NaN when the file
            gives positions only (``has_orientation`` is False).
        untracked_time_s: ``(K,)`` times of the rows where the body was not
            tracked (blank cells): skipped, never read as zeros.
        frame: ``(N,)`` the file's frame numbers, or None.
        source: the file it came from.
        reference: a short description of ``w``.
        kind: what the file called it (``Rigid Body``, ``Bone``, ``TUM``, ...).
    """

    name: str
    time_s: np.ndarray
    t_w_body: np.ndarray
    quat_xyzw: np.ndarray
    untracked_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frame: np.ndarray | None = None
    source: str | None = None
    reference: str = "mocap world"
    kind: str = ""

    def __post_init__(self):
        n = np.asarray(self.time_s).shape[0]
        if np.asarray(self.t_w_body).shape != (n, 3) or np.asarray(self.quat_xyzw).shape != (n, 4):
            raise ValueError(
                f"BodyTrajectory: expected (N,), (N, 3), (N, 4), got {np.shape(self.time_s)}, "
                f"{np.shape(self.t_w_body)}, {np.shape(self.quat_xyzw)}"
            )

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def has_orientation(self) -> bool:
        """True when every sample has a quaternion."""
        return bool(len(self) > 0 and np.all(np.isfinite(self.quat_xyzw)))

    @property
    def R_w_body(self) -> np.ndarray:
        """``(N, 3, 3)`` rotation matrices (NaN without orientation)."""
        if not self.has_orientation:
            return np.full((len(self), 3, 3), np.nan)
        return matrix_from_quat_xyzw(self.quat_xyzw)

    @property
    def n_untracked(self) -> int:
        return int(np.asarray(self.untracked_time_s).shape[0])

    @property
    def median_interval_s(self) -> float:
        """Median time between consecutive samples (NaN for fewer than two)."""
        if len(self) < 2:
            return math.nan
        return float(np.median(np.diff(self.time_s)))

    def describe(self) -> str:
        span = f"{self.time_s[0]:.3f}..{self.time_s[-1]:.3f} s" if len(self) else "empty"
        what = f"{self.kind} {self.name!r}" if self.name else (self.kind or "trajectory")
        return (
            f"{what}: {len(self)} tracked samples ({span}), {self.n_untracked} untracked, "
            f"{'pose' if self.has_orientation else 'position only'}, in {self.reference}"
        )


def make_trajectory(
    name: str,
    time_s,
    t_w_body,
    quat_xyzw,
    *,
    untracked_time_s=None,
    frame=None,
    source=None,
    reference: str = "mocap world",
    kind: str = "",
) -> BodyTrajectory:
    """Build a :class:`BodyTrajectory`: rows with NaN positions become untracked, times are sorted.

    Exact duplicate times keep their first sample. Used by the readers; also
    convenient in tests and scripts.
    """
    time_s = np.asarray(time_s, dtype=np.float64).reshape(-1)
    n = time_s.size
    t = np.asarray(t_w_body, dtype=np.float64).reshape(n, 3)
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(n, 4) if quat_xyzw is not None else np.full((n, 4), np.nan)
    fr = None if frame is None else np.asarray(frame).reshape(n)
    has_q = bool(np.any(np.all(np.isfinite(q), axis=1)))
    tracked = np.all(np.isfinite(t), axis=1) & np.isfinite(time_s)
    if has_q:
        tracked &= np.all(np.isfinite(q), axis=1)
    un = [time_s[~tracked & np.isfinite(time_s)]]
    if untracked_time_s is not None:
        un.append(np.asarray(untracked_time_s, dtype=np.float64).reshape(-1))
    untracked = np.sort(np.concatenate(un))
    time_s, t, q = time_s[tracked], t[tracked], q[tracked]
    fr = None if fr is None else fr[tracked]
    order = np.argsort(time_s, kind="stable")
    time_s, t, q = time_s[order], t[order], q[order]
    fr = None if fr is None else fr[order]
    keep = np.ones(time_s.size, dtype=bool)
    keep[1:] = np.diff(time_s) > 0
    if has_q:
        nq = np.linalg.norm(q, axis=1, keepdims=True)
        q = q / nq
    else:
        q = np.full_like(q, np.nan)
    return BodyTrajectory(
        name=name,
        time_s=time_s[keep],
        t_w_body=t[keep],
        quat_xyzw=q[keep],
        untracked_time_s=untracked,
        frame=None if fr is None else fr[keep],
        source=None if source is None else str(source),
        reference=reference,
        kind=kind,
    )


def _read_text(p: Path) -> str:
    if not p.is_file():
        raise MocapFormatError(p, "file not found")
    try:
        return p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        try:
            return p.read_text(encoding="latin-1")
        except OSError as exc:
            raise MocapFormatError(p, f"cannot read: {exc}") from None
    except OSError as exc:
        raise MocapFormatError(p, f"cannot read: {exc}") from None


def _first_content_line(text: str) -> str:
    for ln in text.splitlines():
        s = ln.strip()
        if s and not (s.startswith("#") and not _looks_like_header(s)):
            return s
    return ""


def _looks_like_header(s: str) -> bool:
    # EuRoC-style CSV headers start with '#timestamp'; TUM comments ('# timestamp tx ...') have no commas
    return "," in s and s.lstrip("#").strip().lower().startswith(("timestamp", "time"))


def mocap_kind(path: str | os.PathLike) -> str:
    """Which reader a file needs: ``motive``, ``poses``, ``csv`` or ``tum``."""
    p = Path(path)
    first = _first_content_line(_read_text(p))
    return _kind_of(first)


def _kind_of(first: str) -> str:
    cells = [c.strip() for c in first.split(",")]
    if cells and cells[0].lstrip("\ufeff") == "Format Version":
        return "motive"
    if cells[:2] == ["frame", "status"]:
        return "poses"
    tokens = first.replace(",", " ").split()
    try:
        [float(x) for x in tokens]
        return "tum"
    except ValueError:
        return "csv"


def read_mocap(path: str | os.PathLike, body: str | None = None) -> BodyTrajectory:
    """Read one body's trajectory from a Motive export, poses CSV, generic CSV or TUM file.

    Args:
        path: the file.
        body: the body's name; required for Motive exports and for generic
            CSVs with a ``body`` column, ignored (may be None) for single-body
            files.

    Raises:
        MocapFormatError: unreadable file, unknown layout, a missing body (the
            message lists the bodies there are), a cell that is not a number.
    """
    p = Path(path)
    text = _read_text(p)
    kind = _kind_of(_first_content_line(text))
    if kind == "motive":
        from markercl.io.motive import read_motive_csv

        take = read_motive_csv(p)
        if body is None:
            if not take.bodies:
                raise MocapFormatError(p, take.describe_bodies())
            raise MocapFormatError(
                p, f"name the rigid body of this Motive export (--body-b/--body-a): {take.describe_bodies()}"
            )
        return take.body(body)
    if kind == "poses":
        return _read_poses_as_trajectory(p)
    if kind == "tum":
        return _read_tum(p, text)
    return _read_generic_csv(p, text, body)


def list_bodies(path: str | os.PathLike) -> list[str]:
    """The body names a file offers (``[""]`` for single-body files)."""
    p = Path(path)
    text = _read_text(p)
    kind = _kind_of(_first_content_line(text))
    if kind == "motive":
        from markercl.io.motive import read_motive_csv

        return list(read_motive_csv(p).bodies)
    if kind == "csv":
        header, rows = _csv_rows(p, text)
        col = _find_column(header, _BODY_ALIASES)
        if col is not None:
            return sorted({r[col].strip() for r in rows if len(r) > col})
    return [""]


def _read_poses_as_trajectory(p: Path) -> BodyTrajectory:
    from markercl.io.poses import read_poses

    try:
        tab = read_poses(p)
    except InputFileError as exc:
        raise MocapFormatError(p, exc.problem) from None
    ok = tab.ok
    if not np.any(np.isfinite(tab.timestamp)):
        raise MocapFormatError(
            p, "this poses CSV has no timestamp column: ground truth needs times to be associated with the estimates"
        )
    keep = ok & np.isfinite(tab.timestamp)
    return make_trajectory(
        "",
        tab.timestamp[keep],
        tab.t_ab[keep],
        tab.quat_xyzw[keep],
        untracked_time_s=tab.timestamp[~ok & np.isfinite(tab.timestamp)],
        source=p,
        reference="the poses' own frame (poses CSV)",
        kind="poses CSV",
    )


def _read_tum(p: Path, text: str) -> BodyTrajectory:
    a = parse_tum(p, text.splitlines(), error=MocapFormatError)
    if not len(a):
        raise MocapFormatError(p, "no poses in this TUM trajectory")
    return make_trajectory("", a[:, 0], a[:, 1:4], a[:, 4:8], source=p, reference="the TUM file's frame", kind="TUM")


# --- generic CSV ---------------------------------------------------------------------------------

_TIME_ALIASES = ("timestamp", "time", "t", "stamp", "time_s", "timestamp_s", "times")
_POS_ALIASES = {
    "x": ("x", "tx", "px", "p_x", "pos_x", "position_x", "p_rs_r_x"),
    "y": ("y", "ty", "py", "p_y", "pos_y", "position_y", "p_rs_r_y"),
    "z": ("z", "tz", "pz", "p_z", "pos_z", "position_z", "p_rs_r_z"),
}
_QUAT_ALIASES = {
    "qx": ("qx", "q_x", "quat_x", "rx_quat", "q_rs_x"),
    "qy": ("qy", "q_y", "quat_y", "q_rs_y"),
    "qz": ("qz", "q_z", "quat_z", "q_rs_z"),
    "qw": ("qw", "q_w", "quat_w", "q_rs_w"),
}
_BODY_ALIASES = ("body", "name", "rigid_body", "body_name")
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "seconds": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def _norm_header(h: str) -> tuple[str, str | None]:
    """``'#timestamp [ns]' -> ('timestamp', 'ns')``, ``'Time (s)' -> ('time', 's')``."""
    s = h.strip().lstrip("#").strip().lower()
    unit = None
    m = re.search(r"[\[(]\s*([a-z]*)\s*[\])]\s*$", s)
    if m:
        unit = m.group(1) or None
        s = s[: m.start()].strip()
    s = re.sub(r"[\s\-]+", "_", s)
    return s, unit


def _find_column(header: list[tuple[str, str | None]], aliases) -> int | None:
    names = [h for h, _ in header]
    for a in aliases:
        if a in names:
            return names.index(a)
    return None


def _csv_rows(p: Path, text: str):
    lines = []
    for ln in text.splitlines():
        s = ln.strip()
        if not s or (s.startswith("#") and not (not lines and _looks_like_header(s))):
            continue
        lines.append(ln)
    if not lines:
        raise MocapFormatError(p, "empty file")
    delim = "," if "," in lines[0] else None
    if delim is None:
        rows = [ln.split() for ln in lines]
    else:
        rows = list(csv.reader(lines))
    header = [_norm_header(h) for h in rows[0]]
    return header, rows[1:]


def _read_generic_csv(p: Path, text: str, body: str | None) -> BodyTrajectory:
    header, rows = _csv_rows(p, text)
    tcol = None
    tscale = 1.0
    for k, (h, unit) in enumerate(header):
        base, suffix_unit = h, None
        m = re.fullmatch(r"(.*?)_(ns|us|ms|s|sec)", h)
        if m and m.group(1) in _TIME_ALIASES:
            base, suffix_unit = m.group(1), m.group(2)
        if base in _TIME_ALIASES:
            u = unit or suffix_unit or "s"
            if u not in _TIME_UNITS:
                raise MocapFormatError(
                    p, f"column {k + 1} ({h!r}): unknown time unit {u!r} (known: {', '.join(_TIME_UNITS)})"
                )
            tcol, tscale = k, _TIME_UNITS[u]
            break
    pos = {ax: _find_column(header, al) for ax, al in _POS_ALIASES.items()}
    quat = {ax: _find_column(header, al) for ax, al in _QUAT_ALIASES.items()}
    names = ",".join(h for h, _ in header)
    if tcol is None or any(v is None for v in pos.values()):
        raise MocapFormatError(
            p,
            "not a Motive export, poses CSV or TUM trajectory, and as a generic CSV it "
            "needs a header with a time column (timestamp/time/t) and x,y,z positions; "
            f"the header is: {names[:200]}",
        )
    nq = sum(v is not None for v in quat.values())
    if nq not in (0, 4):
        raise MocapFormatError(p, f"the header names {nq} of the quaternion columns qx,qy,qz,qw: give all four or none")
    bcol = _find_column(header, _BODY_ALIASES)
    if bcol is not None:
        present = sorted({r[bcol].strip() for r in rows if len(r) > bcol})
        if body is None:
            if len(present) != 1:
                raise MocapFormatError(
                    p, f"this CSV holds several bodies ({', '.join(map(repr, present))}): name one (--body-b/--body-a)"
                )
            body = present[0]
        if body not in present:
            raise MocapFormatError(
                p, f"no body named {body!r}; the bodies in this file are: {', '.join(map(repr, present))}"
            )
    cols = [tcol, pos["x"], pos["y"], pos["z"]] + ([quat[a] for a in ("qx", "qy", "qz", "qw")] if nq else [])
    data = []
    for lineno, r in enumerate(rows, start=2):
        if r and r[0].lstrip().startswith("#"):
            continue
        if bcol is not None and (len(r) <= bcol or r[bcol].strip() != body):
            continue
        vals = []
        for c in cols:
            s = r[c].strip() if c < len(r) else ""
            if s == "":
                vals.append(math.nan)
                continue
            try:
                vals.append(float(s))
            except ValueError:
                raise MocapFormatError(p, f"line {lineno}: column {header[c][0]!r}: {s!r} is not a number") from None
        if not math.isfinite(vals[0]):
            raise MocapFormatError(p, f"line {lineno}: no time")
        data.append(vals)
    if not data:
        raise MocapFormatError(p, "no data rows")
    a = np.array(data, dtype=np.float64)
    q = a[:, 4:8] if nq else None
    if q is not None:
        bad = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(np.nan_to_num(q), axis=1) == 0)
        q = q.copy()
        q[bad] = np.nan  # a zero quaternion marks an untracked sample in some exporters
    return make_trajectory(
        body or "", a[:, 0] * tscale, a[:, 1:4], q, source=p, reference="the CSV's frame", kind="CSV"
    )
