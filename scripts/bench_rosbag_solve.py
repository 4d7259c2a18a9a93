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
    python scripts/bench_rosbag_solve.py --memory          # peak memory of solve: ~2 GB bag vs ~200 MB

``--memory`` simulates two datasets whose bags are about 200 MB (52 frame pairs) and 2 GB (520),
solves each bag (``--workers 1``, one process) in a fresh wrapper process, three times each, and
reports the peak resident memory (``ru_maxrss`` of the solving process) and the ratio big / small.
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


def peak_rss_mb(dataset: Path, out: Path) -> float:
    """Peak resident memory (MB) of one ``markercl solve --workers 1`` of ``dataset`` in a fresh process."""
    code = (
        "import resource, subprocess, sys; "
        "subprocess.run(sys.argv[1:], check=True, capture_output=True); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    cmd = [*MARKERCL, "solve", str(dataset), "--out", str(out), "--workers", "1", "--overwrite", "-q"]
    r = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True, check=True)
    return int(r.stdout.split()[-1]) / 1024.0  # kB on Linux


def memory(root: Path, runs: int) -> None:
    sizes = {"small": 52, "big": 520}
    peaks: dict[str, list[float]] = {}
    for name, n in sizes.items():
        sim = root / f"mem_{name}"
        if not (sim / "dataset_bag.yaml").is_file():
            subprocess.run(
                [*MARKERCL, "simulate", str(sim), "--frames", str(n), "--seed", "7", "--bag", "-q"], check=True
            )
        mb = (sim / "recording.mcap").stat().st_size / 1e6
        peaks[name] = [peak_rss_mb(sim / "dataset_bag.yaml", root / f"mem_{name}.csv") for _ in range(runs)]
        print(f"{name}: {n} frame pairs, bag {mb:.0f} MB, peak RSS MB {spread(peaks[name])}")
    ratio = statistics.median(peaks["big"]) / statistics.median(peaks["small"])
    print(f"peak memory ratio big / small (medians): {ratio:.3f} (load {os.getloadavg()[0]:.2f})")


def spread(xs: list[float]) -> str:
    return f"{statistics.median(xs):.3g} ({min(xs):.3g}..{max(xs):.3g})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--passes", type=int, default=5)
    ap.add_argument("--keep", help="simulate into this folder and keep it (default: a temporary one)")
    ap.add_argument("--memory", action="store_true", help="peak memory on a ~2 GB bag against a ~200 MB one")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="markercl_bagsolve_"))
    sim = root / "sim"
    try:
        if args.memory:
            memory(root, runs=3)
            return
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
