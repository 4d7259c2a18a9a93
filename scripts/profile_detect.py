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
  the window half-size detection gives it;
* the rest: the whole detection minus the band pass and the two measurements (windows,
  segmentation and filters, the assembled result).

Each figure is the median over ``--runs`` runs of the per-run medians, with the lowest and
highest run. Usage::

    python scripts/profile_detect.py [--runs 5] [--reps 2000]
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


def _median_us(f, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(ts)


def one_run(reps: int) -> dict[str, float]:
    import bench_detect
    import cv2

    from markercl.detect import DetectorConfig, detect_blobs
    from markercl.detect.blobs import _bright_bands
    from markercl.detect.centroid import _measure_one
    from markercl.detect.stats import image_statistics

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
        "threshold_us": _median_us(lambda: cv2.threshold(clean, 20, 255, cv2.THRESH_BINARY), reps),
        "detect_us": _median_us(lambda: detect_blobs(clean, cfg), reps),
        "band_maxima_us": _median_us(lambda: bands.max(axis=1), reps),
        "statistics_us": _median_us(lambda: image_statistics(clean, cfg, image_max), reps),
        "one_led_measurement_us": _median_us(
            lambda: _measure_one(clean, ci, cj, half, stats, cfg.background, gain, method), reps
        ),
    }
    out["rest_us"] = out["detect_us"] - out["band_maxima_us"] - out["statistics_us"] - 2 * out["one_led_measurement_us"]
    return out


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--reps", type=int, default=2000)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    load0 = os.getloadavg()
    runs = [one_run(args.reps) for _ in range(args.runs)]
    load1 = os.getloadavg()
    print(f"command: python scripts/profile_detect.py --runs {args.runs} --reps {args.reps}")
    print(f"load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    print("| part | median µs | lowest-highest run |")
    print("|---|---|---|")
    for key in runs[0]:
        v = sorted(r[key] for r in runs)
        print(f"| {key} | {statistics.median(v):.1f} | {v[0]:.1f}-{v[-1]:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
