#!/usr/bin/env python
"""Calibration benchmark (part of ``scripts/bench.py``): 800x600 views of a 9x6 board.

Metrics, medians over the views of one run:

* ``calib_render_ms_per_view``: :meth:`BoardRenderer.render` (2 x 2 samples per
  pixel, rays cached), k1 = -0.30 camera;
* ``calib_detect_ms_per_view``: :func:`markercl.calibration.detect_board` on a
  view that shows the board (SB, cornerSubPix, validation);
* ``calib_detect_miss_ms``: the same on a view without a board (what an
  unusable image costs: both detectors give up);
* ``calib_fit_ms``: :func:`calibrate_detections` on 15 views (6 with --quick; fit,
  corner rejection, uncertainties, report);
* ``calib_detect_over_fit``: detection of 15 views over the fit.

Run alone: ``python scripts/bench_calibrate.py [--quick]``.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _ms(fn, reps):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(ts))


def run(quick: bool = False) -> list[tuple[str, float, str]]:
    from markercl.calibration import Board, calibrate_detections, detect_board
    from markercl.sim import checkerboard as sim

    n = 6 if quick else 15
    board = Board("checkerboard", 9, 6, 0.03)
    cam = sim.preset_camera("radtan")
    r = sim.BoardRenderer(cam, 2)
    _ = r.rays  # the ray cache is built once per camera; not part of the per-view cost
    poses = sim.random_board_poses(cam, board, n, np.random.default_rng(1))
    render = [_ms(lambda: r.render(board, R, t, blur_px=0.7), 1) for R, t in poses]  # noqa: B023
    rng = np.random.default_rng(2)
    images = [r.render(board, R, t, blur_px=0.7, noise=2.0, rng=rng) for R, t in poses]
    detect = [_ms(lambda: detect_board(img, board), 1 if quick else 3) for img in images]  # noqa: B023
    blank = np.clip(110 + rng.normal(0, 2, images[0].shape), 0, 255).astype(np.uint8)
    miss = _ms(lambda: detect_board(blank, board), 1 if quick else 3)
    dets = [(f"v{k}", detect_board(img, board)) for k, img in enumerate(images)]
    fit = _ms(lambda: calibrate_detections(dets, board, cam.size), 1 if quick else 3)
    det_total = float(np.sum(detect))
    return [
        ("calib_render_ms_per_view", float(np.median(render)), "ms, 800x600, 2x2 samples/px"),
        ("calib_detect_ms_per_view", float(np.median(detect)), "ms, board found"),
        ("calib_detect_miss_ms", miss, "ms, no board in the image"),
        ("calib_fit_ms", fit, f"ms, {n} views: fit + corner rejection + report"),
        ("calib_detect_over_fit", det_total / fit, f"detection of {n} views / fit"),
    ]


if __name__ == "__main__":
    for name, value, note in run(quick="--quick" in sys.argv):
        print(f"{name:<34} {value:14.3f}  {note}")
