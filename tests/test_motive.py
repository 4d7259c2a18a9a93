"""The Motive CSV reader: the real exports, and every documented variation generated from them.

Variants are made in ``tmp_path`` by editing the real 1.21 export as text
(TimeCode column, Parent row, labelled rows, units, line endings, Euler
rotations, blanks, column order), so the reader is tested against what Motive
writes and not only against our own writer.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from markercl.errors import MocapFormatError
from markercl.geometry import matrix_from_quat_xyzw, rotation_distance
from markercl.io.mocap import read_mocap
from markercl.io.motive import EULER_ORDERS, MotiveBody, read_motive_body, read_motive_csv, write_motive_csv
from tests.tolerances import ROT_EXACT

REAL_121 = "motive-1.21-rigid-body.csv"
REAL_123 = "motive-1.23-no-assets.csv"
BODY = "Rigid Body 1"


def _rows(path):
    text = path.read_bytes().decode("utf-8")
    return [next(csv.reader([ln])) if ln else [] for ln in text.splitlines()]


def _write(path, rows, eol="\r\n"):
    buf = io.StringIO()
    for r in rows:
        buf.write(",".join(r) + eol)
    path.write_bytes(buf.getvalue().encode("utf-8"))
    return path


def _body_cols(rows):
    """Column indices of the 1.21 sample's rigid body: rotation X,Y,Z,W and position X,Y,Z."""
    names, kinds, axes = rows[3], rows[5], rows[6]
    rot = [j for j in range(len(axes)) if names[j] == BODY and kinds[j] == "Rotation"]
    pos = [j for j in range(len(axes)) if names[j] == BODY and kinds[j] == "Position"]
    return rot, pos


# --- the real files ------------------------------------------------------------------------------


def test_real_121_export_parses(formats_dir):
    p = formats_dir / REAL_121
    take = read_motive_csv(p)
    assert take.version == "1.21" and take.length_units == "Meters" and take.rotation_type == "Quaternion"
    assert list(take.bodies) == [BODY] and take.n_rows == 250
    assert "Rigid Body 1:Marker1" in take.markers and "Unlabeled:105" in take.markers
    b = take.body(BODY)
    rows = _rows(p)
    rot, pos = _body_cols(rows)
    first = rows[7]
    assert np.allclose(b.t_w_body[0], [float(first[j]) for j in pos], atol=0, rtol=0)
    q = np.array([float(first[j]) for j in rot])
    assert float(rotation_distance(matrix_from_quat_xyzw(b.quat_xyzw[0]), matrix_from_quat_xyzw(q))) < ROT_EXACT
    assert len(b) == 250 and b.n_untracked == 0
    assert b.time_s[1] == pytest.approx(1 / 120, abs=1e-6)
    assert np.all(np.diff(b.time_s) > 0) and b.frame[0] == 0


def test_real_123_export_without_assets(formats_dir):
    p = formats_dir / REAL_123
    take = read_motive_csv(p)
    assert take.version == "1.23" and take.length_units == "Millimeters"
    assert take.bodies == {} and take.markers == () and take.n_rows == 1353
    with pytest.raises(MocapFormatError) as e:
        take.body("RigB")
    msg = str(e.value)
    assert REAL_123 in msg and "RigB" in msg and "no rigid bodies" in msg


def test_asking_for_a_missing_body_lists_the_bodies(formats_dir):
    p = formats_dir / REAL_121
    with pytest.raises(MocapFormatError) as e:
        read_motive_body(p, "RigB")
    assert REAL_121 in str(e.value) and repr(BODY) in str(e.value)
    with pytest.raises(MocapFormatError, match="case-sensitive"):
        read_motive_body(p, "rigid body 1")
    with pytest.raises(MocapFormatError, match="is a marker"):
        read_motive_body(p, "Rigid Body 1:Marker1")
    with pytest.raises(MocapFormatError, match="name the rigid body.*Rigid Body 1"):
        read_mocap(p)  # a Motive file needs a body name


# --- generated variants of the 1.21 export -------------------------------------------------------


def _reference(formats_dir):
    b = read_motive_body(formats_dir / REAL_121, BODY)
    return b


def _same(b, ref, atol_m=1e-12):
    assert len(b) == len(ref)
    assert np.allclose(b.time_s, ref.time_s, atol=1e-12, rtol=0)
    assert np.allclose(b.t_w_body, ref.t_w_body, atol=atol_m, rtol=0)
    assert float(np.max(rotation_distance(b.R_w_body, ref.R_w_body))) < 1e-9


@pytest.mark.parametrize("eol", ["\n", "\r\n", "\r"])
def test_line_endings(formats_dir, tmp_path, eol):
    rows = _rows(formats_dir / REAL_121)
    _same(read_motive_body(_write(tmp_path / "m.csv", rows, eol), BODY), _reference(formats_dir))


def _labelled(rows, version, parent=False, timecode=False):
    """The 1.21 sample rewritten in the 1.23+ layout (labelled Type/Name/ID rows, 'Time (Seconds)')."""
    meta = list(rows[0])
    meta[1] = version
    out = [meta, []]
    for label, r in zip(("Type", "Name", "ID"), rows[2:5]):
        out.append(["", label] + r[2:])
    if parent:
        out.append(["", "Parent"] + ["" for _ in rows[2][2:]])
    out.append(rows[5])
    axes = list(rows[6])
    axes[1] = "Time (Seconds)"
    out.append(axes)
    out += [list(r) for r in rows[7:] if r]
    if timecode:  # 1.24: a TimeCode column after Time, empty in the asset rows
        for k, r in enumerate(out):
            if k == 0 or not r:
                continue
            if r[0] == "Frame":
                r.insert(2, "TimeCode")
            elif r[0] == "" and k < 8:
                r.insert(2, "")
            else:
                f = int(r[0])
                r.insert(2, f"15:26:{46 + f // 120:02d}:{f % 120:02d}.0{f % 3}")
    return out


@pytest.mark.parametrize(
    "version,parent,timecode",
    [("1.23", False, False), ("1.24", False, True), ("1.25", True, False), ("1.25", True, True)],
)
def test_labelled_layouts_timecode_and_parent_rows(formats_dir, tmp_path, version, parent, timecode):
    rows = _labelled(_rows(formats_dir / REAL_121), version, parent, timecode)
    p = _write(tmp_path / f"m{version}.csv", rows)
    take = read_motive_csv(p)
    assert take.version == version and list(take.bodies) == [BODY]
    _same(take.body(BODY), _reference(formats_dir))


@pytest.mark.parametrize("units,scale", [("Centimeters", 100.0), ("Millimeters", 1000.0), ("Meters", 1.0)])
def test_length_units(formats_dir, tmp_path, units, scale):
    rows = _rows(formats_dir / REAL_121)
    meta = rows[0]
    meta[meta.index("Length Units") + 1] = units
    kinds = rows[5]
    for r in rows[7:]:
        for j, k in enumerate(kinds):
            if k in ("Position", "Error Per Marker") and j < len(r) and r[j]:
                r[j] = f"{float(r[j]) * scale:.6f}"
    b = read_motive_body(_write(tmp_path / "m.csv", rows), BODY)
    assert read_motive_csv(tmp_path / "m.csv").length_units == units
    _same(b, _reference(formats_dir), atol_m=1e-6 / scale)  # 6 decimals in the file's unit


def test_columns_are_found_by_label_not_position(formats_dir, tmp_path):
    """Move the rigid body's columns to the end and reorder its rotation cells W, Z, Y, X."""
    rows = _rows(formats_dir / REAL_121)
    rot, pos = _body_cols(rows)
    block = [rot[3], rot[2], rot[1], rot[0]] + pos
    rest = [j for j in range(len(rows[6])) if j not in block]
    order = rest + block
    new = [rows[0], rows[1]] + [[r[j] if j < len(r) else "" for j in order] for r in rows[2:] if r]
    _same(read_motive_body(_write(tmp_path / "m.csv", new), BODY), _reference(formats_dir))


def test_blank_cells_are_untracked_never_zero(formats_dir, tmp_path):
    rows = _rows(formats_dir / REAL_121)
    rot, pos = _body_cols(rows)
    ref = _reference(formats_dir)
    blank_all = [10, 11, 12, 100]
    for k in blank_all:
        for j in rot + pos:
            rows[7 + k][j] = ""
    rows[7 + 50][rot[3]] = ""  # only W missing: not a pose either
    take = read_motive_csv(_write(tmp_path / "m.csv", rows))
    b = take.body(BODY)
    gone = sorted(blank_all + [50])
    assert len(b) == 250 - len(gone) and b.n_untracked == len(gone)
    assert np.allclose(b.untracked_time_s, ref.time_s[gone])
    assert not np.any(np.all(b.t_w_body == 0, axis=1))
    keep = np.setdiff1d(np.arange(250), gone)
    assert np.allclose(b.t_w_body, ref.t_w_body[keep])
    assert any("some but not all" in w for w in take.warnings)


def _own_marker_cols(rows):
    """Position cells of the 1.21 sample's rigid body's own markers (its Rigid Body Markers and Markers)."""
    names, kinds = rows[3], rows[5]
    return [
        j
        for j in range(len(names))
        if kinds[j] == "Position" and (names[j].startswith(BODY + "_") or names[j].startswith(BODY + ":"))
    ]


def test_untracked_frames_written_as_zeros_are_untracked(formats_dir, tmp_path):
    """Some exports write an untracked body as 0,0,0 / 0,0,0,1 with its markers blank: not a pose."""
    rows = _rows(formats_dir / REAL_121)
    rot, pos = _body_cols(rows)
    marks = _own_marker_cols(rows)
    assert len(marks) == 18  # 3 rigid body markers and 3 markers, x y z each
    zeroed = [30, 31, 32, 33, 200]
    for k in zeroed:
        for j, v in zip(rot + pos, ["0.000000"] * 3 + ["1.000000"] + ["0.000000"] * 3):
            rows[7 + k][j] = v
        for j in marks:
            rows[7 + k][j] = ""
    rows[7 + 60][rot[3]] = "-1.000000"  # the other sign of the same "no rotation", markers blank too
    for j, v in zip(rot[:3] + pos, ["0.000000"] * 6):
        rows[7 + 60][j] = v
    for j in marks:
        rows[7 + 60][j] = ""
    take = read_motive_csv(_write(tmp_path / "m.csv", rows))
    b = take.body(BODY)
    ref = _reference(formats_dir)
    gone = sorted(zeroed + [60])
    assert b.n_untracked == len(gone) and np.allclose(b.untracked_time_s, ref.time_s[gone])
    assert not np.any(np.all(b.t_w_body == 0, axis=1))
    (w,) = [w for w in take.warnings if "exactly position 0,0,0" in w]
    assert "6 rows" in w and "markers blank" in w and BODY in w


def test_a_zero_pose_while_its_markers_are_seen_is_kept(formats_dir, tmp_path):
    rows = _rows(formats_dir / REAL_121)
    rot, pos = _body_cols(rows)
    for j, v in zip(rot + pos, ["0.000000"] * 3 + ["1.000000"] + ["0.000000"] * 3):
        rows[7 + 40][j] = v  # markers left as they are: the body was seen
    take = read_motive_csv(_write(tmp_path / "m.csv", rows))
    assert take.body(BODY).n_untracked == 0 and not take.warnings


def test_untracked_frames_as_zero_euler_angles_without_marker_columns(tmp_path):
    angles = np.tile([10.0, 20.0, 30.0], (12, 1))
    p = _euler_file(tmp_path, "XYZ", angles)
    lines = p.read_text().splitlines()
    for k in (3, 4):  # rows with Euler 0,0,0 at the origin
        c = lines[7 + k].split(",")
        c[2:8] = ["0.000000"] * 6
        lines[7 + k] = ",".join(c)
    p.write_text("\r\n".join(lines) + "\r\n")
    take = read_motive_csv(p)
    b = take.body("RB")
    assert len(b) == 10 and np.allclose(b.untracked_time_s, [3 / 120, 4 / 120], atol=1e-6)
    assert any("no marker columns" in w for w in take.warnings)


def test_rows_may_stop_after_the_last_filled_cell(formats_dir, tmp_path):
    rows = _rows(formats_dir / REAL_121)
    rot, pos = _body_cols(rows)
    last = max(rot + pos)
    for k in range(7, len(rows)):
        if rows[k]:
            rows[k] = rows[k][: last + 1]  # markers' cells left out entirely
    rows[7 + 20] = rows[7 + 20][: pos[0]]  # and this row stops inside the body: untracked
    b = read_motive_body(_write(tmp_path / "m.csv", rows), BODY)
    ref = _reference(formats_dir)
    assert len(b) == 249 and np.allclose(b.untracked_time_s, ref.time_s[[20]])


def test_quaternion_sign_is_arbitrary(formats_dir, tmp_path):
    rows = _rows(formats_dir / REAL_121)
    rot, _ = _body_cols(rows)
    for k in range(0, 250, 3):
        for j in rot:
            rows[7 + k][j] = f"{-float(rows[7 + k][j]):.6f}"
    _same(read_motive_body(_write(tmp_path / "m.csv", rows), BODY), _reference(formats_dir))


def _elemental(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def _euler_file(tmp_path, order, angles_xyz_deg, rotation_type=None):
    head = [
        f"Format Version,1.23,Take Name,t,Capture Frame Rate,120.000000,Rotation Type,{rotation_type or order},"
        "Length Units,Meters,Coordinate Space,Global",
        "",
        ",Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body",
        ",Name,RB,RB,RB,RB,RB,RB,RB",
        ",ID,1,1,1,1,1,1,1",
        ",,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error",
        "Frame,Time (Seconds),X,Y,Z,X,Y,Z,",
    ]
    body = [
        f"{k},{k / 120:.6f},{a[0]:.6f},{a[1]:.6f},{a[2]:.6f},1.0,2.0,3.0,0.0001" for k, a in enumerate(angles_xyz_deg)
    ]
    p = tmp_path / f"euler_{order}.csv"
    p.write_text("\r\n".join(head + body) + "\r\n")
    return p


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_rotations_follow_motives_relative_convention(tmp_path, order, rng):
    """Motive: relative (intrinsic) rotations, in degrees, in the stated order: XYZ -> Rx Ry Rz."""
    angles = np.round(rng.uniform(-80.0, 80.0, size=(20, 3)), 6)  # columns: about X, Y, Z; as written
    b = read_motive_body(_euler_file(tmp_path, order, angles), "RB")
    axis_index = {"X": 0, "Y": 1, "Z": 2}
    for k in range(20):
        R = np.eye(3)
        for ax in order:
            R = R @ _elemental(ax, angles[k, axis_index[ax]])
        assert float(rotation_distance(b.R_w_body[k], R)) < 1e-12
    assert np.allclose(b.t_w_body, [1.0, 2.0, 3.0])


def test_euler_variant_of_a_quaternion_export(tmp_path, rng):
    """Same take exported with quaternions and with each Euler order: same rotations."""
    n = 50
    R = Rotation.random(n, random_state=7)
    pos = rng.normal(size=(n, 3))
    q_path = write_motive_csv(tmp_path / "q.csv", np.arange(n) / 120.0, [MotiveBody("RB", pos, R.as_quat())])
    ref = read_motive_body(q_path, "RB")
    lines = q_path.read_text().splitlines()
    for order in EULER_ORDERS:
        ang = R.as_euler(order, degrees=True)  # intrinsic, angles in the order's sequence
        by_axis = np.empty_like(ang)
        for k, ax in enumerate(order):
            by_axis[:, "XYZ".index(ax)] = ang[:, k]
        out = [lines[0].replace("Rotation Type,Quaternion", f"Rotation Type,{order}"), lines[1]]
        for r in lines[2:6]:
            c = r.split(",")
            out.append(",".join(c[:5] + c[6:]))  # drop the W column
        out.append("Frame,Time (Seconds),X,Y,Z,X,Y,Z,")
        for k, r in enumerate(lines[7:]):
            c = r.split(",")
            out.append(",".join(c[:2] + [f"{v:.6f}" for v in by_axis[k]] + c[6:]))
        p = tmp_path / f"e_{order}.csv"
        p.write_text("\n".join(out) + "\n")
        b = read_motive_body(p, "RB")
        assert float(np.max(rotation_distance(b.R_w_body, R.as_matrix()))) < 1e-7  # 6 decimals of a degree
        assert np.allclose(b.t_w_body, ref.t_w_body)


def test_rotation_type_and_columns_must_agree(tmp_path, rng):
    p = _euler_file(tmp_path, "XYZ", rng.uniform(-10, 10, size=(3, 3)), rotation_type="Quaternion")
    with pytest.raises(MocapFormatError, match="not labelled X, Y, Z, W"):
        read_motive_csv(p)
    p = _euler_file(tmp_path, "XYZ", rng.uniform(-10, 10, size=(3, 3)), rotation_type="Euler QXZ")
    with pytest.raises(MocapFormatError, match="Rotation Type"):
        read_motive_csv(p)


# --- our writer's files (the simulator's), and errors --------------------------------------------


@pytest.mark.parametrize(
    "version,units,crlf", [("1.23", "Meters", False), ("1.21", "Millimeters", True), ("1.23", "Centimeters", True)]
)
def test_reads_what_the_writer_writes(tmp_path, rng, version, units, crlf):
    n = 40
    t = np.arange(n) / 100.0
    bodies = []
    for name in ("RigA", "RigB"):
        pos = rng.normal(size=(n, 3))
        pos[[3, 4, 17]] = np.nan
        bodies.append(
            MotiveBody(
                name,
                pos,
                Rotation.random(n, random_state=rng.integers(1 << 30)).as_quat(),
                markers=rng.normal(size=(n, 3, 3)),
            )
        )
    p = write_motive_csv(tmp_path / "m.csv", t, bodies, version=version, length_units=units, crlf=crlf)
    take = read_motive_csv(p)
    assert list(take.bodies) == ["RigA", "RigB"]
    assert {f"{b}:Marker{k}" for b in ("RigA", "RigB") for k in (1, 2, 3)} <= set(take.markers)
    for mb in bodies:
        b = take.body(mb.name)
        ok = np.all(np.isfinite(mb.position), axis=1)
        assert len(b) == ok.sum() and np.allclose(b.untracked_time_s, t[~ok])
        assert np.allclose(b.t_w_body, mb.position[ok], atol=1e-6)
        assert float(np.max(rotation_distance(b.R_w_body, matrix_from_quat_xyzw(mb.quat_xyzw[ok])))) < 1e-5


def test_not_a_motive_export(tmp_path):
    p = tmp_path / "other.csv"
    p.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(MocapFormatError, match="other.csv.*not an OptiTrack Motive CSV export"):
        read_motive_csv(p)
    p.write_text("Format Version,1.23,Take Name,x\n\n,Type,Rigid Body\n")
    with pytest.raises(MocapFormatError, match="other.csv.*column row"):
        read_motive_csv(p)
    with pytest.raises(MocapFormatError, match="missing.csv: file not found"):
        read_motive_csv(tmp_path / "missing.csv")


def test_a_bad_cell_names_its_line_and_column(formats_dir, tmp_path):
    rows = _rows(formats_dir / REAL_121)
    _, pos = _body_cols(rows)
    rows[7 + 5][pos[1]] = "0.0l9"
    with pytest.raises(MocapFormatError, match=r"m\.csv: line 13: column \d+ \(Rigid Body 1 Position Y\): '0\.0l9'"):
        read_motive_csv(_write(tmp_path / "m.csv", rows))
    with pytest.raises(MocapFormatError, match="Length Units"):
        rows = _rows(formats_dir / REAL_121)
        rows[0][rows[0].index("Length Units") + 1] = "Furlongs"
        read_motive_csv(_write(tmp_path / "m.csv", rows))
