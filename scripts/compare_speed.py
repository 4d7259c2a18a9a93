#!/usr/bin/env python
"""The per-pair latency of this checkout against an earlier revision, timed alternately in one process.

Loads every module of git revision ``REV``'s ``markercl`` beside the checkout's, and makes a
call's own revision the ``markercl`` of ``sys.modules`` before it is timed (the functions import
others at call time: with only ``markercl.pipeline`` and ``markercl.detect`` loaded, the old
``process_pair`` ran the checkout's LED choice and solver), and times, alternately call by call (the order reversed
every other repetition), on one simulated 1600x1200 pair (``markercl.sim``, seed 3, two LEDs per
image, as in ``scripts/bench_detect.py``):

* ``process_pair``: both detections, LED choice, closed form, refinement, covariance (back to
  back, as ``latency_ms_per_pair`` of ``scripts/bench_solve.py``);
* ``choose_leds`` on the pair's blobs (two per image), likewise;
* ``detect_blobs`` on the paper-like frames of ``scripts/bench_detect.py`` (two LEDs; and two LEDs
  and one floor reflection) and one ``cv2.threshold`` pass over the same frame, each call from
  the same start as there (8 MB of other data read, then the frame).

Prints, for ``--runs`` runs (default 5) of ``--reps`` repetitions, each run's medians, then the
median over the runs with the lowest and highest run: the before/after table of issue 16. On a
shared machine only what is timed alternately compares; the load average is printed beside it.
``process_pair`` and ``choose_leds`` are also timed in CPU time of the thread
(``time.thread_time``, the ``*_cpu_ms_*`` rows): with more runnable processes than cores a call
of several milliseconds is often descheduled part way, which wall-clock time counts and CPU time
does not.

Usage::

    python scripts/compare_speed.py REV [--runs 5] [--reps 200]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

from _revision import load_revision, markercl_modules, use  # noqa: E402


def _pair():
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    sc = SimConfig(frames=1, seed=3)
    rng = np.random.default_rng(sc.seed)
    cam_a, cam_b = make_camera(sc, "A", rng), make_camera(sc, "B", rng)
    scene = build_scene(sc, cam_a, cam_b, rng)
    fr = render_frame(scene, 0)
    return fr.image_a, fr.image_b, scene.rig_a, scene.rig_b


def one_run(old, new, reps: int) -> dict[str, float]:
    """Medians (ms) and median paired ratios of one run of ``reps`` alternating repetitions."""
    import bench_detect
    import cv2

    (old_pipe, old_det, old_mods), (new_pipe, new_det, new_mods) = old, new
    mods = {"old": old_mods, "new": new_mods}
    img_a, img_b, rig_a, rig_b = _pair()
    clean, _, _ = bench_detect._frames()
    refl = bench_detect._reflection_frame()
    ba, bb = new_det.detect_blobs(img_a), new_det.detect_blobs(img_b)
    assert len(ba) == 2 and len(bb) == 2
    evict = np.ones(8 << 20, dtype=np.uint8)
    ops = {}
    for tag, pipe, det in (("old", old_pipe, old_det), ("new", new_pipe, new_det)):
        ops[f"pair_{tag}"] = (None, lambda p=pipe: p.process_pair(img_a, img_b, rig_a, rig_b), tag)
        ops[f"choose_{tag}"] = (None, lambda d=det: d.choose_leds(ba, bb, rig_a, rig_b), tag)
        for fname, frame in (("clean", clean), ("refl", refl)):
            ops[f"det_{fname}_{tag}"] = (frame, lambda a, d=det: d.detect_blobs(a), tag)
    for fname, frame in (("clean", clean), ("refl", refl)):
        ops[f"thr_{fname}"] = (frame, lambda a: cv2.threshold(a, 20, 255, cv2.THRESH_BINARY), "new")
    names = list(ops)
    t = {n: [] for n in names}
    cpu = {n: [] for n in names}
    for i in range(10 + reps):
        for n in names if i % 2 == 0 else names[::-1]:
            frame, op, tag = ops[n]
            use(mods[tag])  # the call's own revision behind its imports at call time (not timed)
            if frame is not None:  # the frame alone in the cache, as after decoding
                evict.max()
                frame.max()
                c0, t0 = time.thread_time(), time.perf_counter()
                op(frame)
            else:
                c0, t0 = time.thread_time(), time.perf_counter()
                op()
            if i >= 10:
                t[n].append(time.perf_counter() - t0)
                cpu[n].append(time.thread_time() - c0)
    use(new_mods)
    t = {n: np.asarray(v) for n, v in t.items()}
    cpu = {n: np.asarray(v) for n, v in cpu.items()}
    out = {}
    for tag in ("old", "new"):
        out[f"process_pair_ms_{tag}"] = 1e3 * float(np.median(t[f"pair_{tag}"]))
        out[f"process_pair_cpu_ms_{tag}"] = 1e3 * float(np.median(cpu[f"pair_{tag}"]))
        out[f"choose_leds_ms_{tag}"] = 1e3 * float(np.median(t[f"choose_{tag}"]))
        out[f"choose_leds_cpu_ms_{tag}"] = 1e3 * float(np.median(cpu[f"choose_{tag}"]))
        for fname in ("clean", "refl"):
            out[f"detect_{fname}_ms_{tag}"] = 1e3 * float(np.median(t[f"det_{fname}_{tag}"]))
            out[f"detect_{fname}_over_threshold_{tag}"] = float(np.median(t[f"det_{fname}_{tag}"] / t[f"thr_{fname}"]))
    out["threshold_ms"] = 1e3 * float(np.median(t["thr_clean"]))
    out["process_pair_new_over_old"] = float(np.median(t["pair_new"] / t["pair_old"]))
    out["choose_leds_new_over_old"] = float(np.median(t["choose_new"] / t["choose_old"]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare with (e.g. main, a commit id)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--reps", type=int, default=200)
    args = ap.parse_args(argv)
    import cv2

    cv2.setNumThreads(1)
    import markercl.detect
    import markercl.pipeline

    old_mods = load_revision(args.rev)
    new = (markercl.pipeline, markercl.detect, markercl_modules())
    old = (old_mods["markercl.pipeline"], old_mods["markercl.detect"], old_mods)
    load0 = " ".join(f"{x:.2f}" for x in os.getloadavg())
    runs = []
    for k in range(args.runs):
        runs.append(one_run(old, new, args.reps))
        print(f"run {k + 1}: " + ", ".join(f"{n} {v:.3f}" for n, v in runs[-1].items()), flush=True)
    load1 = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"\n{args.rev} (old) against this checkout (new): {args.runs} runs x {args.reps} alternating repetitions")
    print(f"load average {load0} before, {load1} after ({os.cpu_count()} cpus)")
    print(f"{'metric':<36} {'median':>9} {'min-max over runs':>20}")
    for n in runs[0]:
        v = [r[n] for r in runs]
        print(f"{n:<36} {statistics.median(v):>9.3f} {min(v):>9.3f}-{max(v):<9.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
