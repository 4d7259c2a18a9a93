#!/usr/bin/env python
"""Where one detection spends its time: its parts timed in a hot loop (issue 16).

On the two-LED frame of ``scripts/bench_detect.py`` (1600x1200, one core), each part called
``--reps`` times in a row, frame and windows in the cache (not the bench's cold start: these are
the parts' own costs, to see which matter):

* ``detect_blobs`` whole, and one ``cv2.threshold`` pass (the yardstick);
* the band maxima (one numpy reduction over the frame) and the image statistics
  (:func:`markercl.detect.stats.image_statistics` on the sampled rows), which make up
  :func:`markercl.detect.blobs._bright_bands`;
* one LED's measurement, :func:`markercl.detect.centroid._measure_one` at the first LED with
  the window half-size detection gives it (the Python pass's);
* with numba installed (the ``fast`` extra), one LED's window through the compiled pass
  (``markercl.detect._window_numba.segment_window``: segmentation, measurement, re-centring), which
  detection then uses instead (the statistics are compiled too);
* the rest: the whole detection minus the band pass and the two LEDs' windows (compiled) or
  measurements (Python): windows, segmentation and filters, the assembled result.

With ``--bench-start`` the stages are timed inside whole ``detect_blobs`` calls instead, each
call from the bench's start (8 MB of other data read, then the frame; the threshold pass timed
from the same start), by timers wrapped round the stages' functions (a few tenths of a
microsecond each): the band pass (``_bright_bands``) and within it the statistics, the windows,
each LED's segmentation (``_segment_window``: labelling, measurement, filters) and within it its
measurement (``_measure_one``), the fragments' merge and the assembled result. Where the time goes
in the bench, where the code and data of each call are no longer in the cache.

Each figure is the median over ``--runs`` runs of the per-run medians, with the lowest and
highest run. Usage::

    python scripts/profile_detect.py [--runs 5] [--reps 2000] [--bench-start]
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

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _parts import median_us, report  # noqa: E402


def one_run(reps: int) -> dict[str, float]:
    import bench_detect
    import cv2

    from markercl.detect import DetectorConfig, detect_blobs
    from markercl.detect.blobs import _bright_bands
    from markercl.detect.centroid import _measure_one
    from markercl.detect.limits import config_limits
    from markercl.detect.segment import _Ctx, _kernel_params, _window_kernel
    from markercl.detect.stats import image_statistics
    from markercl.detect.windows import _band_windows

    clean, _, uv = bench_detect._frames()
    cfg = DetectorConfig()
    stats, _, _ = _bright_bands(clean, cfg)
    H, W = clean.shape
    k = int(cfg.block)
    bands = clean[: (H // k) * k].reshape(H // k, k * W)
    image_max = float(bands.max())
    blobs = detect_blobs(clean, cfg)
    # the first LED's window as detection measured it: centred on its pixel, half-size from its box
    i0 = int(np.argmin(np.linalg.norm(blobs.uv - uv[0], axis=1)))
    ci, cj = int(round(blobs.uv[i0, 1])), int(round(blobs.uv[i0, 0]))
    x0, y0, x1, y1 = blobs.bbox[i0].tolist()
    half = max(int(cfg.min_window_px), (max(x1 - x0, y1 - y0) + 1) // 2 + 2)
    gain = 0.0 if not cfg.full_well_e else stats.full_scale / float(cfg.full_well_e)
    method = "windowed" if cfg.centroid == "windowed" else "weighted"
    out = {
        "threshold_us": median_us(lambda: cv2.threshold(clean, 20, 255, cv2.THRESH_BINARY), reps),
        "detect_us": median_us(lambda: detect_blobs(clean, cfg), reps),
        "band_maxima_us": median_us(lambda: bands.max(axis=1), reps),
        "statistics_us": median_us(lambda: image_statistics(clean, cfg, image_max), reps),
        "one_led_measurement_us": median_us(
            lambda: _measure_one(clean, ci, cj, half, stats, cfg.background, gain, method), reps
        ),
    }
    led = out["one_led_measurement_us"]
    kernel = _window_kernel(clean, cfg)
    if kernel is not None:
        # the compiled window pass (the fast extra): the first LED's window as detection cuts it
        # (segmented, measured, re-centred), instead of the Python measurement above
        ctx = _Ctx(view=clean, stats=stats, config=cfg, thr=stats.threshold, gain=gain, found=[], rejected=[],
                   limits=config_limits(cfg))  # fmt: skip
        p = _kernel_params(ctx)
        _, bands_list, flat = _bright_bands(clean, cfg)
        wins = _band_windows(flat, bands_list, stats.threshold, k, 1)
        y0w, y1w, x0w, x1w = next(w[:4] for w in wins if w[2] <= uv[0][0] < w[3] and w[0] <= uv[0][1] < w[1])
        out["one_window_pass_us"] = median_us(
            lambda: kernel.segment_window(clean, 0, 0, H, W, y0w, y1w, x0w, x1w, stats.threshold, p), reps
        )
        led = out["one_window_pass_us"]
    out["rest_us"] = out["detect_us"] - out["band_maxima_us"] - out["statistics_us"] - 2 * led
    return out


def bench_start_run(reps: int) -> dict[str, float]:
    """The stages of ``reps`` detections of the two-LED frame, each from the bench's start (medians, µs)."""
    import bench_detect
    import cv2

    from markercl.detect import DetectorConfig, blobs, detect_blobs, segment, windows

    clean, _, _ = bench_detect._frames()
    cfg = DetectorConfig()
    evict = np.ones(32 << 20, dtype=np.uint8)
    spent: dict[str, list[float]] = {}

    def timed(module, name, key):
        f = getattr(module, name)

        def wrapper(*a, **kw):
            n0 = len(spent.get("measurement", ()))
            t0 = time.perf_counter()
            try:
                return f(*a, **kw)
            finally:
                spent.setdefault(key, []).append(time.perf_counter() - t0)
                if key == "led":  # the measurements (one, or two when re-centred) made inside this LED's
                    spent.setdefault("led_measurement", []).append(sum(spent.get("measurement", [])[n0:]))

        return f, wrapper

    stages = [
        (blobs, "_bright_bands", "band_pass"),
        (windows, "image_statistics", "statistics"),
        (blobs, "_band_windows", "windows"),
        (blobs, "_segment_window", "led"),
        (segment, "_measure_one", "measurement"),
        (blobs, "_merge_fragments", "merge"),
        (blobs, "_assemble", "assemble"),
    ]
    saved = []
    for module, name, key in stages:
        f, wrapper = timed(module, name, key)
        saved.append((module, name, f))
        setattr(module, name, wrapper)
    rows: dict[str, list[float]] = {}
    try:
        for i in range(20 + reps):
            evict[: 8 << 20].max()
            clean.max()
            t0 = time.perf_counter()
            cv2.threshold(clean, 20, 255, cv2.THRESH_BINARY)
            t_thr = time.perf_counter() - t0
            evict[: 8 << 20].max()
            clean.max()
            spent.clear()
            t0 = time.perf_counter()
            detect_blobs(clean, cfg)
            t_det = time.perf_counter() - t0
            if i < 20 or len(spent.get("led", ())) != 2:
                continue
            row = {"threshold_us": t_thr, "detect_us": t_det}
            row["band_maxima_us"] = spent["band_pass"][0] - spent["statistics"][0]
            row["statistics_us"] = spent["statistics"][0]
            row["windows_us"] = spent["windows"][0]
            for k in range(2):
                row[f"led{k + 1}_us"] = spent["led"][k]
                row[f"led{k + 1}_measurement_us"] = spent["led_measurement"][k]
            row["merge_us"] = sum(spent.get("merge", [0.0]))
            row["assemble_us"] = spent["assemble"][0]
            for key, v in row.items():
                rows.setdefault(key, []).append(v)
    finally:
        for module, name, f in saved:
            setattr(module, name, f)
    return {key: 1e6 * statistics.median(v) for key, v in rows.items()}


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--bench-start", action="store_true", help="stages inside detections from the bench's start")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    load0 = os.getloadavg()
    run = bench_start_run if args.bench_start else one_run
    runs = [run(args.reps) for _ in range(args.runs)]
    load1 = os.getloadavg()
    flag = " --bench-start" if args.bench_start else ""
    report(f"python scripts/profile_detect.py --runs {args.runs} --reps {args.reps}{flag}", runs, load0[0], load1[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
