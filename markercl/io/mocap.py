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
from pathlib import Path

import numpy as np

from markercl.errors import InputFileError, MocapFormatError
from markercl.io.motive import read_motive_csv
from markercl.io.poses import parse_tum, read_poses
from markercl.io.trajectory import BodyTrajectory, longest_gap, make_trajectory

__all__ = ["BodyTrajectory", "make_trajectory", "read_mocap", "list_bodies", "mocap_kind", "describe_mocap"]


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
    """Which reader a file needs, from its first line.

    Args:
        path: the file.

    Returns:
        ``motive``, ``poses``, ``csv`` or ``tum``.

    Raises:
        MocapFormatError: a missing or unreadable file.
    """
    p = Path(path)
    first = _first_content_line(_read_text(p))
    return _kind_of(first)


def _kind_of(first: str) -> str:
    cells = [c.strip() for c in first.split(",")]
    if cells and cells[0].lstrip("\ufeff") == "Format Version":
        return "motive"
    if {"frame", "status"} <= {c.lower() for c in cells}:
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

    Returns:
        The body's tracked samples (the untracked ones counted).

    Raises:
        MocapFormatError: unreadable file, unknown layout, a missing body (the
            message lists the bodies there are), a cell that is not a number.
    """
    p = Path(path)
    text = _read_text(p)
    kind = _kind_of(_first_content_line(text))
    if kind == "motive":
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
    """The body names a file offers.

    Args:
        path: a Motive export, poses CSV, generic CSV or TUM file.

    Returns:
        The names (``[""]`` for single-body files).

    Raises:
        MocapFormatError: as :func:`read_mocap`.
    """
    p = Path(path)
    text = _read_text(p)
    kind = _kind_of(_first_content_line(text))
    if kind == "motive":
        return list(read_motive_csv(p).bodies)
    if kind == "csv":
        header, rows = _csv_rows(p, text)
        col = _find_column(header, _BODY_ALIASES)
        if col is not None:
            return sorted({r[col].strip() for r in rows if len(r) > col})
    return [""]


def _read_poses_as_trajectory(p: Path) -> BodyTrajectory:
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


# --- description -------------------------------------------------------------------------------

_KIND_NAMES = {
    "motive": "OptiTrack Motive CSV export",
    "poses": "markercl poses CSV",
    "csv": "generic CSV trajectory",
    "tum": "TUM trajectory",
}


def _span(t: np.ndarray) -> str:
    return f"{t[0]:.3f}..{t[-1]:.3f} s ({t[-1] - t[0]:.3f} s)" if t.size else "no rows"


def _body_line(b: BodyTrajectory, total: int) -> str:
    gap = longest_gap(b)
    gap_text = (
        "never lost"
        if gap.n_rows == 0
        else f"longest gap {gap.seconds:.3f} s ({gap.n_rows} rows, {gap.start_s:.3f}..{gap.end_s:.3f} s)"
    )
    what = f"{b.kind} " if b.kind else ""
    name = repr(b.name) if b.name else "(the file's one body)"
    return f"  {what}{name}: tracked in {len(b)} of {total} rows, {gap_text}" + (
        "" if b.has_orientation else ", positions only"
    )


def describe_mocap(path: str | os.PathLike) -> list[str]:
    """Lines for ``markercl info MOCAP``: format and version, rate, units, rotation type, rows, time
    span; per body its name, tracked rows out of the total and its longest gap; the markers.

    Args:
        path: a Motive export, poses CSV, generic CSV or TUM file.

    Returns:
        The lines, without trailing newlines.

    Raises:
        MocapFormatError: as :func:`read_mocap`.
    """
    p = Path(path)
    text = _read_text(p)
    kind = _kind_of(_first_content_line(text))
    lines = [f"motion capture: {p}"]
    if kind == "motive":
        take = read_motive_csv(p)
        rate = take.frame_rate_hz
        lines += [
            f"format: {_KIND_NAMES[kind]}, format version {take.version or '(not given)'}",
            f"rate: {f'{rate:g} Hz' if rate else 'not given'}; length units: {take.length_units} (read as metres); "
            f"rotation: {take.rotation_type}"
            + ("" if take.rotation_type == "Quaternion" else " Euler angles, degrees"),
            f"rows: {take.n_rows}, time {_span(take.time_s)}",
        ]
        if take.bodies:
            lines.append(f"rigid bodies: {len(take.bodies)}")
            lines += [_body_line(b, take.n_rows) for b in take.bodies.values()]
        else:
            lines.append("rigid bodies: none; " + take.describe_bodies())
        lines.append(f"markers: {len(take.markers)}")
        lines += [f"warning: {w}" for w in take.warnings]
        return lines
    if kind == "csv":
        bodies = list_bodies(p)
        trajs = [_read_generic_csv(p, text, b or None) for b in bodies]
    else:
        trajs = [_read_poses_as_trajectory(p) if kind == "poses" else _read_tum(p, text)]
    all_t = np.sort(np.concatenate([np.concatenate([t.time_s, t.untracked_time_s]) for t in trajs]))
    dt = float(np.median(np.diff(np.unique(all_t)))) if np.unique(all_t).size > 1 else math.nan
    lines += [
        f"format: {_KIND_NAMES[kind]}",
        f"rate: {1.0 / dt:.4g} Hz (median interval)" if math.isfinite(dt) and dt > 0 else "rate: unknown",
        "length units: metres (as this format states); rotation: "
        + ("quaternion qx qy qz qw" if any(t.has_orientation for t in trajs) else "none (positions only)"),
        f"rows: {all_t.size}, time {_span(all_t)}",
        f"bodies: {len(trajs)}",
    ]
    lines += [_body_line(t, len(t) + t.n_untracked) for t in trajs]
    return lines
