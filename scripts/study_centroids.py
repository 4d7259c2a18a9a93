#!/usr/bin/env python
"""Centroid accuracy of LED detection on paper-like simulated images, by estimator.

Images: ``markercl.sim`` scenes (the images ``markercl simulate`` writes,
rendered in memory): Logitech-C905-like 1600x1200 cameras, the paper's rigs
at 3.5-6.5 m, LED spots of sigma ~1 px, 8-bit, sensor noise (defaults of
``docs/simulator.md``), plus variants. Every LED the simulator drew is
matched to the nearest detected blob; the error is the distance (px) between
the centroid and the true (distorted) projection in ``truth_centroids``.

Estimators (``DetectorConfig.centroid``), on the same segmentation:

``windowed``  Gaussian-windowed intensity-weighted centroid (default)
``weighted``  plain intensity-weighted centroid, local background subtracted
``binary``    mean of the pixels above the threshold
``contour``   moments of the component's outer contour polygon

Also the mean of ``e^T C^-1 e`` for the windowed centroid (2 for a calibrated
covariance; unsaturated spots; ``min_sigma_px`` floor off), and, for the
variants of LEDs as real cameras show them (issue 19: a diffuser's disc
clipped into a plateau, a halo, JPEG, column blooming, motion streaks,
defocus), the same over all spots (clipped ones included: the default
estimator measures a clipped spot from its footprint, with its own
covariance; the other estimators take its clipped values as light).

Usage::

    python scripts/study_centroids.py               # 150 frame pairs per variant (600 LEDs)
    python scripts/study_centroids.py --frames 20   # quicker
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import sys

import numpy as np

METHODS = ("windowed", "weighted", "binary", "contour")
VARIANTS = {
    "paper (default)": dict(),
    "dim (brightness 0.3)": dict(led_brightness=0.3),
    "bright, saturated (3.0) + bloom 0.3": dict(led_brightness=3.0, bloom=0.3),
    "16 bit": dict(bit_depth=16),
    "distinct colours (BGR)": dict(led_colors=("distinct",)),
    "blur 2 px": dict(led_blur_px=2.0),
    # LEDs as real cameras show them (issue 19)
    "saturated plateau (15 mm disc, x20)": dict(led_profile="disc", led_size=0.015, led_brightness=20.0),
    "saturated + halo 8 %": dict(
        led_profile="disc", led_size=0.015, led_brightness=20.0, led_halo=0.08, led_halo_px=(4.0, 10.0)
    ),
    "saturated + halo, JPEG q75": dict(
        led_profile="disc",
        led_size=0.015,
        led_brightness=20.0,
        led_halo=0.08,
        led_halo_px=(4.0, 10.0),
        jpeg_quality=75,
    ),
    "saturated + column blooming 0.2": dict(
        led_profile="disc", led_size=0.015, led_brightness=20.0, column_bloom=0.2, column_bloom_up=0.5
    ),
    "plain, JPEG q75": dict(jpeg_quality=75),
    "motion streak 6-16 px": dict(led_brightness=2.0, motion_blur_px=(6.0, 16.0)),
    "defocus disc 2.5 px": dict(defocus_px=2.5, led_brightness=1.5),
}


REAL = ("led_profile", "led_halo", "jpeg_quality", "column_bloom", "motion_blur_px", "defocus_px")


def run_variant(extra: dict, frames: int, seed: int) -> dict:
    from markercl.detect import DetectorConfig, detect_blobs
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    cfg = SimConfig(frames=frames, seed=seed, **extra)
    real = any(k in extra for k in REAL)
    rng = np.random.default_rng(cfg.seed)
    cam_a, cam_b = make_camera(cfg, "A", rng), make_camera(cfg, "B", rng)
    scene = build_scene(cfg, cam_a, cam_b, rng)
    errs = {m: [] for m in METHODS}
    chi2, missed, sat = [], 0, 0
    configs = {m: DetectorConfig(centroid=m, min_sigma_px=0.0 if m == "windowed" else 0.01) for m in METHODS}
    for k in range(frames):
        fr = render_frame(scene, k)
        for ci, img in enumerate((fr.image_a, fr.image_b)):
            truth = fr.uv_px[ci][fr.visible[ci]]
            for m in METHODS:
                b = detect_blobs(img, configs[m])
                if len(b) == 0:
                    missed += len(truth) if m == "windowed" else 0
                    continue
                d = np.linalg.norm(b.uv[:, None, :] - truth[None, :, :], axis=2)
                j = d.argmin(axis=0)
                e = d[j, np.arange(len(truth))]
                found = e < 2.0
                if m == "windowed":
                    missed += int((~found).sum())
                    dv = b.uv[j[found]] - truth[found]
                    us = ~b.saturated[j[found]]
                    sat += int((~us).sum())
                    C = b.cov[j[found]]
                    keep = us if not real else np.ones_like(us)
                    chi2 += list(np.einsum("ni,nij,nj->n", dv, np.linalg.inv(C), dv)[keep])
                errs[m] += list(e[found])
    return dict(errs={m: np.array(v) for m, v in errs.items()}, chi2=np.array(chi2), missed=missed, sat=sat)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"command: python scripts/study_centroids.py --frames {args.frames} --seed {args.seed}")
    print()
    print("| images | LEDs | saturated | estimator | mean px | median px | p95 px | max px | mean e'C^-1e |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, extra in VARIANTS.items():
        r = run_variant(extra, args.frames, args.seed)
        for m in METHODS:
            e = r["errs"][m]
            c2 = f"{r['chi2'].mean():.2f}" if m == "windowed" and r["chi2"].size else ""
            lead = f"{name} | {e.size} (missed {r['missed']}) | {r['sat']}" if m == "windowed" else " | | "
            print(
                f"| {lead} | {m} | {e.mean():.4f} | {np.median(e):.4f} | {np.percentile(e, 95):.4f} | "
                f"{e.max():.4f} | {c2} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
