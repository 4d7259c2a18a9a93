"""ROS bags (markercl.ros): camera_info, mocap bodies, the poses bag and its covariance, the
simulated dataset as a bag. Bags are written with rosbags' own writers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags")

from markercl.camera import Camera  # noqa: E402
from markercl.errors import CalibrationError, MocapFormatError  # noqa: E402
from markercl.geometry import matrix_from_quat_xyzw, so3_exp, so3_log  # noqa: E402
from markercl.io.calibration import load_camera, save_camera  # noqa: E402
from markercl.io.mocap import read_mocap  # noqa: E402
from markercl.ros import (  # noqa: E402
    BagError,
    BagWriter,
    PoseBagWriter,
    camera_info_message,
    covariance_from_ros,
    covariance_to_ros,
    list_bag_bodies,
    open_bag,
    read_bag_trajectory,
    read_camera_info,
    read_pose_messages,
    read_poses_bag,
)

FORMATS = (".bag", ".db3", ".mcap")
T0 = 1_712_345_678_000_000_000


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    out = tmp_path_factory.mktemp("rosbag_data") / "sim"
    simulate_dataset(out, SimConfig(frames=5, seed=4, width=320, height=240, mocap_dropout=0.02))
    return out


def _same_camera(a: Camera, b: Camera) -> None:
    assert a.model == b.model and a.size == b.size
    assert np.array_equal(a.K, b.K) and np.array_equal(a.dist, b.dist)


# ------------------------------------------------------------------------------ camera_info
CAMERAS = [
    Camera(
        K=[[612.5, 0, 320.25], [0, 611.0, 240.5], [0, 0, 1]],
        dist=[-0.21, 0.05, 1e-3, -2e-4, 0.01],
        width=640,
        height=480,
    ),
    Camera(
        K=[[500, 0, 321], [0, 501, 239], [0, 0, 1]],
        dist=[0.1, -0.02, 1e-4, 2e-4, 0.001, 0.2, -0.01, 0.003],
        width=640,
        height=480,
    ),
    Camera(
        K=[[300, 0, 400], [0, 300, 300], [0, 0, 1]],
        dist=[0.01, -0.002, 3e-4, -1e-5],
        model="fisheye",
        width=800,
        height=600,
    ),
]


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("k", range(len(CAMERAS)))
def test_camera_info_gives_the_camera_of_the_calibration_file(tmp_path, ext, k):
    """plumb_bob, rational_polynomial and equidistant: the camera_info topic and the ROS calibration
    file of the same values give the same Camera."""
    cam = CAMERAS[k]
    yml = save_camera(cam, tmp_path / "cam.yaml", "ros")
    from_file = load_camera(yml)
    bag = tmp_path / f"c{ext}"
    with BagWriter(bag) as bw:
        for i in range(3):
            t = T0 + i * 10**8
            bw.write("/cam/camera_info", t, camera_info_message(bw, from_file, t, "cam"))
    got = read_camera_info(bag, "/cam/camera_info", name="A")
    _same_camera(got.camera, from_file)
    assert got.n_messages == 3 and got.n_differ == 0 and got.warning == "" and got.stamp_ns == T0
    assert got.camera.name == "A"


def test_simulated_camera_info_matches_the_simulators_calibration(sim):
    from markercl.sim.bag import write_simulation_bag

    res = write_simulation_bag(sim, sim / "c.mcap", overwrite=True)
    for rig in ("a", "b"):
        got = read_camera_info(res.bag, f"/rig_{rig}/camera/camera_info").camera
        _same_camera(got, load_camera(sim / f"cam_{rig}.yaml"))


def test_camera_info_binning_roi_rectified_changes_and_errors(tmp_path):
    cam = CAMERAS[0]
    bag = tmp_path / "ci.mcap"
    with BagWriter(bag) as bw:
        m = camera_info_message(bw, cam, T0)
        m.binning_x = m.binning_y = 2
        bw.write("/binned", T0, m)
        m = camera_info_message(bw, cam, T0)
        m.roi.x_offset, m.roi.y_offset, m.roi.width, m.roi.height = 100, 40, 320, 240
        bw.write("/roi", T0, m)
        bw.write("/changes", T0, camera_info_message(bw, cam, T0))
        for i in (1, 2):
            m = camera_info_message(bw, cam, T0 + i)
            m.k[0] = 700.0 + i  # recalibrated during the recording
            bw.write("/changes", T0 + i, m)
        m = camera_info_message(bw, cam, T0)
        m.k[:] = 0.0
        bw.write("/uncalibrated", T0, m)
        m = camera_info_message(bw, cam, T0)
        m.distortion_model = "double_sphere"
        bw.write("/unknown_model", T0, m)
        bw.write("/image", T0, bw.msg("std_msgs/msg/String", data="not a camera_info"))
    b = read_camera_info(bag, "/binned").camera
    assert b.size == (320, 240) and b.fx == pytest.approx(cam.fx / 2) and b.cx == pytest.approx(cam.cx / 2)
    assert np.array_equal(b.dist, cam.dist)
    r = read_camera_info(bag, "/roi").camera
    assert r.size == (320, 240) and r.cx == pytest.approx(cam.cx - 100) and r.cy == pytest.approx(cam.cy - 40)
    rect = read_camera_info(bag, "/roi", rectified=True).camera
    assert rect.dist.size == 0
    ch = read_camera_info(bag, "/changes")
    assert ch.n_messages == 3 and ch.n_differ == 2 and ch.first_differ_ns == T0 + 1
    assert "2 of 3 camera_info messages differ" in ch.warning and "first" in ch.warning
    _same_camera(ch.camera, load_camera(save_camera(cam, tmp_path / "c.yaml", "ros")))
    assert read_camera_info(bag, "/changes", check=False).n_messages == 1
    with pytest.raises(CalibrationError, match="not calibrated"):
        read_camera_info(bag, "/uncalibrated")
    with pytest.raises(CalibrationError, match="double_sphere"):
        read_camera_info(bag, "/unknown_model")
    with pytest.raises(BagError, match="std_msgs/msg/String.*expected sensor_msgs/msg/CameraInfo"):
        read_camera_info(bag, "/image")
    with pytest.raises(
        BagError, match=r"no camera_info topic '/cam/camera_info'.*/binned \(sensor_msgs/msg/CameraInfo"
    ):
        read_camera_info(bag, "/cam/camera_info")


# ------------------------------------------------------------------------------ mocap
def _pose(bw, t, p, q):
    return bw.msg(
        "geometry_msgs/msg/Pose",
        position=bw.msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=bw.msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
    )


def _transform(bw, t, p, q, parent, child):
    tr = bw.msg(
        "geometry_msgs/msg/Transform",
        translation=bw.msg("geometry_msgs/msg/Vector3", x=float(p[0]), y=float(p[1]), z=float(p[2])),
        rotation=bw.msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
    )
    return bw.msg("geometry_msgs/msg/TransformStamped", header=bw.header(t, parent), child_frame_id=child, transform=tr)


def _mocap_bag(path: Path, truth, other) -> None:
    """The body as every message type a mocap driver publishes, plus another body in tf, and a
    lost sample (NaN position; zero quaternion) on each pose topic."""
    with BagWriter(path) as bw:
        for k, (t, p, q) in enumerate(zip(truth.time_s, truth.t_w_body, truth.quat_xyzw)):
            ns = int(round(t * 1e9))
            h = lambda ns=ns: bw.header(ns, "world")  # noqa: E731
            bw.write(
                "/vrpn/RigB/pose", ns, bw.msg("geometry_msgs/msg/PoseStamped", header=h(), pose=_pose(bw, ns, p, q))
            )
            bw.write("/vicon/RigB/RigB", ns, _transform(bw, ns, p, q, "world", "RigB"))
            pwc = bw.msg("geometry_msgs/msg/PoseWithCovariance", pose=_pose(bw, ns, p, q), covariance=np.zeros(36))
            twc = bw.msg(
                "geometry_msgs/msg/TwistWithCovariance",
                twist=bw.msg("geometry_msgs/msg/Twist"),
                covariance=np.zeros(36),
            )
            odom = bw.msg("nav_msgs/msg/Odometry", header=h(), child_frame_id="RigB", pose=pwc, twist=twc)
            bw.write("/odom/RigB", ns, odom)
            op, oq = other.t_w_body[k % len(other)], other.quat_xyzw[k % len(other)]
            tf = bw.msg(
                "tf2_msgs/msg/TFMessage",
                transforms=[_transform(bw, ns, op, oq, "world", "RigA"), _transform(bw, ns, p, q, "/world", "/RigB")],
            )
            bw.write("/tf", ns, tf)
            pt = bw.msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2]))
            bw.write("/markers/RigB", ns, bw.msg("geometry_msgs/msg/PointStamped", header=h(), point=pt))
        ns = int(round((truth.time_s[-1] + 0.5) * 1e9))
        lost = bw.msg(
            "geometry_msgs/msg/PoseStamped",
            header=bw.header(ns, "world"),
            pose=_pose(bw, ns, [np.nan] * 3, [0, 0, 0, 1]),
        )
        bw.write("/vrpn/RigB/pose", ns, lost)
        zero_q = bw.msg(
            "geometry_msgs/msg/PoseStamped", header=bw.header(ns, "world"), pose=_pose(bw, ns, [1, 2, 3], [0, 0, 0, 0])
        )
        bw.write("/odom_like/RigB", ns, zero_q)
        bw.write("/chatter", ns, bw.msg("std_msgs/msg/String", data="hello"))


@pytest.mark.parametrize("ext", FORMATS)
def test_pose_topics_and_tf_give_the_trajectory_of_the_source(sim, tmp_path, ext):
    truth = read_mocap(sim / "mocap.csv", "RigB")
    other = read_mocap(sim / "mocap.csv", "RigA")
    bag = tmp_path / f"m{ext}"
    _mocap_bag(bag, truth, other)
    t_expected = np.round(truth.time_s * 1e9) * 1e-9
    for body in ("/vrpn/RigB/pose", "/vicon/RigB/RigB", "/odom/RigB", "tf:RigB", "tf:world/RigB"):
        tr = read_bag_trajectory(bag, body)
        assert len(tr) == len(truth), body
        assert np.max(np.abs(tr.time_s - t_expected)) < 1e-9, body
        assert np.array_equal(tr.t_w_body, truth.t_w_body), body
        assert np.allclose(tr.quat_xyzw, truth.quat_xyzw, atol=1e-15, rtol=0), body
        assert tr.has_orientation and "world" in tr.reference
    assert read_bag_trajectory(bag, "/vrpn/RigB/pose").n_untracked == 1  # the NaN sample
    a = read_bag_trajectory(bag, "tf:RigA")
    assert np.array_equal(a.t_w_body, np.array([other.t_w_body[k % len(other)] for k in range(len(truth))]))
    pts = read_bag_trajectory(bag, "/markers/RigB")
    assert not pts.has_orientation and np.array_equal(pts.t_w_body, truth.t_w_body)
    with pytest.raises(MocapFormatError, match="no tracked sample"):
        read_bag_trajectory(bag, "/odom_like/RigB")  # a zero quaternion is a lost sample


def test_unknown_body_lists_the_pose_topics_and_tf_frames(sim, tmp_path):
    truth = read_mocap(sim / "mocap.csv", "RigB")
    bag = tmp_path / "m.mcap"
    _mocap_bag(bag, truth, truth)
    bodies = list_bag_bodies(bag)
    assert "tf:RigA" in bodies and "tf:RigB" in bodies and "/vrpn/RigB/pose" in bodies and "/chatter" not in bodies
    for body, why in (
        ("/vrpn/RigC/pose", "no topic"),
        ("tf:RigC", "no child frame 'RigC'"),
        ("/chatter", "not a pose"),
    ):
        with pytest.raises(MocapFormatError) as e:
            read_bag_trajectory(bag, body)
        msg = str(e.value)
        assert why in msg and str(bag) in msg and "/vicon/RigB/RigB" in msg and "tf:RigA" in msg, msg


def test_evaluation_metrics_from_a_bag_body_equal_those_from_the_motive_csv(sim):
    """The simulator's mocap as PoseStamped in a bag is the same trajectory as its Motive CSV, and
    evaluating the poses of the bag run against either gives the same errors."""
    from markercl.evaluation.pipeline import evaluate
    from markercl.io.poses import read_poses
    from markercl.sim.bag import write_simulation_bag

    res = write_simulation_bag(sim, sim / "m.mcap", overwrite=True)
    doc = yaml.safe_load(res.dataset_yaml.read_text())
    trs = {}
    for rig, body in (("A", "RigA"), ("B", "RigB")):
        csv_tr = read_mocap(sim / "mocap.csv", body)
        bag_tr = read_bag_trajectory(res.bag, doc["rigs"][rig]["mocap_body"])
        assert np.max(np.abs(bag_tr.time_s - csv_tr.time_s)) < 1e-9
        assert np.array_equal(bag_tr.t_w_body, csv_tr.t_w_body)
        assert np.allclose(bag_tr.quat_xyzw, csv_tr.quat_xyzw, atol=1e-15, rtol=0)  # renormalised once more
        trs[rig] = (csv_tr, bag_tr)
    poses = read_poses(res.groundtruth)  # the true poses, named as a bag run names its frames
    e_csv = evaluate(poses, trs["B"][0])
    e_bag = evaluate(poses, trs["B"][1])
    assert e_bag.frame == e_csv.frame and len(e_bag.frame) == len(poses)
    assert np.allclose(e_bag.position_error_m, e_csv.position_error_m, atol=1e-9, rtol=0)
    assert np.allclose(e_bag.orientation_error_rad, e_csv.orientation_error_rad, atol=1e-9, rtol=0)


# ------------------------------------------------------------------------------ poses out
@dataclass
class Row:
    frame: str
    status: str
    timestamp: float | None
    R_ab: np.ndarray | None
    t_ab: np.ndarray | None
    covariance: np.ndarray | None


def _random_cov(rng) -> np.ndarray:
    """A non-diagonal SPD covariance of (dtheta, dt) with a strong rotation-translation coupling."""
    A = rng.normal(size=(6, 6)) * np.array([2e-3, 2e-3, 1e-3, 5e-3, 5e-3, 2e-2])[:, None]
    C = A @ A.T + np.diag([1e-7] * 3 + [1e-6] * 3)
    return C


def _rows(rng, n=6):
    rows = []
    for k in range(n):
        R = so3_exp(rng.normal(size=3))
        t = rng.normal(size=3) * 3
        stamp = T0 + k * 66_666_667
        rows.append(Row(str(stamp), "ok", stamp * 1e-9, R, t, _random_cov(rng)))
    rows[2] = Row("000123", "ok", 12.5, rows[2].R_ab, rows[2].t_ab, rows[2].covariance)  # a folder frame name
    rows.append(Row("x1", "no_led", 1.0, None, None, None))
    rows.append(Row("x2", "ill_conditioned", 2.0, so3_exp([0.1, 0, 0]), np.ones(3), _random_cov(rng)))
    rows.append(Row("x3", "ok", None, so3_exp([0.1, 0, 0]), np.ones(3), _random_cov(rng)))  # no timestamp
    return rows


@pytest.mark.parametrize("ext", FORMATS)
def test_pose_bag_round_trip_with_covariance_in_ros_order(tmp_path, rng, ext):
    rows = _rows(rng)
    out = tmp_path / f"poses{ext}"
    with PoseBagWriter(out, frame_id="cam_a") as w:
        for r in rows:
            w.write(r)
    assert out.is_file() and not w.journal.exists()
    assert w.written == 6 and w.skipped == {"no pose": 1, "ill_conditioned": 1, "no timestamp": 1}
    pm = read_pose_messages(out)
    ok = sorted(rows[:6], key=lambda r: int(r.frame) if r.frame.isdigit() and len(r.frame) > 6 else 12_500_000_000)
    assert pm.frame_id == "cam_a" and len(pm.stamp_ns) == 6
    stamps = [int(r.frame) if len(r.frame) > 6 else 12_500_000_000 for r in ok]
    assert pm.stamp_ns.tolist() == stamps  # exact: the frame names are the stamps
    for k, r in enumerate(ok):
        assert np.array_equal(pm.t_ab[k], r.t_ab)
        assert np.allclose(matrix_from_quat_xyzw(pm.quat_xyzw[k]), r.R_ab, atol=1e-15)
        assert np.array_equal(pm.covariance[k], r.covariance)  # markercl order back, exactly
    # the message itself holds ROS order: x y z first
    with open_bag(out) as bag:
        conn = bag.connections("/markercl/pose")
        raw = next(bag.messages(conn))[2]
        m = bag.deserialize(raw, conn[0].msgtype)
    c_ros = np.asarray(m.pose.covariance).reshape(6, 6)
    assert np.array_equal(c_ros[:3, :3], ok[0].covariance[3:, 3:]) and np.array_equal(
        c_ros[3:, 3:], ok[0].covariance[:3, :3]
    )
    assert np.array_equal(c_ros[:3, 3:], ok[0].covariance[3:, :3])
    assert m.header.stamp.sec == stamps[0] // 10**9 and m.header.stamp.nanosec == stamps[0] % 10**9
    tab = read_poses_bag(out)
    assert tab.frame == [str(s) for s in stamps] and np.all(tab.ok)
    assert float(tab.columns["sigma_pos_m"][0]) == pytest.approx(np.sqrt(np.trace(ok[0].covariance[3:, 3:])), rel=1e-5)


def test_ros_covariance_is_the_left_perturbation_in_the_header_frame(rng):
    """Sample markercl's perturbation with its covariance, measure the perturbed poses the ROS way
    (dt = t' - t and the rotation about the header frame's fixed axes, log(R' R^T)), and compare the
    sample covariance with the converted one (whitened: identity within sampling error)."""
    R, t = so3_exp([0.4, -1.1, 0.7]), np.array([0.5, -0.2, 4.0])
    C = _random_cov(rng)
    d = rng.multivariate_normal(np.zeros(6), C, size=40000)
    R2 = so3_exp(d[:, :3]) @ R  # markercl: R_true = exp([dtheta]x) R_ab, t_true = t_ab + dt
    t2 = t + d[:, 3:]
    ros = np.hstack([t2 - t, so3_log(R2 @ R.T)])  # ROS order: x y z, rotation about fixed X Y Z
    C_ros = covariance_to_ros(C)
    L = np.linalg.cholesky(C_ros)
    W = np.linalg.solve(L, ros.T).T
    assert np.max(np.abs(np.cov(W.T) - np.eye(6))) < 0.05
    # the body-frame reading, log(R^T R'), or no block swap, would not match
    body = np.hstack([t2 - t, so3_log(R.T @ R2)])
    Wb = np.linalg.solve(L, body.T).T
    assert np.max(np.abs(np.cov(Wb.T) - np.eye(6))) > 0.2
    Wn = np.linalg.solve(np.linalg.cholesky(C), ros.T).T
    assert np.max(np.abs(np.cov(Wn.T) - np.eye(6))) > 0.2
    assert np.array_equal(covariance_from_ros(C_ros), C)


def test_pose_bag_survives_an_interrupted_run_and_resumes(tmp_path, rng):
    rows = [r for r in _rows(rng) if r.status == "ok" and r.timestamp is not None]
    out = tmp_path / "p.mcap"
    w = PoseBagWriter(out)
    for r in rows[:3]:
        w.write(r)
    # the process dies here: the journal holds every pose written so far, flushed
    del w
    journal = out.with_name(out.name + ".partial")
    assert journal.is_file() and not out.exists()
    with open(journal, "a") as f:
        f.write("12345,torn")  # a torn last line of a killed process
    with PoseBagWriter(out, resume=True) as w2:
        assert w2.written == 3
        for r in rows:  # a resumed run offers every frame again; those done are not written twice
            w2.write(r)
    pm = read_pose_messages(out)
    assert len(pm.stamp_ns) == len(rows) and len(set(pm.stamp_ns.tolist())) == len(rows)
    # an exception inside the block still leaves a bag of what was written, and the journal
    out2 = tmp_path / "q.bag"
    with pytest.raises(KeyboardInterrupt):
        with PoseBagWriter(out2) as w3:
            w3.write(rows[0])
            raise KeyboardInterrupt
    assert len(read_pose_messages(out2).stamp_ns) == 1 and out2.with_name("q.bag.partial").is_file()
    with pytest.raises(BagError, match="no pose topic '/other'.*/markercl/pose"):
        read_pose_messages(out2, "/other")


def test_pose_bag_rejects_other_suffixes(tmp_path):
    with pytest.raises(BagError, match=r"\.mcap or \.db3"):
        PoseBagWriter(tmp_path / "poses.csv")


# ------------------------------------------------------------------------------ the simulated bag
def test_simulated_dataset_as_one_bag(sim):
    from markercl.io.poses import read_poses
    from markercl.ros import bag_topics, iter_images
    from markercl.sim.bag import write_simulation_bag

    res = write_simulation_bag(sim, sim / "recording.mcap", overwrite=True)
    doc = yaml.safe_load(res.dataset_yaml.read_text())
    a, b = doc["rigs"]["A"], doc["rigs"]["B"]
    assert a["images"] == b["images"] == "recording.mcap" == doc["mocap"]
    assert a["image_topic"] == "/rig_a/camera/image_raw" and b["camera_info_topic"] == "/rig_b/camera/camera_info"
    assert a["markers"] == yaml.safe_load((sim / "dataset.yaml").read_text())["rigs"]["A"]["markers"]
    assert doc["pairing"]["by"] == "timestamp" and "camera" not in a
    topics = {t.name: t for t in bag_topics(res.bag).topics}
    assert topics["/rig_a/camera/image_raw"].count == 5 and topics["/rig_b/camera/camera_info"].count == 5
    assert topics["/mocap/RigB/pose"].msgtype == "geometry_msgs/msg/PoseStamped"
    frames = list(iter_images(res.bag, a["image_topic"]))
    gt = read_poses(res.groundtruth)
    assert gt.frame == [f.name for f in frames]
    import cv2

    for k, f in enumerate(frames):
        assert f.image.dtype == np.uint8 and f.image.ndim == 2  # mono8
        assert np.array_equal(f.image, cv2.imread(str(sim / "a" / f"{k:06d}.png"), cv2.IMREAD_UNCHANGED))
        assert f.timestamp == pytest.approx(gt.timestamp[k], abs=1e-9)
