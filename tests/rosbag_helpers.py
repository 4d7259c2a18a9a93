"""Bags written from a simulated dataset with rosbags' own writers, for the integration tests.

Frames are named as a bag run names them (the header stamps in nanoseconds, at an epoch time so
that nanosecond precision matters); images, camera_info and mocap come from the simulator's files.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
import yaml

T0 = 1_712_345_678_000_000_000
TOPIC = "/rig_{r}/camera/image_raw"
INFO = "/rig_{r}/camera/camera_info"
POSE_COLS = ("status", "x", "y", "z", "qx", "qy", "qz", "qw")
#: every column of a poses CSV except those that name or time the frame, or time the work
SAME_COLS = POSE_COLS + (
    "residual_px",
    "sigma_pos_m",
    "sigma_rot_rad",
    "range_m",
    "n_hypotheses",
    "n_blobs_a",
    "n_blobs_b",
    "skew_s",
    "detail",
)


def sim_doc(sim: Path) -> dict:
    return yaml.safe_load((sim / "dataset.yaml").read_text())


def sim_times(sim: Path, rig: str) -> dict[str, float]:
    with open(sim / f"timestamps_{rig.lower()}.csv", newline="") as f:
        return {r["frame"]: float(r["timestamp"]) for r in csv.DictReader(f)}


def stamp_of(t: float) -> int:
    return T0 + int(round(t * 1e9))


def sim_image(sim: Path, rig: str, name: str) -> np.ndarray:
    return cv2.imread(str(sim / rig.lower() / f"{name}.png"), cv2.IMREAD_UNCHANGED)


def raw(bw, img: np.ndarray, t_ns: int, fid: str):
    from markercl.sim.bag import image_message

    return image_message(bw, img, t_ns, fid)


def png(bw, img: np.ndarray, t_ns: int, fid: str):
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bw.msg(
        "sensor_msgs/msg/CompressedImage",
        header=bw.header(t_ns, fid),
        format="png",
        data=np.frombuffer(buf.tobytes(), np.uint8),
    )


def write_bag(
    path: Path,
    sim: Path,
    rigs: Sequence[str] = ("A", "B"),
    *,
    encode: Callable = raw,
    camera_info: bool = True,
    frames: Sequence[tuple[int, str]] | None = None,
    override: Callable | None = None,
    compress: bool = False,
    info_change_at: int | None = None,
) -> dict[str, list[int]]:
    """A bag of the simulated images of ``rigs``; returns each rig's stamps in order.

    Args:
        frames: ``(k, sim frame name)`` of the frames to write (default: every frame once);
            frame ``k`` is stamped at the sim time of ``name`` plus ``k`` frame periods past the
            last sim frame when a name repeats (a longer bag from a few simulated frames).
        override: ``(bw, rig, k, img, t_ns, fid) -> message or None``: another message for one image.
        info_change_at: from this frame on, rig A's camera_info has another fx (a recalibration).
    """
    from markercl.io.calibration import load_camera
    from markercl.ros import BagWriter, camera_info_message

    doc = sim_doc(sim)
    times = {r: sim_times(sim, r) for r in ("A", "B")}
    names = list(times["A"])
    if frames is None:
        frames = list(enumerate(names))
    period = (times["A"][names[-1]] - times["A"][names[0]]) / max(1, len(names) - 1) if len(names) > 1 else 1.0
    cams = {r: load_camera(sim / doc["rigs"][r]["camera"], name=r) for r in rigs}
    stamps: dict[str, list[int]] = {r: [] for r in rigs}
    with BagWriter(path, overwrite=True, compress=compress) as bw:
        for k, name in frames:
            lap = k // len(names)
            for r in rigs:
                t = stamp_of(times[r][name] + lap * period * len(names))
                fid = f"rig_{r.lower()}_camera"
                img = sim_image(sim, r, name)
                msg = override(bw, r, k, img, t, fid) if override is not None else None
                bw.write(TOPIC.format(r=r.lower()), t, msg if msg is not None else encode(bw, img, t, fid))
                if camera_info:
                    cam = cams[r]
                    if info_change_at is not None and r == "A" and k >= info_change_at:
                        from dataclasses import replace

                        K = cam.K.copy()
                        K[0, 0] *= 1.01
                        cam = replace(cam, K=K)
                    bw.write(INFO.format(r=r.lower()), t, camera_info_message(bw, cam, t, fid))
                stamps[r].append(t)
    return stamps


def bag_dataset(
    folder: Path,
    sim: Path,
    images: dict[str, Path],
    *,
    camera_info: bool = True,
    extra: dict | None = None,
    name: str = "dataset.yaml",
) -> Path:
    """A dataset.yaml in ``folder`` whose rigs read ``images[rig]`` (bags), with the sim's markers."""
    doc = sim_doc(sim)
    rigs = {}
    for r in ("A", "B"):
        node = {
            "images": str(images[r]),
            "image_topic": TOPIC.format(r=r.lower()),
            "markers": doc["rigs"][r]["markers"],
        }
        if camera_info:
            node["camera_info_topic"] = INFO.format(r=r.lower())
        else:
            node["camera"] = str(sim / doc["rigs"][r]["camera"])
        rigs[r] = node
    out = {"rigs": rigs}
    out.update(extra or {})
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(yaml.safe_dump(out, sort_keys=False))
    return p


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def assert_same_rows(a: list[dict], b: list[dict], cols: Sequence[str] = SAME_COLS) -> None:
    """The same rows, text for text, in the columns ``cols`` (bit for bit: the CSV keeps 12 digits
    of the pose, and the equality of the arrays behind them is checked where it matters)."""
    assert len(a) == len(b), (len(a), len(b))
    for ra, rb in zip(a, b):
        for c in cols:
            if c in ra or c in rb:
                assert ra.get(c) == rb.get(c), (c, ra, rb)
