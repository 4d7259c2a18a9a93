"""Benchmark of reading images from ROS bags (markercl.ros), not a test.

Two measurements (issue 14):

1. decoding throughput: the same 1600x1200 mono8 simulator-like images read as raw ``mono8``
   messages from a bag (``ImageStream.messages`` + ``decode_image``) and as PNG files with
   ``cv2.imread``; frames per second, median and spread over repeated passes, and the ratio of
   the two in each pass (paired: the passes alternate, so a busy machine slows both alike);
2. peak memory while streaming every image of a ~2 GB bag and of a ~200 MB bag (each in a fresh
   process: ``ru_maxrss`` of the child), so that "flat memory" is a measured ratio.

The bags go to a temporary folder (``--tmp``, default /tmp) and are deleted at the end.

    python scripts/bench_rosbag.py                     # mcap, 5 passes, 2 GB and 200 MB
    python scripts/bench_rosbag.py --format .db3 --passes 7
    python scripts/bench_rosbag.py --quick             # 40 frames, 100 MB vs 10 MB (smoke run)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

W, H = 1600, 1200


def make_frames(n_distinct: int, seed: int = 3) -> list[np.ndarray]:
    """Simulator-like frames: dark noisy background with two blurred LED spots each."""
    from markercl.sim.render import SensorNoise, Spots, render_image

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_distinct):
        uv = rng.uniform([100, 100], [W - 100, H - 100], size=(2, 2))
        spots = Spots.make(uv, np.array([2.0, 2.0]), flux=np.array([60.0, 60.0]))
        img = render_image(W, H, spots, background=0.01, noise=SensorNoise(4000.0, 1.5 / 255, 2 / 255), rng=rng)
        out.append(img)
    return out


def write_bag(path: Path, frames: list[np.ndarray], n: int) -> None:
    from markercl.ros import BagWriter
    from markercl.sim.bag import image_message

    t0 = 1_712_345_678_000_000_000
    with BagWriter(path) as bw:
        for k in range(n):
            t = t0 + k * 33_333_333
            bw.write("/cam/image_raw", t, image_message(bw, frames[k % len(frames)], t, "cam"))


def pass_bag(path: Path) -> tuple[float, int]:
    from markercl.ros import ImageStream, decode_image

    t0 = time.perf_counter()
    n = 0
    for m in ImageStream(path, ["/cam/image_raw"]).messages():
        img = decode_image(m)
        n += int(img.shape[0] > 0)
    return time.perf_counter() - t0, n


def pass_png(folder: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = 0
    for p in sorted(folder.glob("*.png")):
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        n += int(img.shape[0] > 0)
    return time.perf_counter() - t0, n


def child_stream(path: str) -> None:
    """In a fresh process: stream and decode every image, print the peak RSS (MB) and count."""
    import resource

    from markercl.ros import ImageStream, decode_image

    n = 0
    t0 = time.perf_counter()
    for m in ImageStream(path, ["/cam/image_raw"]).messages():
        decode_image(m)
        n += 1
    dt = time.perf_counter() - t0
    print(json.dumps({"maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "n": n, "s": dt}))


def peak_rss(path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", str(path)], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def spread(xs: list[float]) -> str:
    return f"median {statistics.median(xs):.1f}, min {min(xs):.1f}, max {max(xs):.1f} (n={len(xs)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--format", default=".mcap", choices=[".mcap", ".db3", ".bag"])
    ap.add_argument("--frames", type=int, default=100, help="frames of the throughput comparison")
    ap.add_argument("--passes", type=int, default=5)
    ap.add_argument("--big-mb", type=float, default=2000.0)
    ap.add_argument("--small-mb", type=float, default=200.0)
    ap.add_argument("--memory-runs", type=int, default=3)
    ap.add_argument("--tmp", default="/tmp")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child_stream(a.child)
        return
    if a.quick:
        a.frames, a.passes, a.big_mb, a.small_mb, a.memory_runs = 40, 3, 100.0, 10.0, 1
    tmp = Path(tempfile.mkdtemp(prefix="bench_rosbag.", dir=a.tmp))
    try:
        print(f"disk free in {a.tmp}: {shutil.disk_usage(a.tmp).free / 1e9:.1f} GB; format {a.format}")
        frames = make_frames(20)
        # 1. throughput
        bag = tmp / f"tp{a.format}"
        write_bag(bag, frames, a.frames)
        png = tmp / "png"
        png.mkdir()
        for k in range(a.frames):
            cv2.imwrite(str(png / f"{k:06d}.png"), frames[k % len(frames)])
        png_mb = sum(p.stat().st_size for p in png.glob("*.png")) / 1e6
        bag_mb = (bag.stat().st_size if bag.is_file() else 0) / 1e6
        print(f"{a.frames} frames {W}x{H} mono8: bag {bag_mb:.0f} MB, PNG files {png_mb:.0f} MB")
        pass_bag(bag), pass_png(png)  # warm the page cache and the code paths
        fps_bag, fps_png, ratio = [], [], []
        for _ in range(a.passes):
            tb, nb = pass_bag(bag)
            tp, npng = pass_png(png)
            assert nb == npng == a.frames
            fps_bag.append(nb / tb)
            fps_png.append(npng / tp)
            ratio.append(tp / tb)
        print(f"bag (ImageStream + decode_image): frames/s {spread(fps_bag)}")
        print(f"PNG files (cv2.imread):           frames/s {spread(fps_png)}")
        print(f"ratio bag / PNG per pass:         {spread(ratio)}")
        # 2. peak memory, big vs small bag
        per = frames[0].nbytes
        rss = {}
        for label, mb in (("small", a.small_mb), ("big", a.big_mb)):
            n = max(1, int(mb * 1e6 / per))
            path = tmp / f"{label}{a.format}"
            t0 = time.perf_counter()
            write_bag(path, frames, n)
            size = path.stat().st_size / 1e6
            runs = [peak_rss(path) for _ in range(a.memory_runs)]
            rss[label] = [r["maxrss_mb"] for r in runs]
            print(
                f"{label} bag: {n} frames, {size:.0f} MB (written in {time.perf_counter() - t0:.0f} s); "
                f"peak RSS MB {spread(rss[label])}; read at {statistics.median(r['n'] / r['s'] for r in runs):.0f} "
                "frames/s"
            )
            path.unlink()
        print(f"peak RSS big / small: {statistics.median(rss['big']) / statistics.median(rss['small']):.3f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
