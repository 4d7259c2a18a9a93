"""A simulated dataset as one ROS 2 bag (``markercl simulate OUT --bag``).

:func:`write_simulation_bag` converts what :func:`markercl.sim.dataset.simulate_dataset` wrote
into a bag a ROS user would have recorded, plus its ``dataset.yaml``::

    OUT/recording.mcap            the bag (or .db3 / .bag by the name given)
        /rig_a/camera/image_raw       sensor_msgs/Image, mono8 (mono16 / bgr8 for 16-bit or colour
                                      simulations), header.stamp = the frame's camera time
        /rig_a/camera/camera_info     sensor_msgs/CameraInfo, one per image (as camera drivers do)
        /rig_b/camera/...             the same for rig B
        /mocap/RigA/pose, /mocap/RigB/pose   geometry_msgs/PoseStamped (frame_id "world"), the
                                      tracked samples of mocap.csv, header.stamp = mocap time
    OUT/dataset_bag.yaml          rigs with images/image_topic/camera_info_topic (docs/ros.md)
    OUT/groundtruth_bag.csv       groundtruth.csv with the frames named as a bag run names them
                                  (the image stamps in nanoseconds)

Receive times (the bag's own time) equal the header stamps. The mocap stamps stay on the mocap
clock (``t_mocap = t_camera + mocap_time_offset``), so ``markercl evaluate --time-offset`` means
the same for the bag as for the folder. Images are read back from the folder, so the bag holds
exactly the pixels of the PNG files.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from markercl.errors import DatasetError

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import Any

    from markercl.ros._bag import BagWriter

__all__ = ["write_simulation_bag", "SimBagResult", "image_message", "IMAGE_TOPIC", "CAMERA_INFO_TOPIC", "MOCAP_TOPIC"]

IMAGE_TOPIC = "/rig_{rig}/camera/image_raw"
CAMERA_INFO_TOPIC = "/rig_{rig}/camera/camera_info"
MOCAP_TOPIC = "/mocap/{body}/pose"


@dataclass(frozen=True)
class SimBagResult:
    """What :func:`write_simulation_bag` wrote."""

    bag: Path
    dataset_yaml: Path
    groundtruth: Path
    frames: int
    mocap_messages: int
    bytes_written: int

    def summary(self) -> str:
        """One line: the bag, its frame pairs and mocap poses, its size and the dataset file."""
        return (
            f"{self.bag}: {self.frames} frame pairs, {self.mocap_messages} mocap poses, "
            f"{self.bytes_written / 1e6:.1f} MB; dataset: {self.dataset_yaml}"
        )


def image_message(
    writer: BagWriter, img: np.ndarray, t_ns: int, frame_id: str = "", encoding: str | None = None
) -> Any:
    """A ``sensor_msgs/Image`` of an array as markercl reads it: ``(H, W)`` uint8 -> ``mono8``,
    uint16 -> ``mono16``, ``(H, W, 3)`` uint8 -> ``bgr8`` (``encoding`` overrides the name)."""
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    ch = 1 if img.ndim == 2 else img.shape[2]
    if encoding is None:
        enc = {(1, 1): "mono8", (1, 2): "mono16", (3, 1): "bgr8", (3, 2): "bgr16"}.get((ch, img.dtype.itemsize))
        if enc is None or img.dtype.kind != "u":
            raise ValueError(f"no ROS encoding for a {img.dtype} image with {ch} channels")
    else:
        enc = encoding
    data = img.astype(img.dtype.newbyteorder("<"), copy=False).view(np.uint8).reshape(-1)
    return writer.msg(
        "sensor_msgs/msg/Image",
        header=writer.header(t_ns, frame_id),
        height=h,
        width=w,
        encoding=enc,
        is_bigendian=0,
        step=w * ch * img.dtype.itemsize,
        data=data,
    )


def _tolerance(frames: dict[str, dict[str, float]], names: list[str]) -> float:
    """The pairing tolerance of the bag's dataset: 5 ms, or 1.5 times the largest offset between
    the two cameras' stamps (``--camera-offset-ms``), below half the frame interval."""
    skew = max((abs(frames["B"][n] - frames["A"][n]) for n in names), default=0.0)
    tol = max(0.005, 1.5 * skew)
    t = sorted(frames["A"][n] for n in names)
    if len(t) > 1:
        tol = min(tol, 0.49 * float(np.min(np.diff(t))))
    return round(float(tol), 6)


def _read_timestamps(path: Path) -> dict[str, float]:
    with open(path, newline="", encoding="utf-8") as f:
        r = csv.reader(f)
        next(r)
        return {row[0]: float(row[1]) for row in r if row}


def write_simulation_bag(
    sim_dir: str | os.PathLike,
    bag: str | os.PathLike | None = None,
    *,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SimBagResult:
    """Write the simulated dataset in ``sim_dir`` as one bag (see the module docstring).

    Args:
        sim_dir: a folder written by :func:`~markercl.sim.dataset.simulate_dataset`.
        bag: the bag (default ``sim_dir/recording.mcap``); ``.mcap`` / ``.db3`` -> ROS 2,
            ``.bag`` -> ROS 1.
        overwrite: replace an existing bag and its dataset file.
        progress: called as ``progress(done, total)`` after each frame.

    Raises:
        DatasetError: ``sim_dir`` is not a simulated dataset.
        RosbagsMissing: rosbags is not installed.
    """
    from markercl.io.calibration import load_camera
    from markercl.io.mocap import read_mocap
    from markercl.io.poses import read_poses, write_poses_csv
    from markercl.ros import BagWriter, camera_info_message

    sim = Path(sim_dir)
    ds_file = sim / "dataset.yaml"
    if not ds_file.is_file():
        raise DatasetError(sim, "no dataset.yaml: not a simulated dataset")
    doc = yaml.safe_load(ds_file.read_text(encoding="utf-8"))
    if not isinstance(doc, dict) or "simulation" not in doc:
        raise DatasetError(ds_file, "not written by markercl simulate (no simulation: block)")
    bag_path = Path(bag) if bag is not None else sim / "recording.mcap"
    out_yaml = sim / "dataset_bag.yaml"
    out_gt = sim / "groundtruth_bag.csv"
    if not overwrite:
        for p in (bag_path, out_yaml):
            if p.exists():
                raise DatasetError(p, "exists already (pass overwrite)")
    rigs = doc["rigs"]
    ext = doc["simulation"].get("image_extension", ".png")
    cams, frames, names = {}, {}, None
    for rig in ("A", "B"):
        node = rigs[rig]
        cams[rig] = load_camera(sim / node["camera"], name=rig)
        ts = _read_timestamps(sim / node["timestamps"])
        frames[rig] = ts
        names = list(ts) if names is None else names
    # mocap: the tracked samples of both bodies, merged with the images in time order
    events: list[tuple[int, int, str, object]] = []  # (t_ns, order, kind, payload)
    n_mocap = 0
    if doc.get("mocap"):
        for rig in ("A", "B"):
            body = rigs[rig].get("mocap_body")
            if not body:
                continue
            tr = read_mocap(sim / doc["mocap"], body)
            for t, p, q in zip(tr.time_s, tr.t_w_body, tr.quat_xyzw):
                events.append((int(round(t * 1e9)), 1, body, (p, q)))
                n_mocap += 1
    for k, name in enumerate(names):
        events.append((int(round(frames["A"][name] * 1e9)), 0, "frame", (k, name)))
    events.sort(key=lambda e: (e[0], e[1]))
    import cv2

    total = len(names)
    done = 0
    stamps: dict[str, int] = {}
    with BagWriter(bag_path, overwrite=overwrite) as bw:
        for t_ns, _, kind, payload in events:
            if kind == "frame":
                _, name = payload
                for rig in ("A", "B"):
                    folder = rigs[rig]["images"]
                    t_r = int(round(frames[rig][name] * 1e9))
                    img = cv2.imread(str(sim / folder / f"{name}{ext}"), cv2.IMREAD_UNCHANGED)
                    if img is None:
                        raise DatasetError(sim / folder / f"{name}{ext}", "cannot read this simulated image")
                    fid = f"rig_{rig.lower()}_camera"
                    bw.write(IMAGE_TOPIC.format(rig=rig.lower()), t_r, image_message(bw, img, t_r, fid))
                    bw.write(
                        CAMERA_INFO_TOPIC.format(rig=rig.lower()), t_r, camera_info_message(bw, cams[rig], t_r, fid)
                    )
                stamps[name] = int(round(frames["A"][name] * 1e9))
                done += 1
                if progress is not None:
                    progress(done, total)
            else:
                p, q = payload
                pose = bw.msg(
                    "geometry_msgs/msg/Pose",
                    position=bw.msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2])),
                    orientation=bw.msg(
                        "geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                    ),
                )
                msg = bw.msg("geometry_msgs/msg/PoseStamped", header=bw.header(t_ns, "world"), pose=pose)
                bw.write(MOCAP_TOPIC.format(body=kind), t_ns, msg)
    # the dataset description of the bag, and the ground truth under the bag run's frame names
    rel = os.path.relpath(bag_path, sim)
    bag_doc = {
        "name": doc.get("name", "markercl simulation") + " (ROS bag)",
        "description": "The simulated dataset of dataset.yaml as one ROS bag: frames are named by their header stamps "
        "in nanoseconds.",
        "rigs": {},
        "pairing": {"by": "timestamp", "tolerance": _tolerance(frames, names)},
        "groundtruth": out_gt.name,
    }
    for rig in ("A", "B"):
        node = {
            "images": rel,
            "image_topic": IMAGE_TOPIC.format(rig=rig.lower()),
            "camera_info_topic": CAMERA_INFO_TOPIC.format(rig=rig.lower()),
            "markers": rigs[rig]["markers"],
        }
        if doc.get("mocap") and rigs[rig].get("mocap_body"):
            node["mocap_body"] = MOCAP_TOPIC.format(body=rigs[rig]["mocap_body"])
        bag_doc["rigs"][rig] = node
    if doc.get("mocap"):
        bag_doc["mocap"] = rel
    from markercl.io.files import atomic_write_text

    atomic_write_text(
        out_yaml,
        "# The simulated dataset as a ROS bag (markercl simulate --bag); see docs/ros.md\n"
        + yaml.safe_dump(bag_doc, sort_keys=False, default_flow_style=None, width=100),
    )
    gt = read_poses(sim / doc["groundtruth"])
    gt.frame = [str(stamps.get(f, f)) for f in gt.frame]
    write_poses_csv(out_gt, gt)
    size = bag_path.stat().st_size if bag_path.is_file() else sum(p.stat().st_size for p in bag_path.rglob("*"))
    return SimBagResult(bag_path, out_yaml, out_gt, total, n_mocap, size)
