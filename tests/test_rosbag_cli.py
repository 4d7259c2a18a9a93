"""ROS bags through markercl's commands (issue 14): dataset.yaml with bags, solve, detect, info,
evaluate, simulate --bag. Bags are written with rosbags' own writers (ROS 1, ROS 2 sqlite3,
ROS 2 mcap, a ROS 2 bag folder) from the simulator's images, and every result is compared with
the same data as files."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")

from click.testing import CliRunner  # noqa: E402

from markercl.cli import cli  # noqa: E402
from tests.rosbag_helpers import (  # noqa: E402
    INFO,
    POSE_COLS,
    SAME_COLS,
    T0,
    TOPIC,
    assert_same_rows,
    bag_dataset,
    png,
    read_rows,
    sim_times,
    stamp_of,
    write_bag,
)

N = 6


def run(*args, ok: bool = True):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    if ok:
        assert r.exit_code == 0, (r.output, r.exception)
    return r


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    out = tmp_path_factory.mktemp("bagcli") / "sim"
    simulate_dataset(out, SimConfig(frames=N, seed=5, width=320, height=240, distractors=(1, 1)))
    return out


@pytest.fixture(scope="module")
def folder_rows(sim) -> list[dict]:
    """``markercl solve`` of the image folders: what every bag run must give."""
    out = sim / "folder.csv"
    run("solve", sim, "-o", out, "-j", 1, "-q")
    rows = read_rows(out)
    assert [r["status"] for r in rows] == ["ok"] * N
    return rows


class Collect:
    """A stand-in logger that keeps every per-pair FrameResult (the arrays behind the CSV)."""

    def __init__(self):
        self.res = []

    def log_frame(self, r):
        self.res.append(r)


def _results(ds_path, out, workers=1):
    from markercl.dataset import load_dataset
    from markercl.pipeline import SolveOptions, solve_dataset

    c = Collect()
    solve_dataset(load_dataset(ds_path), out, options=SolveOptions(workers=workers), overwrite=True, logger=c)
    return sorted(c.res, key=lambda r: r.timestamp)


# ------------------------------------------------------------------ poses from bags = poses from folders
@pytest.mark.parametrize("ext", [".bag", ".db3", ".mcap"])
def test_solve_from_a_bag_gives_the_poses_of_the_folders(sim, folder_rows, tmp_path, ext):
    """Raw mono8 images and camera_info in one bag (ROS 1, ROS 2 sqlite3, ROS 2 mcap) through
    `markercl solve`: the rows of the folder run, frames named by rig A's header stamps."""
    stamps = write_bag(tmp_path / f"rec{ext}", sim)
    ds = bag_dataset(tmp_path, sim, {"A": f"rec{ext}", "B": f"rec{ext}"})  # camera_info_topic, no camera file
    out = tmp_path / "bag.csv"
    r = run("solve", ds, "-o", out, "-j", 1)
    assert "6 frames by timestamp, 6 with both images" in r.output
    rows = read_rows(out)
    assert_same_rows(folder_rows, rows)
    assert [row["frame"] for row in rows] == [str(t) for t in stamps["A"]]
    assert [float(row["timestamp"]) for row in rows] == [t * 1e-9 for t in stamps["A"]]


@pytest.mark.parametrize("kind", ["raw", "png"])
def test_bag_poses_equal_folder_poses_bit_for_bit(sim, tmp_path, kind):
    """The arrays behind the rows: raw mono8 (one .mcap) and PNG CompressedImage (a ROS 2 bag folder
    with the calibration files, `camera:` as for folders), solved as `markercl solve` solves them."""
    if kind == "raw":
        write_bag(tmp_path / "r.mcap", sim)
        ds = bag_dataset(tmp_path, sim, {"A": "r.mcap", "B": "r.mcap"})
    else:
        write_bag(tmp_path / "pngbag", sim, encode=png, camera_info=False)  # a folder with metadata.yaml
        assert (tmp_path / "pngbag" / "metadata.yaml").is_file()
        ds = bag_dataset(tmp_path, sim, {"A": "pngbag", "B": "pngbag"}, camera_info=False)
    got = _results(ds, tmp_path / "b.csv")
    want = _results(sim, tmp_path / "f.csv")
    assert len(got) == len(want) == N
    for g, w in zip(got, want):
        assert g.status == w.status == "ok"
        for f in ("R_ab", "t_ab", "covariance", "blobs_a", "blobs_b", "uv_a", "uv_b"):
            assert np.array_equal(getattr(g, f), getattr(w, f)), f


def test_two_rigs_in_two_bags_and_workers_1_and_2_give_the_same_rows(sim, folder_rows, tmp_path):
    """Rig A in a ROS 2 .mcap, rig B in a ROS 1 .bag: paired by stamp across the bags."""
    write_bag(tmp_path / "a.mcap", sim, rigs=("A",))
    write_bag(tmp_path / "b.bag", sim, rigs=("B",))
    ds = bag_dataset(tmp_path, sim, {"A": "a.mcap", "B": "b.bag"})
    run("solve", ds, "-o", tmp_path / "j1.csv", "-j", 1, "-q")
    run("solve", ds, "-o", tmp_path / "j2.csv", "-j", 2, "-q")
    j1, j2 = read_rows(tmp_path / "j1.csv"), read_rows(tmp_path / "j2.csv")
    assert_same_rows(j1, j2, cols=[c for c in j1[0] if c != "time_ms"])
    assert_same_rows(folder_rows, j1)


# ------------------------------------------------------------------ every encoding
def _enc(encoding: str):
    """An encoder of a grey simulator image into a message of ``encoding``."""

    def make(bw, img, t, fid):
        g = img
        if encoding in ("png", "jpeg"):
            ok, buf = cv2.imencode("." + ("jpg" if encoding == "jpeg" else "png"), g, [cv2.IMWRITE_JPEG_QUALITY, 95])
            return bw.msg(
                "sensor_msgs/msg/CompressedImage",
                header=bw.header(t, fid),
                format=f"mono8; {encoding} compressed mono8",
                data=np.frombuffer(buf.tobytes(), np.uint8),
            )
        h, w = g.shape
        big = False
        pad = 0
        if encoding == "mono8_padded":
            enc, data, pad = "mono8", g, 6
        elif encoding in ("bgr8", "rgb8"):
            enc, data = encoding, np.dstack([g, g, g])
        elif encoding in ("bgra8", "rgba8"):
            enc, data = encoding, np.dstack([g, g, g, np.full_like(g, 255)])
        elif encoding.startswith("mono16"):
            enc, data = "mono16", g.astype(np.uint16) * 257
            big = encoding.endswith("_be")
            data = data.astype(">u2" if big else "<u2")
        elif encoding.startswith("bayer_"):
            enc, data = encoding, g  # a grey scene: every photosite sees the same value
        else:
            enc, data = encoding, g
        rows = np.ascontiguousarray(data).reshape(h, -1).view(np.uint8)
        if pad:
            rows = np.hstack([rows, np.full((h, pad), 77, np.uint8)])
        return bw.msg(
            "sensor_msgs/msg/Image",
            header=bw.header(t, fid),
            height=h,
            width=w,
            encoding=enc,
            is_bigendian=int(big),
            step=rows.shape[1],
            data=rows.reshape(-1),
        )

    return make


EXACT = ("mono8", "mono8_padded", "bgr8", "rgb8", "bgra8", "rgba8", "png")
CLOSE = ("mono16_be", "bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8", "jpeg")
FRAMES3 = [(0, "000000"), (1, "000001"), (2, "000002")]


@pytest.fixture(scope="module")
def folder_results(sim, tmp_path_factory) -> list:
    """The per-pair results of the folders' first three frames."""
    out = tmp_path_factory.mktemp("folder3") / "f.csv"
    return _results(sim, out)[:3]


def _solve_encoding(sim, d: Path, enc: str) -> list:
    from markercl.dataset import load_dataset
    from markercl.pipeline import SolveOptions, solve_dataset

    write_bag(d / "e.mcap", sim, encode=_enc(enc), frames=FRAMES3)
    c = Collect()
    ds = load_dataset(bag_dataset(d, sim, {"A": "e.mcap", "B": "e.mcap"}))
    s = solve_dataset(ds, d / "p.csv", options=SolveOptions(workers=1), logger=c)
    assert s.statuses == {"ok": 3}, (enc, s.statuses)
    return sorted(c.res, key=lambda r: r.timestamp)


@pytest.mark.parametrize("enc", EXACT + CLOSE)
def test_every_encoding_of_the_issue_through_solve(sim, folder_results, tmp_path, enc):
    """mono8 (also with row padding), bgr8, rgb8, bgra8, rgba8 of grey images and PNG: the
    folder's poses bit for bit (three equal channels are read as grey, as for image files).
    mono16: big- and little-endian give the same poses. Bayer (demosaiced to colour) and JPEG
    change the pixels: the poses agree with the folder's within the solver's own 3 sigma."""
    got = _solve_encoding(sim, tmp_path / enc, enc)
    if enc in EXACT:
        for g, w in zip(got, folder_results):
            assert np.array_equal(g.t_ab, w.t_ab) and np.array_equal(g.R_ab, w.R_ab)
        return
    if enc == "mono16_be":
        little = _solve_encoding(sim, tmp_path / "mono16", "mono16")
        for g, w in zip(got, little):
            assert np.array_equal(g.t_ab, w.t_ab) and np.array_equal(g.R_ab, w.R_ab)
    for g, w in zip(got, folder_results):
        assert np.linalg.norm(g.t_ab - w.t_ab) < 3 * w.sigma_pos_m, (g.t_ab, w.t_ab, w.sigma_pos_m)


def test_an_odd_encoding_is_that_frames_status_and_the_run_goes_on(sim, folder_rows, tmp_path):
    def odd(bw, rig, k, img, t, fid):
        if rig == "A" and k == 2:  # a depth image in the camera topic
            return bw.msg(
                "sensor_msgs/msg/Image",
                header=bw.header(t, fid),
                height=img.shape[0],
                width=img.shape[1],
                encoding="32FC1",
                step=img.shape[1] * 4,
                data=np.zeros(img.size * 4, np.uint8),
            )
        return None

    write_bag(tmp_path / "o.mcap", sim, override=odd)
    ds = bag_dataset(tmp_path, sim, {"A": "o.mcap", "B": "o.mcap"})
    r = run("solve", ds, "-o", tmp_path / "p.csv", "-j", 1)
    rows = read_rows(tmp_path / "p.csv")
    assert [x["status"] for x in rows] == ["ok", "ok", "unsupported_encoding", "ok", "ok", "ok"]
    assert "32FC1" in rows[2]["detail"] and "o.mcap" in rows[2]["detail"] and "unsupported_encoding: 1" in r.output
    keep = [0, 1, 3, 4, 5]
    assert_same_rows([folder_rows[i] for i in keep], [rows[i] for i in keep])


# ------------------------------------------------------------------ camera_info
def test_camera_info_replaces_the_file_and_a_later_change_is_a_warning(sim, folder_rows, tmp_path):
    write_bag(tmp_path / "c.db3", sim, info_change_at=3)
    ds = bag_dataset(tmp_path, sim, {"A": "c.db3", "B": "c.db3"})
    r = run("solve", ds, "-o", tmp_path / "p.csv", "-j", 1)
    assert "WARNING" in r.output and "3 of 6 camera_info messages differ from the first" in r.output
    assert INFO.format(r="a") in r.output
    assert_same_rows(folder_rows, read_rows(tmp_path / "p.csv"))  # the first message's calibration
    info = run("info", ds).output
    assert f"calibration: {tmp_path / 'c.db3'}: {INFO.format(r='a')} (camera_info)" in info
    assert "differ from the first" in info


# ------------------------------------------------------------------ errors
def test_an_unknown_topic_lists_the_topics_with_types_and_counts(sim, tmp_path):
    write_bag(tmp_path / "u.mcap", sim)
    ds = bag_dataset(tmp_path, sim, {"A": "u.mcap", "B": "u.mcap"})
    text = ds.read_text().replace(TOPIC.format(r="b"), "/rig_b/camera/image_rect", 1)
    ds.write_text(text)
    r = run("solve", ds, "-o", tmp_path / "p.csv", ok=False)
    assert r.exit_code == 1 and "Traceback" not in r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("markercl: error:")
    msg = lines[0]
    assert "rigs.B.image_topic" in msg and "u.mcap" in msg and "'/rig_b/camera/image_rect'" in msg
    assert "/rig_a/camera/image_raw (sensor_msgs/msg/Image, 6 messages)" in msg
    assert "/rig_b/camera/camera_info (sensor_msgs/msg/CameraInfo, 6 messages)" in msg
    # no image_topic at all: the bag's image topics
    ds.write_text(text.replace("    image_topic: /rig_b/camera/image_rect\n", ""))
    msg = run("solve", ds, "-o", tmp_path / "p.csv", ok=False).output
    assert "rigs.B.image_topic: missing" in msg and "/rig_b/camera/image_raw (sensor_msgs/msg/Image" in msg
    assert "CameraInfo" not in msg


def test_bag_keys_that_do_not_fit_are_errors_naming_the_key(sim, tmp_path):
    from markercl.dataset import load_dataset
    from markercl.errors import DatasetError

    write_bag(tmp_path / "k.mcap", sim)
    ds = bag_dataset(tmp_path, sim, {"A": "k.mcap", "B": "k.mcap"})
    base = ds.read_text()
    cases = [
        (f"    camera_info_topic: {INFO.format(r='a')}\n", "rigs.A.camera", "missing"),
        ("    image_topic: /rig_a/camera/image_raw\n", "rigs.A.image_topic", "missing"),
    ]
    for remove, key, what in cases:
        ds.write_text(base.replace(remove, "", 1))
        with pytest.raises(DatasetError, match=f"{key}: {what}"):
            load_dataset(ds)
    ds.write_text(base.replace("  A:\n", f"  A:\n    camera: {sim / 'cam_a.yaml'}\n", 1))
    with pytest.raises(DatasetError, match="camera_info_topic: give either camera"):
        load_dataset(ds)
    ds.write_text(base.replace("  A:\n", f"  A:\n    timestamps: {sim / 'timestamps_a.csv'}\n", 1))
    with pytest.raises(DatasetError, match="rigs.A.timestamps: the frames of a bag are timed"):
        load_dataset(ds)
    ds.write_text(base.replace("image_topic: /rig_b/camera/image_raw", "image_topic: /rig_a/camera/image_raw", 1))
    with pytest.raises(DatasetError, match="rigs.B.image_topic: the same topic as rig A"):
        load_dataset(ds)
    ds.write_text(base.replace("images: k.mcap", f"images: {sim / 'a'}", 1))
    with pytest.raises(DatasetError, match="rigs.A.images: .*/a: a folder without metadata.yaml .* not a ROS 2 bag"):
        load_dataset(ds)
    ds.write_text(
        base.replace("images: k.mcap", f"images: {sim / 'a'}", 1).replace(
            "    image_topic: /rig_a/camera/image_raw\n", "", 1
        )
    )
    with pytest.raises(DatasetError, match="rigs.A.camera_info_topic: is for a ROS bag, but images is not one"):
        load_dataset(ds)


def _long_bag(path: Path, sim: Path, n: int, compress: bool) -> list[int]:
    """``n`` frame pairs cycling through the simulated ones, in many chunks (rosbags closes one at 1 MB)."""
    frames = [(k, f"{k % N:06d}") for k in range(n)]
    return write_bag(path, sim, frames=frames, compress=compress)["A"]


@pytest.mark.parametrize("damage", ["chunk", "cut"])
def test_a_corrupt_bag_gives_the_whole_csv_of_what_was_read_then_one_line(sim, folder_rows, tmp_path, damage):
    """A compressed chunk that no longer decompresses (MCAP zstd), or an MCAP file cut short (the
    recorder died): the frames before the damage are solved and the CSV finished; then one line
    naming the bag and the last good time, exit code 1."""
    from tests.test_rosbag_images import _chunk_data_offset

    bag = tmp_path / "d.mcap"
    stamps = _long_bag(bag, sim, 36, compress=damage == "chunk")
    data = bytearray(bag.read_bytes())
    if damage == "chunk":
        off = _chunk_data_offset(bag, 3)
        data[off : off + 4096] = b"\xff" * 4096
    else:
        data = data[: int(len(data) * 0.55)]
    bag.write_bytes(bytes(data))
    ds = bag_dataset(tmp_path, sim, {"A": "d.mcap", "B": "d.mcap"})
    out = tmp_path / "p.mcap"
    r = run("solve", ds, "-o", out, "-j", 2, ok=False)
    assert r.exit_code == 1
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("markercl: error: ") and str(bag) in last
    assert ("damaged" if damage == "chunk" else "cut short") in last and "last good message received at" in last
    rows = read_rows(tmp_path / "p.csv")  # finished, not .partial
    assert not (tmp_path / "p.csv.partial").exists() and out.is_file()
    assert 3 <= len(rows) < 36 and [x["frame"] for x in rows] == [str(t) for t in stamps[: len(rows)]]
    assert_same_rows([folder_rows[k % N] for k in range(len(rows))], rows)
    t = stamps[len(rows) - 1]
    assert f"the frames up to {t // 10**9}.{t % 10**9:09d} s (header stamp) were read and written" in last
    assert f"frames: {len(rows)}" in r.output  # the summary of what was done comes first


# ------------------------------------------------------------------ resume, poses bag
def test_resume_on_a_bag_and_the_poses_bag(sim, tmp_path):
    """An interrupted run on a bag keeps its rows and poses; --resume continues it (reading the bag
    from the first frame not done) to the rows and poses bag of an uninterrupted run."""
    from markercl.dataset import load_dataset
    from markercl.pipeline import SolveOptions, solve_dataset
    from markercl.ros import read_pose_messages

    write_bag(tmp_path / "r.bag", sim)
    ds = load_dataset(bag_dataset(tmp_path, sim, {"A": "r.bag", "B": "r.bag"}))
    full = tmp_path / "full.mcap"
    solve_dataset(ds, full, options=SolveOptions(workers=1))

    def stop_after_3(done, total):
        if done == 3:
            raise KeyboardInterrupt

    out = tmp_path / "cut.mcap"
    with pytest.raises(KeyboardInterrupt):
        solve_dataset(ds, out, options=SolveOptions(workers=1, chunk=1), progress=stop_after_3)
    assert len(read_rows(tmp_path / "cut.csv.partial")) == 3
    assert len(read_pose_messages(out).stamp_ns) == 3  # the bag of what was done, and its journal
    assert (tmp_path / "cut.mcap.partial").is_file()
    with pytest.raises(Exception, match="--resume"):
        solve_dataset(ds, out, options=SolveOptions(workers=1))
    s = solve_dataset(ds, out, options=SolveOptions(workers=2), resume=True)
    assert s.resumed == 3 and s.n_frames == N and s.bag == out
    assert_same_rows(read_rows(tmp_path / "full.csv"), read_rows(tmp_path / "cut.csv"), cols=SAME_COLS + ("frame",))
    a, b = read_pose_messages(full), read_pose_messages(out)
    assert np.array_equal(a.stamp_ns, b.stamp_ns) and len(a.stamp_ns) == N
    assert np.array_equal(a.t_ab, b.t_ab) and np.array_equal(a.covariance, b.covariance)
    # resuming the finished run again does nothing and keeps every pose in the bag
    s = solve_dataset(ds, out, options=SolveOptions(workers=1), resume=True)
    assert s.resumed == N and np.array_equal(read_pose_messages(out).t_ab, a.t_ab)


def test_poses_bag_from_solve_and_evaluate_it(sim, folder_rows, tmp_path):
    """`solve --out poses.mcap`: every row in the CSV beside it, a PoseWithCovarianceStamped per ok
    row stamped with the images' stamps; evaluating the bag gives the metrics of the CSV."""
    from markercl.ros import read_pose_messages

    write_bag(tmp_path / "rec.mcap", sim)
    ds = bag_dataset(tmp_path, sim, {"A": "rec.mcap", "B": "rec.mcap"})
    out = tmp_path / "poses.mcap"
    r = run("solve", ds, "-o", out, "--pose-topic", "/rel/pose", "--frame-id", "cam_a", "-j", 1)
    assert f"poses bag: {out}: 6 poses on /rel/pose" in r.output
    rows = read_rows(tmp_path / "poses.csv")
    pm = read_pose_messages(out, "/rel/pose")
    assert pm.frame_id == "cam_a" and [str(t) for t in pm.stamp_ns] == [x["frame"] for x in rows]
    assert np.allclose(pm.t_ab, [[float(x[c]) for c in "xyz"] for x in rows], atol=1e-11, rtol=0)
    info = run("info", out).output
    assert "/rel/pose" in info and "geometry_msgs/msg/PoseWithCovarianceStamped" in info
    m = {}
    for name, poses in (("csv", tmp_path / "poses.csv"), ("bag", out)):
        # the images are stamped T0 + the simulator's times, the mocap CSV is not: its clock offset
        run("evaluate", poses, sim / "mocap.csv", "--body-b", "RigB", "--pose-topic", "/rel/pose", "--out",
            tmp_path / name, "--no-plots", "--time-offset", -T0 * 1e-9)  # fmt: skip
        m[name] = json.loads((tmp_path / name / "metrics.json").read_text())
    assert m["bag"]["n_frames"] == m["csv"]["n_frames"] == N
    for k in ("mean", "median", "rmse", "max"):
        assert m["bag"]["position_error_mm"][k] == pytest.approx(m["csv"]["position_error_mm"][k], rel=1e-7)
        assert m["bag"]["orientation_error_deg"][k] == pytest.approx(m["csv"]["orientation_error_deg"][k], rel=1e-7)
    # an existing poses bag is not replaced without --overwrite (checked before any work)
    r = run("solve", ds, "-o", out, ok=False)
    assert r.exit_code == 1 and "exists" in r.output
    r = run("solve", ds, "-o", out, "--format", "tum", ok=False)
    assert r.exit_code == 2 and "leave out --format tum" in r.output


# ------------------------------------------------------------------ evaluate against bag topics
def _mocap_bag(path: Path, sim: Path) -> None:
    """Rig B's mocap as PoseStamped, TransformStamped, Odometry and /tf, rig A's as PoseStamped."""
    from markercl.io.mocap import read_mocap
    from markercl.ros import BagWriter

    trs = {b: read_mocap(sim / "mocap.csv", b) for b in ("RigA", "RigB")}
    with BagWriter(path, overwrite=True) as bw:
        ev = []
        for body, tr in trs.items():
            for t, p, q in zip(tr.time_s, tr.t_w_body, tr.quat_xyzw):
                ev.append((int(round(t * 1e9)), body, p, q))
        for t, body, p, q in sorted(ev, key=lambda e: e[0]):
            point = bw.msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2]))
            quat = bw.msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))
            vec = bw.msg("geometry_msgs/msg/Vector3", x=float(p[0]), y=float(p[1]), z=float(p[2]))
            pose = bw.msg("geometry_msgs/msg/Pose", position=point, orientation=quat)
            hdr = bw.header(t, "world")
            bw.write(f"/vrpn/{body}/pose", t, bw.msg("geometry_msgs/msg/PoseStamped", header=hdr, pose=pose))
            if body != "RigB":
                continue
            tf = bw.msg(
                "geometry_msgs/msg/TransformStamped",
                header=hdr,
                child_frame_id="RigB",
                transform=bw.msg("geometry_msgs/msg/Transform", translation=vec, rotation=quat),
            )
            bw.write("/vicon/RigB/RigB", t, tf)
            pwc = bw.msg("geometry_msgs/msg/PoseWithCovariance", pose=pose)
            bw.write("/odom/RigB", t, bw.msg("nav_msgs/msg/Odometry", header=hdr, child_frame_id="RigB", pose=pwc))
            bw.write("/tf", t, bw.msg("tf2_msgs/msg/TFMessage", transforms=[tf]))


def test_evaluate_against_bag_topics_gives_the_metrics_of_the_motive_csv(sim, folder_rows, tmp_path):
    bag = tmp_path / "mocap.bag"
    _mocap_bag(bag, sim)
    poses = sim / "folder.csv"
    run("evaluate", poses, sim / "mocap.csv", "--body-b", "RigB", "--out", tmp_path / "ref", "--no-plots")
    ref = json.loads((tmp_path / "ref" / "metrics.json").read_text())
    assert ref["n_frames"] == N
    for body in ("/vrpn/RigB/pose", "/vicon/RigB/RigB", "/odom/RigB", "tf:RigB", "tf:world/RigB"):
        d = tmp_path / body.replace("/", "_").replace(":", "_")
        run("evaluate", poses, bag, "--body-b", body, "--out", d, "--no-plots")
        m = json.loads((d / "metrics.json").read_text())
        assert m["n_frames"] == N and m["body_b"] == body.split(":")[-1].split("/")[-1] or m["body_b"] == body
        for k in ("mean", "median", "rmse", "max"):
            assert m["position_error_mm"][k] == pytest.approx(ref["position_error_mm"][k], rel=1e-9), body
            assert m["orientation_error_deg"][k] == pytest.approx(ref["orientation_error_deg"][k], rel=1e-9), body
    # rig A tracked too: a bag body for each rig
    run("evaluate", poses, sim / "mocap.csv", "--body-b", "RigB", "--body-a", "RigA", "--out", tmp_path / "refa",
        "--no-plots")  # fmt: skip
    run("evaluate", poses, bag, "--body-b", "tf:RigB", "--body-a", "/vrpn/RigA/pose", "--out", tmp_path / "baga",
        "--no-plots")  # fmt: skip
    ra, ba = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("refa", "baga"))
    assert ba["position_error_mm"]["rmse"] == pytest.approx(ra["position_error_mm"]["rmse"], rel=1e-9)
    # no body, an unknown body: the bodies there are
    for args, want in (((), "name rig B's body with --body-b"), (("--body-b", "/vrpn/RigC/pose"), "no topic")):
        r = run("evaluate", poses, bag, *args, "--out", tmp_path / "x", ok=False)
        assert r.exit_code == 1 and want in r.output and "/odom/RigB" in r.output and "tf:RigB" in r.output


# ------------------------------------------------------------------ detect, info, simulate --bag
def test_detect_on_a_bag_gives_the_centroids_of_the_folders(sim, tmp_path):
    write_bag(tmp_path / "d.mcap", sim)
    ds = bag_dataset(tmp_path, sim, {"A": "d.mcap", "B": "d.mcap"})
    run("detect", sim, "-o", tmp_path / "f.csv", "-j", 1, "-q")
    run("detect", ds, "-o", tmp_path / "b.csv", "-j", 2, "-q")
    f, b = read_rows(tmp_path / "f.csv"), read_rows(tmp_path / "b.csv")
    assert len(f) == len(b) == 4 * N
    stamps = [str(stamp_of(t)) for t in sim_times(sim, "A").values()]
    assert sorted({x["frame"] for x in b}) == stamps
    assert_same_rows(f, b, cols=[c for c in f[0] if c != "frame"])
    # and solve --centroids on the bag's centroids gives the rows of the folder's
    run("solve", ds, "--centroids", tmp_path / "b.csv", "-o", tmp_path / "pb.csv", "-q")
    run("solve", sim, "--centroids", tmp_path / "f.csv", "-o", tmp_path / "pf.csv", "-q")
    assert_same_rows(read_rows(tmp_path / "pf.csv"), read_rows(tmp_path / "pb.csv"), cols=POSE_COLS)


def test_info_of_a_bag_lists_topics_types_counts_rates_and_span(sim, tmp_path):
    write_bag(tmp_path / "i.bag", sim)
    out = run("info", tmp_path / "i.bag").output
    assert "ROS 1 bag, 24 messages" in out
    assert "/rig_a/camera/image_raw" in out and "sensor_msgs/msg/Image" in out and "1.00 Hz" in out
    assert "5.000 s" in out  # six frames one second apart
    r = run("info", tmp_path / "nothing.mcap", ok=False)
    assert r.exit_code == 1 and "nothing.mcap: not found" in r.output


def test_simulate_bag_then_solve_and_evaluate_the_whole_loop(tmp_path):
    out = tmp_path / "sim"
    run("simulate", out, "-n", 4, "--resolution", "320x240", "--seed", 2, "--bag", "-q")
    assert (out / "recording.mcap").is_file() and (out / "dataset_bag.yaml").is_file()
    run("solve", out, "-o", tmp_path / "f.csv", "-q", "-j", 1)
    run("solve", out / "dataset_bag.yaml", "-o", tmp_path / "b.mcap", "-q", "-j", 1)
    assert_same_rows(read_rows(tmp_path / "f.csv"), read_rows(tmp_path / "b.csv"))
    r = run("evaluate", tmp_path / "b.csv", out / "groundtruth_bag.csv", "--align", "none", "--out",
            tmp_path / "ev", "--no-plots")  # fmt: skip
    assert "evaluated 4 of 4 frames" in r.output
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert m["position_error_mm"]["max"] < 50  # the simulator's noise at 3.5-6.5 m, 320x240 images
    info = run("info", out / "dataset_bag.yaml").output
    assert "image_raw, 320x240" in info and "4 frames by timestamp, 4 with both images" in info


# ------------------------------------------------------------------ --sequence on a bag
@pytest.fixture(scope="module")
def seq_sim(tmp_path_factory) -> Path:
    from markercl.sim.bag import write_simulation_bag
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    out = tmp_path_factory.mktemp("bagseq") / "sim"
    cfg = SimConfig(
        frames=16,
        seed=6,  # the first frame has one LED: no track yet, no pose, not in the poses bag
        width=320,
        height=240,
        motion="smooth",
        fps=15.0,
        camera_offset_ms=20.0,
        occlude=0.3,
        drop_prob=0.1,
    )
    simulate_dataset(out, cfg)
    write_simulation_bag(out, out / "recording.db3")
    return out


def test_sequence_on_a_bag_uses_each_images_own_stamp(seq_sim, tmp_path):
    """Unsynchronised cameras (B 20 ms after A) and hidden LEDs: --sequence from the bag places every
    image at its own header stamp, as the folder run places it at its timestamps file's time, and
    gives the same rows (to the rounding of the times to nanoseconds); the partial rows go into the
    poses bag, the rows without a pose do not."""
    from markercl.ros import read_pose_messages

    run("solve", seq_sim, "--sequence", "-o", tmp_path / "f.csv", "-q", "-j", 1)
    r = run("solve", seq_sim / "dataset_bag.yaml", "--sequence", "-o", tmp_path / "b.mcap", "-j", 2)
    assert "pairing skew median 20.000 ms, max 20.000 ms" in r.output
    f, b = read_rows(tmp_path / "f.csv"), read_rows(tmp_path / "b.csv")
    statuses = [x["status"] for x in f]
    assert [x["status"] for x in b] == statuses and "partial" in statuses and "ok" in statuses
    assert [x["n_leds"] for x in b] == [x["n_leds"] for x in f]
    for x, y in zip(f, b):
        assert y["skew_s"] == "0.02"
        if x["x"]:
            for c in ("x", "y", "z", "qx", "qy", "qz", "qw"):
                assert abs(float(x[c]) - float(y[c])) < 1e-8, (c, x, y)
    pm = read_pose_messages(tmp_path / "b.mcap")
    in_bag = [x["frame"] for x in b if x["status"] in ("ok", "partial") and x["x"]]
    assert [str(t) for t in pm.stamp_ns] == in_bag and len(in_bag) < len(b) and b[0]["status"] == "one_led"
    assert f"{len(in_bag)} poses on /markercl/pose (not in the bag: {len(b) - len(in_bag)}" in r.output
    # evaluate the CSV beside the bag against the bag's mocap (named by the bag's dataset.yaml):
    # ok and partial rows apart, the alignment fitted on the ok rows
    ev = run("evaluate", tmp_path / "b.csv", seq_sim / "dataset_bag.yaml", "--align", "umeyama", "--out",
             tmp_path / "ev", "--no-plots").output  # fmt: skip
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    n_ok, n_partial = (m["by_status"][k]["n_frames"] for k in ("ok", "partial"))
    assert 0 < n_ok <= statuses.count("ok") and 0 < n_partial <= statuses.count("partial")
    assert m["n_frames"] == n_ok + n_partial and m["alignment_fitted_on"] == ["ok"]
    assert f"partial ({n_partial} frames)" in ev
