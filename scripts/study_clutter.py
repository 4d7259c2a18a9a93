#!/usr/bin/env python
"""Clutter and L/R identification studies of LED detection on simulated runs.

Each run is a simulated dataset (``markercl.sim``: the same scenes and images
``markercl simulate`` writes, rendered in memory instead of as PNG files),
detected frame by frame with :func:`markercl.detect.detect_pair` (the
previous frame's selection as prior), and compared with the truth:

* **right LEDs**: status ``ok`` and each of the four chosen pixels within
  1 px of the true projection of the right LED with the right label;
* **confidently wrong**: status ``ok`` but not right (must be 0);
* **wrong pose**: status ``ok`` and the refined pose
  (:func:`markercl.solver.solve` on the chosen pixels) off by more than 5
  degrees or 10 % of the range (must be 0).

Runs (``--only`` to pick some):

``clean``       paper geometry, no distractors
``clutter``     1-3 distractors per image (reflections, lamps, small blobs)
``clutter_hot`` 1-3 distractors and 20 hot pixels per camera
``dropped``     1-3 distractors and each LED missing with probability 0.1
``roll45``      facing upright rigs, roll of B about the line of sight up to +-45 deg
``roll90``      the same up to +-90 deg (beyond the upright rule's reach: ambiguous, not wrong)
``roll180_color``  roll up to +-180 deg, distinct LED colours (L red, R green), colour rule
``roll180_temporal``  roll up to +-180 deg, smooth motion at 15 Hz, temporal rule then upright
``real_clutter``  LEDs as real cameras show them: a 15 mm diffuser clipped into a plateau (x20) with an 8 %
                halo, and 1-3 distractors
``real_clutter_jpeg``  the same, JPEG quality 75
``real_dropped_jpeg``  the same, and each LED missing with probability 0.1
``real_motion``  smooth motion at 15 Hz with 4-12 px motion streaks, and 1-3 distractors

Usage::

    python scripts/study_clutter.py                 # all runs, 400 frames each
    python scripts/study_clutter.py --frames 1000 --only clutter
    python scripts/study_clutter.py --quick         # 40 frames each (smoke test)

Prints one Markdown table (the one in docs/detection.md) and the command.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # small matrices: one BLAS thread
    os.environ.setdefault(_v, "1")

import argparse
import sys
import time
from collections import Counter

import numpy as np

_REAL = dict(led_profile="disc", led_size=0.015, led_brightness=20.0, led_halo=0.08, led_halo_px=(4.0, 10.0))
RUNS = {
    "clean": dict(),
    "clutter": dict(distractors=(1, 3)),
    "clutter_hot": dict(distractors=(1, 3), hot_pixels=20),
    "dropped": dict(distractors=(1, 3), drop_prob=0.1),
    "roll45": dict(roll=(-45.0, 45.0)),
    "roll90": dict(roll=(-90.0, 90.0)),
    "roll180_color": dict(roll=(-180.0, 180.0), led_colors=("distinct",)),
    "roll180_temporal": dict(roll=(-180.0, 180.0), motion="smooth"),
    # LEDs as real cameras show them (issue 19): clipped discs with a halo, JPEG q75, with the clutter
    "real_clutter": dict(distractors=(1, 3), **_REAL),
    "real_clutter_jpeg": dict(distractors=(1, 3), jpeg_quality=75, **_REAL),
    "real_dropped_jpeg": dict(distractors=(1, 3), drop_prob=0.1, jpeg_quality=75, **_REAL),
    "real_motion": dict(distractors=(1, 3), motion="smooth", motion_blur_px=(4.0, 12.0), led_brightness=2.0),
}
DETECT = {
    "roll180_color": dict(identify=("color", "upright"), led_colors="distinct"),
    "roll180_temporal": dict(identify=("temporal", "upright")),
}


def run_one(name: str, frames: int, seed: int) -> dict:
    from markercl.detect import DetectorConfig, detect_pair, parse_led_colors
    from markercl.geometry import rotation_distance
    from markercl.sim.dataset import render_frame
    from markercl.sim.render import HotPixels
    from markercl.sim.scene import SimConfig, build_scene, make_camera
    from markercl.solver import solve

    cfg = SimConfig(frames=frames, seed=seed, **RUNS[name])
    rng = np.random.default_rng(cfg.seed)
    cam_a, cam_b = make_camera(cfg, "A", rng), make_camera(cfg, "B", rng)
    scene = build_scene(cfg, cam_a, cam_b, rng)
    hot = (None, None)
    if cfg.hot_pixels:
        hr = np.random.default_rng([seed, 99])
        hot = tuple(HotPixels.random(c.width, c.height, cfg.hot_pixels, hr) for c in (cam_a, cam_b))
    dkw = dict(DETECT.get(name, {}))
    if "led_colors" in dkw:
        dkw["led_colors"] = parse_led_colors(dkw["led_colors"])
    dcfg = DetectorConfig(**dkw)
    stat, by = Counter(), Counter()
    right = wrong_ok = wrong_pose = all_visible = right_visible = 0
    prior, age = None, 0
    t_det = []
    for k in range(frames):
        fr = render_frame(scene, k, hot)
        t0 = time.perf_counter()
        det = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, dcfg, prior=prior)
        t_det.append(time.perf_counter() - t0)
        sel = det.selection
        if sel.ok:  # the last ok selection is the prior for up to 3 frames, as in markercl detect
            prior, age = sel, 0
        age += 1
        if age > 3:
            prior = None
        stat[sel.status] += 1
        vis = bool(np.all(fr.visible))
        if vis and not sel.ok:
            print(f"  {name} frame {k}: all LEDs visible, {sel.status}: {sel.detail}", file=sys.stderr)
        all_visible += vis
        if sel.ok:
            by[sel.labels_by] += 1
            err = np.linalg.norm(sel.uv - fr.uv_px, axis=2)
            ok_leds = bool(vis and np.all(err < 1.0))
            right += ok_leds
            right_visible += ok_leds
            if not ok_leds:
                wrong_ok += 1
                print(
                    f"  {name} frame {k}: ok but wrong: errors {np.round(err, 2).tolist()} px, margin "
                    f"{sel.margin:.3g}, labels by {sel.labels_by}",
                    file=sys.stderr,
                )
            r = solve(sel.uv_a, sel.uv_b, scene.rig_a, scene.rig_b, sigma_px=sel.sigma.reshape(1, 2, 2))
            if r.status[0] == "ok":
                rot = float(np.degrees(rotation_distance(r.R_ab[0], fr.R_ab)))
                pos = float(np.linalg.norm(r.t_ab[0] - fr.t_ab) / np.linalg.norm(fr.t_ab))
                if rot > 5.0 or pos > 0.1:
                    wrong_pose += 1
    return dict(
        name=name,
        frames=frames,
        all_visible=all_visible,
        right=right,
        right_visible=right_visible,
        wrong_ok=wrong_ok,
        wrong_pose=wrong_pose,
        stat=stat,
        by=by,
        ms=1e3 * float(np.median(t_det)),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--only", nargs="*", default=None, choices=sorted(RUNS))
    ap.add_argument("--quick", action="store_true", help="40 frames per run")
    args = ap.parse_args(argv)
    frames = 40 if args.quick else args.frames
    names = args.only or list(RUNS)
    print(
        f"command: python scripts/study_clutter.py --frames {frames} --seed {args.seed}"
        + (f" --only {' '.join(names)}" if args.only else "")
    )
    print()
    print(
        "| run | frames | all 4 LEDs visible | right LEDs (of all frames) | right (of all-visible) | "
        "confidently wrong | wrong pose | statuses | labels by | detect ms/pair |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        r = run_one(name, frames, args.seed)
        st = ", ".join(f"{k} {v}" for k, v in sorted(r["stat"].items(), key=lambda kv: -kv[1]))
        by = ", ".join(f"{k} {v}" for k, v in sorted(r["by"].items(), key=lambda kv: -kv[1]))
        pv = 100.0 * r["right_visible"] / max(r["all_visible"], 1)
        print(
            f"| {name} | {r['frames']} | {r['all_visible']} | {r['right']} ({100.0 * r['right'] / frames:.1f} %) | "
            f"{pv:.1f} % | {r['wrong_ok']} | {r['wrong_pose']} | {st} | {by} | {r['ms']:.2f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
