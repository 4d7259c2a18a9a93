#!/usr/bin/env python
"""Detection of LEDs as real cameras show them (issue 19): saturation, bloom, compression.

For each kind of LED image below, ``--pairs`` frame pairs (each its own
random scene: the paper's rigs at 3.5-6.5 m, 1600x1200 C905-like cameras,
as ``markercl simulate`` makes them, rendered in memory) are detected
(:func:`markercl.detect.detect_pair`) and solved (:func:`markercl.solver.solve`,
as ``markercl solve`` does), and compared with the true pose:

* **solved**: detection ``ok`` and the solver ``ok``;
* **median / p90 position error** of the solved pairs (mm), and the median's
  ratio to the plain spots' (the issue asks for at most 1.5);
* **ok but > 5 cm off**: solved pairs whose position is more than 5 cm from
  the truth (must be 0: a confident wrong pose is the worst failure);
* the statuses of the pairs not solved.

The parameters of each kind are drawn per pair over wide ranges (the kinds
are families, not one image), from ``--seed``:

==============================  =================================================================
plain                           Gaussian spots, sigma 1.6 px, peak 0.3-0.9 of full scale
defocused                       Gaussian spots, sigma 2.5-4 px, peak 0.15-0.8
core + faint halo               sigma 1.1-2 px, peak 0.4-0.95, 3-15 % of the light in a Moffat
                                halo of radius 3-12 px, power 1.5-3
motion streak                   sigma 0.9-1.6 px, a 6-16 px streak (one direction per image) of
                                constant brightness, 0.3-0.9 of full scale for an 11 px streak
plain, JPEG q75                 as plain, JPEG quality 75, grey or colour (4:2:0)
saturated plateau 3-8 px        a diffuser's disc (2-7 px) blurred by sigma 0.7-1.6 px, exposed
                                3-60 x full scale: a clipped plateau 3-8 px across, no halo
saturated + bloom halo          the same with a halo (2-12 % of the light, radius 3-15 px)
saturated + bloom, JPEG q75     the same, JPEG quality 75, grey or colour (4:2:0)
column blooming                 saturated + bloom halo, and 5-40 % of the excess charge filling the
                                columns up and down (35-65 % of it upwards), as a CCD blooms
column blooming, JPEG q75       the same, JPEG quality 75
==============================  =================================================================

The first eight are the issue's table; the two blooming kinds are harder (an uneven streak moves the
plateau's centre along the columns; the columns beside it carry the row, faintly).

Every kind also draws the camera's tone curve (linear, or gamma 2.2 as a
webcam writes, in a third of the pairs), the read noise (1-3 grey levels),
the background (0.5-4 % of full scale) and the full well (2000-20000 e-).

Usage::

    python scripts/study_real_leds.py                 # 24 pairs per kind
    python scripts/study_real_leds.py --pairs 60 --only saturated_bloom_jpeg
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

KINDS = {
    "plain": "plain spots (sigma 1.6 px)",
    "defocused": "defocused (sigma 2.5-4 px)",
    "halo": "bright core with a faint halo",
    "motion": "motion streak 6-16 px",
    "plain_jpeg": "plain spots, JPEG quality 75",
    "saturated": "saturated plateau 3-8 px, no halo",
    "saturated_bloom": "saturated plateau with a bloom halo",
    "saturated_bloom_jpeg": "saturated with bloom, JPEG quality 75",
    "column_bloom": "saturated, blooming along the columns",
    "column_bloom_jpeg": "saturated, blooming along the columns, JPEG quality 75",
}
FOCAL_PX = 1303.0  # the C905-like 1600x1200 camera of 75 degrees diagonal (docs/simulator.md)


def kind_options(kind: str, rng: np.random.Generator) -> dict:
    """The :class:`markercl.sim.scene.SimConfig` options of one pair of ``kind``."""
    o = dict(
        read_noise=float(rng.uniform(1.0, 3.0)),
        background=float(rng.uniform(0.005, 0.04)),
        full_well=float(rng.uniform(2000.0, 20000.0)),
        gamma=2.2 if rng.random() < 1.0 / 3.0 else 1.0,
    )
    if kind in ("plain", "plain_jpeg"):
        o.update(led_blur_px=1.6, led_size=0.0, led_brightness=float(rng.uniform(0.3, 0.9)))
    elif kind == "defocused":
        o.update(led_blur_px=float(rng.uniform(2.5, 4.0)), led_size=0.0, led_brightness=float(rng.uniform(0.15, 0.8)))
    elif kind == "halo":
        r = float(rng.uniform(3.0, 12.0))
        o.update(
            led_blur_px=float(rng.uniform(1.1, 2.0)),
            led_size=0.0,
            led_brightness=float(rng.uniform(0.4, 0.95)),
            led_halo=float(rng.uniform(0.03, 0.15)),
            led_halo_px=(r, r),
            led_halo_beta=float(rng.uniform(1.5, 3.0)),
        )
    elif kind == "motion":
        # constant brightness along the streak, as bright as a still spot (the longer exposure that makes
        # the streak also collects the light): the Gaussian's peak scaled by the streak's length over its
        # width; the length itself is drawn per image
        s = float(rng.uniform(0.9, 1.6))
        o.update(
            led_blur_px=s,
            led_size=0.0,
            led_brightness=float(rng.uniform(0.3, 0.9)) * 11.0 / (np.sqrt(2 * np.pi) * s),
            motion_blur_px=(6.0, 16.0),
        )
    else:  # saturated kinds: a diffuser's disc, 2-7 px across at 5 m
        o.update(
            led_profile="disc",
            led_size=float(rng.uniform(2.0, 7.0)) * 5.0 / FOCAL_PX,
            led_blur_px=float(rng.uniform(0.7, 1.6)),
            led_brightness=float(np.exp(rng.uniform(np.log(3.0), np.log(60.0)))),
        )
        if kind != "saturated":
            r = float(rng.uniform(3.0, 15.0))
            o.update(
                led_halo=float(rng.uniform(0.02, 0.12)),
                led_halo_px=(r, r),
                led_halo_beta=float(rng.uniform(1.5, 3.0)),
            )
        if kind.startswith("column_bloom"):
            o.update(column_bloom=float(rng.uniform(0.05, 0.4)), column_bloom_up=float(rng.uniform(0.35, 0.65)))
    if kind.endswith("jpeg"):
        o.update(jpeg_quality=75, color=bool(rng.random() < 0.5))
    return o


def render_pair(kind: str, seed: int, i: int):
    """``(scene, frame)``: pair ``i`` of ``kind`` (its own scene, frame 0)."""
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    prng = np.random.default_rng([seed, list(KINDS).index(kind), i])
    opts = kind_options(kind, prng)
    cfg = SimConfig(frames=1, seed=int(prng.integers(2**31)), **opts)
    rng = np.random.default_rng(cfg.seed)
    cam_a, cam_b = make_camera(cfg, "A", rng), make_camera(cfg, "B", rng)
    scene = build_scene(cfg, cam_a, cam_b, rng)
    return scene, render_frame(scene, 0)


def run_kind(kind: str, pairs: int, seed: int, verbose: bool) -> dict:
    from markercl.detect import DetectorConfig, detect_pair
    from markercl.solver import solve

    cfg_det = DetectorConfig()
    errs, stat, bad_ok = [], Counter(), []
    t_det = []
    for i in range(pairs):
        scene, fr = render_pair(kind, seed, i)
        t0 = time.perf_counter()
        det = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, cfg_det)
        t_det.append(time.perf_counter() - t0)
        sel = det.selection
        status = sel.status
        if sel.ok:
            r = solve(
                sel.uv_a,
                sel.uv_b,
                scene.rig_a,
                scene.rig_b,
                sigma_px=sel.sigma.reshape(1, 2, 2),
                closed_form_init=sel.closed_form,
                rays=(sel.rays_a[None], sel.rays_b[None]),
            )
            status = "ok" if r.status[0] == "ok" else f"solve_{r.status[0]}"
            if status == "ok":
                e = float(np.linalg.norm(r.t_ab[0] - fr.t_ab))
                errs.append(e)
                if e > 0.05:
                    bad_ok.append((i, e))
                    print(f"  {kind} pair {i}: ok but {1e3 * e:.0f} mm off ({sel.detail})", file=sys.stderr)
        stat[status] += 1
        if verbose and status != "ok":
            print(f"  {kind} pair {i}: {status}: {sel.detail}", file=sys.stderr)
    e = np.array(errs)
    return dict(
        kind=kind,
        pairs=pairs,
        solved=int(stat["ok"]),
        median_mm=1e3 * float(np.median(e)) if e.size else float("nan"),
        p90_mm=1e3 * float(np.percentile(e, 90)) if e.size else float("nan"),
        bad_ok=len(bad_ok),
        stat=stat,
        ms=1e3 * float(np.median(t_det)),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=24)
    ap.add_argument("--seed", type=int, default=19)
    ap.add_argument("--only", nargs="*", default=None, choices=sorted(KINDS))
    ap.add_argument("--verbose", "-v", action="store_true", help="say why each unsolved pair failed")
    args = ap.parse_args(argv)
    names = args.only or list(KINDS)
    print(
        f"command: python scripts/study_real_leds.py --pairs {args.pairs} --seed {args.seed}"
        + (f" --only {' '.join(names)}" if args.only else "")
    )
    print()
    print(
        "| LEDs drawn as | pairs solved | median position error (mm) | vs plain | p90 (mm) | ok but > 5 cm off "
        "| not solved | detect ms/pair |"
    )
    print("|---|---|---|---|---|---|---|---|")
    plain = None
    for name in names:
        r = run_kind(name, args.pairs, args.seed, args.verbose)
        if name == "plain":
            plain = r["median_mm"]
        ratio = f"{r['median_mm'] / plain:.2f}" if plain else ""
        rest = ", ".join(f"{k} {v}" for k, v in sorted(r["stat"].items(), key=lambda kv: -kv[1]) if k != "ok") or "-"
        print(
            f"| {KINDS[name]} | {r['solved']}/{r['pairs']} ({100.0 * r['solved'] / r['pairs']:.0f} %) | "
            f"{r['median_mm']:.1f} | {ratio} | {r['p90_mm']:.1f} | {r['bad_ok']} | {rest} | {r['ms']:.1f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
