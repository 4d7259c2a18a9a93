"""Benchmark: ``markercl solve`` on a ROS bag of raw mono8 images against the same images as PNG files.

Issue 14 asks that solving from a bag of raw ``mono8`` 1600x1200 images is at least as fast as
solving the same images from PNG files. This script simulates one dataset
(``markercl simulate OUT --bag``: the PNG folders and ``dataset.yaml``, and the same frames in
``recording.mcap`` with ``dataset_bag.yaml``), then runs ``markercl solve`` on each, alternating
(bag, PNG, bag, PNG, ...) so that a busy machine slows both alike, and reports frame pairs per
second (median and range over the passes) and the per-pass ratio bag / PNG. Each run is a fresh
process with ``--workers 1``; the time is the command's own (from its first to its last frame,
``time: ... per frame pair`` in its summary), so start-up is left out.

    python scripts/bench_rosbag_solve.py                  # 60 frames, 5 passes
    python scripts/bench_rosbag_solve.py --frames 20 --passes 3 --keep /tmp/bagsolve
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
MARKERCL = [sys.executable, "-m", "markercl"]


def solve_rate(dataset: Path, out: Path) -> float:
    """Frame pairs per second of one ``markercl solve`` run (its own timer)."""
    if out.exists():
        out.unlink()
    r = subprocess.run(
        [*MARKERCL, "solve", str(dataset), "--out", str(out), "--workers", "1", "--overwrite"],
        capture_output=True,
        text=True,
        check=True,
    )
    m = re.search(r"time: ([0-9.]+) s, ([0-9.]+) ms per frame pair", r.stderr)
    if not m:
        raise RuntimeError(f"no timing line in the output of solve {dataset}:\n{r.stderr}")
    return 1000.0 / float(m.group(2))


def spread(xs: list[float]) -> str:
    return f"{statistics.median(xs):.3g} ({min(xs):.3g}..{max(xs):.3g})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--passes", type=int, default=5)
    ap.add_argument("--keep", help="simulate into this folder and keep it (default: a temporary one)")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="markercl_bagsolve_"))
    sim = root / "sim"
    try:
        if not (sim / "dataset_bag.yaml").is_file():
            subprocess.run(
                [*MARKERCL, "simulate", str(sim), "--frames", str(args.frames), "--seed", "5", "--bag", "-q"],
                check=True,
            )
        bag, png = [], []
        for _ in range(args.passes):
            bag.append(solve_rate(sim / "dataset_bag.yaml", root / "bag.csv"))
            png.append(solve_rate(sim / "dataset.yaml", root / "png.csv"))
        ratio = [b / p for b, p in zip(bag, png)]
        print(
            f"{args.frames} frame pairs 1600x1200, {args.passes} alternating passes, --workers 1 "
            f"(load {os.getloadavg()[0]:.2f})"
        )
        print(f"bag (raw mono8, MCAP)  frame pairs/s  {spread(bag)}")
        print(f"PNG files              frame pairs/s  {spread(png)}")
        print(f"ratio bag / PNG (per pass)            {spread(ratio)}")
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
