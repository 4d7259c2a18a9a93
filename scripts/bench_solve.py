"""Benchmark part (scripts/bench.py): the whole ``markercl solve`` path on 1600x1200 PNG pairs.

Metrics, measured in one run on the same simulated pairs:

``solve_pairs_per_s``      the whole ``solve_dataset`` path (read PNGs, detect, choose LEDs, solve,
                           refine, write the CSV) with all cores (``--workers`` default)
``solve_1proc_pairs_per_s`` the same with one process
``decode_pairs_per_s``     only reading the same PNG pairs with ``cv2.imread``, one process
``latency_ms_per_pair``    one pair already in memory: both detections, LED choice, solve,
                           refine (``process_pair``), one core; median over pairs and repeats
                           (target at most 2 ms, issue 16)
``latency_cpu_ms_per_pair`` the same in the thread's CPU time (``time.thread_time``): on a loaded
                           machine a call of milliseconds is often descheduled part way
``nodetect_cpu_ms_per_pair`` ``latency_cpu_ms_per_pair`` without the two detections (``detect_blobs``
                           answered from a table): LED choice, solve, refine, result
``solve_vs_decode``        solve_pairs_per_s / decode_pairs_per_s (target >= 1)
``latency_python_ms_per_pair`` (numba installed: the ``fast`` extra) ``latency_ms_per_pair`` with
                           markercl's compiled kernels switched off (the window pass of detection,
                           the closed forms: ``markercl._compiled.set_compiled(False)``), each
                           pair timed right after its compiled call; ``compiled_latency_speedup``
                           the median of those paired ratios, Python / compiled

The whole-path rows (``solve_*``) are short batch runs: they use the compiled kernels only from
``COMPILED_MIN_FRAMES`` pairs per process (``markercl.frameloop``), that is not here.

Usage: ``python scripts/bench.py solve`` (``--quick`` for fewer frames).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path


def _simulate(out: Path, frames: int) -> None:
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    simulate_dataset(out, SimConfig(frames=frames, seed=5, distractors=(0, 1), mocap=False), overwrite=True)


def run(quick: bool = False):
    import cv2

    from markercl.dataset import load_dataset
    from markercl.detect import DetectorConfig
    from markercl.detect.segment import _window_kernel
    from markercl.frames import pair_frames, read_image
    from markercl.pipeline import SolveOptions, process_pair, solve_dataset
    from markercl.solver import _scalar as S

    frames = 12 if quick else 48
    reps = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="markercl-bench-") as tmp:
        root = Path(tmp) / "ds"
        _simulate(root, frames)
        ds = load_dataset(root)
        pairs = [p for p in pair_frames(ds).pairs]
        size = cv2.imread(str(pairs[0].image_a), cv2.IMREAD_UNCHANGED).shape

        # decode only, one process
        t_dec = []
        for _ in range(reps):
            t0 = time.perf_counter()
            for p in pairs:
                cv2.imread(str(p.image_a), cv2.IMREAD_UNCHANGED)
                cv2.imread(str(p.image_b), cv2.IMREAD_UNCHANGED)
            t_dec.append(time.perf_counter() - t0)
        decode = len(pairs) / statistics.median(t_dec)

        # the whole path
        def whole(workers):
            ts = []
            for k in range(reps):
                out = Path(tmp) / f"poses_{workers}_{k}.csv"
                t0 = time.perf_counter()
                s = solve_dataset(ds, out, options=SolveOptions(workers=workers), overwrite=True)
                ts.append(time.perf_counter() - t0)
                assert s.n_frames == len(pairs)
            return len(pairs) / statistics.median(ts), s

        solve_all, summary = whole(None)
        solve_one, _ = whole(1)

        # latency: one pair in memory, one core
        imgs = [(read_image(p.image_a), read_image(p.image_b)) for p in pairs]
        cv2.setNumThreads(1)
        process_pair(*imgs[0], ds.rig_a, ds.rig_b)  # warm up
        compiled = S._compiled() is not None and _window_kernel(imgs[0][0], DetectorConfig()) is not None
        lat, lat_cpu, lat_py = [], [], []
        for _ in range(reps):
            for a, b in imgs:
                c0, t0 = time.thread_time(), time.perf_counter()
                process_pair(a, b, ds.rig_a, ds.rig_b)
                lat.append(1e3 * (time.perf_counter() - t0))
                lat_cpu.append(1e3 * (time.thread_time() - c0))
                if compiled:
                    before = S.set_compiled(False)
                    t0 = time.perf_counter()
                    process_pair(a, b, ds.rig_a, ds.rig_b)
                    lat_py.append(1e3 * (time.perf_counter() - t0))
                    S.set_compiled(before)
        latency = statistics.median(lat)
        latency_cpu = statistics.median(lat_cpu)
        nodetect_cpu = _latency_without_detection(imgs, ds.rig_a, ds.rig_b, reps)
    ncpu = os.cpu_count()
    python_rows = []
    if lat_py:
        python_rows = [
            ("latency_python_ms_per_pair", statistics.median(lat_py), "the same with the compiled kernels off"),
            (
                "compiled_latency_speedup",
                statistics.median([p / c for p, c in zip(lat_py, lat)]),
                "Python / compiled, paired ratios",
            ),
        ]
    return [
        (
            "solve_pairs_per_s",
            solve_all,
            f"whole solve path, {size[1]}x{size[0]} PNG, {ncpu} workers, {summary.n_ok}/{summary.n_frames} ok",
        ),
        ("solve_1proc_pairs_per_s", solve_one, "the same, one process"),
        ("decode_pairs_per_s", decode, "cv2.imread of both PNGs only, one process"),
        ("solve_vs_decode", solve_all / decode, "target >= 1"),
        (
            "latency_ms_per_pair",
            latency,
            "pair in memory: 2 detections + choice + solve + refine, one core (target <= 2)",
        ),
        (
            "latency_cpu_ms_per_pair",
            latency_cpu,
            "the same in the thread's CPU time (without the time it waited for a core on a loaded machine)",
        ),
        (
            "nodetect_cpu_ms_per_pair",
            nodetect_cpu,
            "process_pair minus the two detect_blobs calls (LED choice, solve, refine, result), CPU time",
        ),
    ] + python_rows


def _latency_without_detection(imgs, rig_a, rig_b, reps: int) -> float:
    """Median CPU time (ms) of ``process_pair`` with ``detect_blobs`` answered from a table of each
    image's blobs (detected once before): what the pair costs besides its two detections."""
    import markercl.detect.pair as pair_mod
    from markercl.pipeline import process_pair

    real = pair_mod.detect_blobs
    table = {}

    def looked_up(image, config, roi=None, limits=None):
        key = (id(image), roi)
        if key not in table:
            table[key] = real(image, config, roi=roi, limits=limits)
        return table[key]

    pair_mod.detect_blobs = looked_up
    try:
        for a, b in imgs:
            process_pair(a, b, rig_a, rig_b)  # fills the table
        cpu = []
        for _ in range(reps):
            for a, b in imgs:
                c0 = time.thread_time()
                process_pair(a, b, rig_a, rig_b)
                cpu.append(1e3 * (time.thread_time() - c0))
    finally:
        pair_mod.detect_blobs = real
    return statistics.median(cpu)
