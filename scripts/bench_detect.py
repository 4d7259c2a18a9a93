#!/usr/bin/env python
"""Detection benchmark (part of ``scripts/bench.py``): one 1600x1200 frame, one core.

Metrics, medians over interleaved repetitions of the same frame in one run:

* ``threshold_ms_per_frame``: one ``cv2.threshold`` pass over the frame
  (the yardstick of "one pass of cheap whole-frame operations");
* ``detect_ms_per_frame``: :func:`markercl.detect.detect_blobs`, full frame,
  default configuration, on a paper-like frame (two LEDs, sensor noise);
* ``detect_over_threshold``: their ratio (target: at most 2.5, issue 16), and
  ``detect_over_threshold_cold`` the same with the frame out of the cache;
* ``detect_refl_over_threshold``: the same on the frame with one floor
  reflection beside the two LEDs (``detect_refl_ms_per_frame``), against a
  threshold pass over that frame;
* ``detect_clutter_ms_per_frame``: the same frame with three distractors
  (a floor reflection, a lamp, a small bright blob) and ten hot pixels;
* ``detect_roi_ms_per_frame``: detection in a region of interest around the
  two LEDs (what ``use_roi`` does with a prior);
* ``whole_frame_pass_ms``: the whole-frame part of detection alone (the
  maxima of the bands of 8 rows, the background and noise statistics, the
  bright bands: ``markercl.detect.blobs._bright_bands``), and its ratio to
  the threshold pass; the rest is work in small windows around the bright
  pixels;
* ``detect_weighted_ms_per_frame``: detection with the plain intensity-
  weighted centroid instead of the windowed one (the default);
* ``choose_leds_ms_per_pair``: LED choice and labels for one pair of frames
  (two LEDs per image), including the solver's consistency test (the fast
  path for two blobs per image; target at most 0.3 ms, issue 16), and
  ``choose_leds_general_ms_per_pair`` the general path on the same blobs
  (``markercl.detect.select._choose_general``, timed alternately);
* ``detect_pair_ms``: two detections plus the choice on a simulated pair
  (the detection part of the per-pair latency budget of 5 ms);
* ``choose_leds_python_ms_per_pair`` (when numba is installed, the ``fast``
  extra): ``choose_leds`` with the closed form's Python kernel instead of the
  compiled one (``markercl._compiled.set_compiled(False)``), timed
  alternately with the rest;
* ``detect_python_ms_per_frame``, ``detect_python_over_threshold`` (when numba
  is installed): the two-LED detection with the Python window pass instead of
  the compiled one (``markercl.detect._window_numba``), interleaved with the
  rest, and ``compiled_window_speedup`` the median of the paired ratios
  Python / compiled.

Every timed call starts from the same state: 8 MB of other data read
through the cache, then the frame read once (in cache and clean, as after
decoding). ``detect_over_threshold_cold`` repeats the two main calls with the
frame out of the cache too (32 MB read before each). Ratios are medians of
the per-repetition ratios (the two calls timed a few milliseconds apart),
which follow the shared machine's speed as it drifts during the run.

An earlier version timed the threshold pass right after a detection had read
the frame, and the detection right after the threshold pass had written a
1.9 MB result: that order favoured the threshold pass (the same detector
measured 3.1-3.2 that way and 2.5 from equal starts, in one session).

Run alone: ``python scripts/bench_detect.py [--quick]``.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # small matrices: one BLAS thread
    os.environ.setdefault(_v, "1")

import sys
import time

import numpy as np


def _frames():
    from markercl.sim.render import HotPixels, SensorNoise, Spots, render_image

    rng = np.random.default_rng(7)
    W, H = 1600, 1200
    leds = Spots.make([[712.4, 588.3], [851.9, 596.7]], 1.05, peak=0.7)
    noise = SensorNoise(read_noise=1.5 / 255, black_level=2 / 255)
    clean = render_image(W, H, leds, background=0.01, noise=noise, rng=rng)
    clutter_spots = Spots.concat(
        leds,
        Spots.make([[716.0, 660.0]], np.array([[3.0, 1.2]]), flux=0.1 * leds.flux[0], angle=np.pi / 2),  # reflection
        Spots.make([[300.0, 250.0]], np.array([[25.0, 20.0]]), peak=0.8),  # lamp
        Spots.make([[1200.0, 900.0]], 1.4, peak=0.5),  # small bright blob
    )
    hot = HotPixels.random(W, H, 10, rng)
    clutter = render_image(W, H, clutter_spots, background=0.01, noise=noise, rng=rng, hot_pixels=hot)
    return clean, clutter, leds.uv_px


def _reflection_frame():
    """The paper-like frame with one floor reflection below the left LED (a tenth of its light)."""
    from markercl.sim.render import SensorNoise, Spots, render_image

    rng = np.random.default_rng(8)
    leds = Spots.make([[712.4, 588.3], [851.9, 596.7]], 1.05, peak=0.7)
    spots = Spots.concat(
        leds, Spots.make([[716.0, 660.0]], np.array([[3.0, 1.2]]), flux=0.1 * leds.flux[0], angle=np.pi / 2)
    )
    noise = SensorNoise(read_noise=1.5 / 255, black_level=2 / 255)
    return render_image(1600, 1200, spots, background=0.01, noise=noise, rng=rng)


def _median_ms(times) -> float:
    return 1e3 * float(np.median(times))


def run(quick: bool = False) -> list[tuple[str, float, str]]:
    import cv2

    from markercl.detect import DetectorConfig, detect_blobs, roi_around
    from markercl.detect.blobs import _bright_bands
    from markercl.detect.segment import _window_kernel
    from markercl.solver import _scalar

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        clean, clutter, uv = _frames()
        refl = _reflection_frame()
        cfg = DetectorConfig()
        reps = 60 if quick else 400
        cfg_w = DetectorConfig(centroid="weighted")
        roi = roi_around(uv, (clean.shape[1], clean.shape[0]), cfg.roi_margin_px)
        ops = {  # name: (source frame, operation on the freshly written input buffer)
            "thr": (clean, lambda a: cv2.threshold(a, 20, 255, cv2.THRESH_BINARY)),
            "det": (clean, lambda a: detect_blobs(a, cfg)),
            "thr_refl": (refl, lambda a: cv2.threshold(a, 20, 255, cv2.THRESH_BINARY)),
            "refl": (refl, lambda a: detect_blobs(a, cfg)),
            "clu": (clutter, lambda a: detect_blobs(a, cfg)),
            "roi": (clean, lambda a: detect_blobs(a, cfg, roi=roi)),
            "pass": (clean, lambda a: _bright_bands(a, cfg)),
            "w": (clean, lambda a: detect_blobs(a, cfg_w)),
        }
        compiled = _window_kernel(clean, cfg) is not None  # the window pass compiled (the fast extra)
        if compiled:

            def python_pass(a):  # the same detection with the Python window pass
                before = _scalar.set_compiled(False)
                try:
                    return detect_blobs(a, cfg)
                finally:
                    _scalar.set_compiled(before)

            ops["py"] = (clean, python_pass)
        evict = np.ones(32 << 20, dtype=np.uint8)  # more than the L2 cache of any current CPU
        t = {name: [] for name in ops}
        t_cold = {"thr": [], "det": []}
        for i in range(20 + reps):  # 20 warm-up repetitions
            for name, (src, op) in ops.items():
                # the same start for every call: other data through the cache, then the frame read once
                # (in cache and clean, as after decoding; no dirty lines left for the timed call to write back)
                evict[: 8 << 20].max()
                src.max()
                t0 = time.perf_counter()
                op(src)
                if i >= 20:
                    t[name].append(time.perf_counter() - t0)
            for name in t_cold:  # the frame, too, out of the cache
                evict.max()
                t0 = time.perf_counter()
                ops[name][1](ops[name][0])
                if i >= 20:
                    t_cold[name].append(time.perf_counter() - t0)
        t = {name: np.asarray(v) for name, v in t.items()}
        t_cold = {name: np.asarray(v) for name, v in t_cold.items()}
        thr, det = _median_ms(t["thr"]), _median_ms(t["det"])
        rows = [
            ("threshold_ms_per_frame", thr, "one cv2.threshold pass, 1600x1200 uint8, 1 thread"),
            ("detect_ms_per_frame", det, "detect_blobs, full frame, 2 LEDs, 1 thread"),
            (
                "detect_over_threshold",
                float(np.median(t["det"] / t["thr"])),
                "median of paired ratios, same run (target <= 2.5)",
            ),
            ("detect_refl_ms_per_frame", _median_ms(t["refl"]), "detect_blobs, 2 LEDs + one floor reflection"),
            (
                "detect_refl_over_threshold",
                float(np.median(t["refl"] / t["thr_refl"])),
                "the same frame's threshold pass, paired ratios (target <= 2.5)",
            ),
            (
                "detect_over_threshold_cold",
                float(np.median(t_cold["det"] / t_cold["thr"])),
                "the same with the frame out of the cache",
            ),
            ("detect_clutter_ms_per_frame", _median_ms(t["clu"]), "3 distractors + 10 hot pixels"),
            ("detect_roi_ms_per_frame", _median_ms(t["roi"]), "region of interest around the LEDs"),
            ("whole_frame_pass_ms", _median_ms(t["pass"]), "band maxima + statistics (the whole-frame part)"),
            ("whole_frame_pass_over_threshold", float(np.median(t["pass"] / t["thr"])), "median of paired ratios"),
            ("detect_weighted_ms_per_frame", _median_ms(t["w"]), "plain weighted centroid instead of windowed"),
        ]
        if compiled:
            rows += [
                ("detect_python_ms_per_frame", _median_ms(t["py"]), "detect_blobs with the Python window pass"),
                (
                    "detect_python_over_threshold",
                    float(np.median(t["py"] / t["thr"])),
                    "the same against the threshold pass, paired ratios",
                ),
                (
                    "compiled_window_speedup",
                    float(np.median(t["py"] / t["det"])),
                    "Python / compiled window pass, paired ratios",
                ),
            ]
        rows += _pair_rows(cfg, reps // 2)
        return rows
    finally:
        cv2.setNumThreads(threads)


def _pair_rows(cfg, reps):
    """Choice of the LEDs, and the whole detection path, on a simulated 1600x1200 pair (markercl.sim)."""
    from markercl.detect import choose_leds, detect_blobs, detect_pair
    from markercl.detect.select import _choose_general
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import SimConfig, build_scene, make_camera
    from markercl.solver import _scalar as S

    sc = SimConfig(frames=1, seed=3)
    rng = np.random.default_rng(sc.seed)
    cam_a, cam_b = make_camera(sc, "A", rng), make_camera(sc, "B", rng)
    scene = build_scene(sc, cam_a, cam_b, rng)
    fr = render_frame(scene, 0)
    ba, bb = detect_blobs(fr.image_a, cfg), detect_blobs(fr.image_b, cfg)
    for _ in range(5):
        choose_leds(ba, bb, scene.rig_a, scene.rig_b, cfg)
    compiled = S._compiled() is not None  # the closed forms compiled by numba (the fast extra)
    t_sel, t_gen, t_pair, t_py = [], [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        choose_leds(ba, bb, scene.rig_a, scene.rig_b, cfg)
        t1 = time.perf_counter()
        _choose_general(ba, bb, scene.rig_a, scene.rig_b, cfg, None)
        t2 = time.perf_counter()
        detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, cfg)
        t3 = time.perf_counter()
        t_sel.append(t1 - t0)
        t_gen.append(t2 - t1)
        t_pair.append(t3 - t2)
        if compiled:  # the same choice with the Python kernel of the closed form
            before = S.set_compiled(False)
            t4 = time.perf_counter()
            choose_leds(ba, bb, scene.rig_a, scene.rig_b, cfg)
            t_py.append(time.perf_counter() - t4)
            S.set_compiled(before)
    return [
        (
            "choose_leds_ms_per_pair",
            _median_ms(t_sel),
            "2 blobs per image: consistency (closed form) + labels, fast path (target <= 0.3)",
        ),
        ("choose_leds_general_ms_per_pair", _median_ms(t_gen), "the same blobs, the general path"),
        ("detect_pair_ms", _median_ms(t_pair), "two 1600x1200 detections + choice (simulated pair)"),
    ] + (
        [("choose_leds_python_ms_per_pair", _median_ms(t_py), "choose_leds with the closed form's Python kernel")]
        if compiled
        else []
    )


if __name__ == "__main__":
    for name, value, note in run(quick="--quick" in sys.argv):
        print(f"{name:<34} {value:>12.4f}  {note}")
