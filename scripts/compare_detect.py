#!/usr/bin/env python
"""Detection of this checkout against an earlier revision, in one process: time and output.

Loads the ``markercl`` package of git revision ``REV`` (``git archive``) beside
the checkout's, under its own ``sys.modules`` entries, so that both can be
called alternately in one process.

Timing (default): ``detect_blobs`` of both, alternately, on the frames of
``scripts/bench_detect.py`` (two LEDs; three distractors and hot pixels),
every call from the same start as there (8 MB of other data read, then the
frame), in an order reversed every other repetition. Prints the medians and
the median of the paired ratios new / old (and their quartiles):
on a shared machine this is the way to see a change of a few percent, which
separate benchmark runs do not resolve. Run it against ``HEAD`` with a clean
checkout to see the tool's own bias (the checkout against the same code from
the archive): 1.03 on the two-LED frame, 0.98 on the cluttered one, measured
on 2026-12-17, so read a ratio against that, not against 1.

``--check``: the blobs of both, field by field and bit for bit (centroids,
covariances, fluxes, shapes, boxes, rejected candidates and their reasons),
for every centroid estimator, on the images of ``data/sample``, on frames of
the centroid and clutter studies (``scripts/study_centroids.py``,
``scripts/study_clutter.py``: every variant and run, ``--frames`` each, their
seeds), on pairs of every kind of ``scripts/study_real_leds.py`` (saturated, bloomed, JPEG;
``--frames`` each, its seed), and on the benchmark frames; and the LED choice of ``detect_pair`` on
each frame pair. Prints the first differences and exits 1 if there are any:
what a pure refactoring must leave unchanged. With ``--tolerance T`` the floating-point fields
may differ by a relative ``T`` (absolute ``T / 1000``), for a change that sums in another order
(the compiled window pass): every decision (counts, areas, boxes, flags, rejection reasons, the
chosen LEDs and their labels) must still be the same, and the largest difference of each float
field is printed.

Usage::

    python scripts/compare_detect.py REV [--reps 400]
    python scripts/compare_detect.py REV --check [--frames 6] [--tolerance 1e-9]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from _revision import load_revision, markercl_modules, use  # noqa: E402

BLOB_FIELDS = (
    "uv",
    "cov",
    "flux",
    "peak",
    "area",
    "saturated",
    "at_edge",
    "sigma_px",
    "angle",
    "background",
    "bbox",
    "color_bgr",
    "rejected_uv",
    "rejected_reason",
)
SELECTION_FIELDS = ("status", "uv_a", "uv_b", "sigma_a", "sigma_b", "index_a", "index_b", "labels_by", "margin", "chi2")


LARGEST: dict = {}  # field: the largest absolute difference of a float field seen (--tolerance)


def _same(a, b, field: str = "") -> bool:
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, (str, tuple)) or isinstance(b, (str, tuple)):
        return a == b
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind != "f":
        return np.array_equal(a, b)
    tol = ARGS.tolerance if ARGS is not None else 0.0
    if tol > 0 and a.size:
        fin = np.isfinite(a) & np.isfinite(b)
        if fin.any():
            LARGEST[field] = max(LARGEST.get(field, 0.0), float(np.max(np.abs(a[fin] - b[fin]))))
        return np.array_equal(np.isfinite(a), np.isfinite(b)) and np.allclose(a[fin], b[fin], rtol=tol, atol=tol * 1e-3)
    return np.array_equal(a, b, equal_nan=True)


def _images():
    """``(name, image_a, image_b, rigs or None)`` of the sample, the studies' frames and the bench frames."""
    from markercl.dataset import load_dataset
    from markercl.frames import pair_frames, read_image
    from markercl.sim.dataset import render_frame
    from markercl.sim.render import HotPixels
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    ds = load_dataset(ROOT / "data" / "sample")
    for p in pair_frames(ds).pairs:
        yield f"sample {p.frame}", read_image(p.a.path), read_image(p.b.path), (ds.rig_a, ds.rig_b)
    sys.path.insert(0, str(HERE))
    import study_centroids
    import study_clutter
    from bench_detect import _frames

    clean, clutter, _ = _frames()
    yield "bench clean/clutter", clean, clutter, None
    runs = [(f"centroids {k}", v, 5) for k, v in study_centroids.VARIANTS.items()]
    runs += [(f"clutter {k}", v, 11) for k, v in study_clutter.RUNS.items()]
    for name, extra, seed in runs:
        cfg = SimConfig(frames=ARGS.frames, seed=seed, **extra)
        rng = np.random.default_rng(cfg.seed)
        cam_a, cam_b = make_camera(cfg, "A", rng), make_camera(cfg, "B", rng)
        scene = build_scene(cfg, cam_a, cam_b, rng)
        hot = (None, None)
        if cfg.hot_pixels:
            hr = np.random.default_rng([seed, 99])
            hot = tuple(HotPixels.random(c.width, c.height, cfg.hot_pixels, hr) for c in (cam_a, cam_b))
        for k in range(ARGS.frames):
            fr = render_frame(scene, k, hot)
            yield f"{name} frame {k}", fr.image_a, fr.image_b, (scene.rig_a, scene.rig_b)
    import study_real_leds

    for kind in study_real_leds.KINDS:
        for i in range(ARGS.frames):
            scene, fr = study_real_leds.render_pair(kind, 19, i)
            yield f"real LEDs {kind} pair {i}", fr.image_a, fr.image_b, (scene.rig_a, scene.rig_b)


def check(old, new) -> int:
    """Compare the blobs and the choices of both revisions; the number of differences."""
    methods = ("windowed", "weighted", "binary", "contour")
    n_img = n_diff = 0
    for name, img_a, img_b, rigs in _images():
        for which, img in (("A", img_a), ("B", img_b)):
            n_img += 1
            for m in methods:
                use(OLD)
                bo = old.detect_blobs(img, old.DetectorConfig(centroid=m))
                use(NEW)
                bn = new.detect_blobs(img, new.DetectorConfig(centroid=m))
                for f in BLOB_FIELDS:
                    if not _same(getattr(bo, f), getattr(bn, f), f):
                        n_diff += 1
                        if n_diff <= 20:
                            print(f"DIFFERENT {name} image {which} centroid={m}: {f}")
                            print(f"   old {getattr(bo, f)}\n   new {getattr(bn, f)}")
        if rigs is not None:
            use(OLD)
            so = old.detect_pair(img_a, img_b, *rigs).selection
            use(NEW)
            sn = new.detect_pair(img_a, img_b, *rigs).selection
            for f in SELECTION_FIELDS:
                if not _same(getattr(so, f), getattr(sn, f), "selection " + f):
                    n_diff += 1
                    if n_diff <= 20:
                        print(f"DIFFERENT {name} selection: {f}: old {getattr(so, f)} new {getattr(sn, f)}")
    print(f"{n_img} images x {len(methods)} estimators, their pairs' LED choices: {n_diff} differences")
    if LARGEST:
        print(f"largest absolute differences (within the relative tolerance {ARGS.tolerance:g}):")
        for f, d in LARGEST.items():
            print(f"  {f:22s} {d:.3g}")
    return n_diff


def timing(old, new, reps: int) -> None:
    import cv2

    sys.path.insert(0, str(HERE))
    from bench_detect import _frames

    cv2.setNumThreads(1)
    clean, clutter, _ = _frames()
    evict = np.ones(8 << 20, dtype=np.uint8)
    cfg_old, cfg_new = old.DetectorConfig(), new.DetectorConfig()
    ops = {
        "old": (clean, lambda a: old.detect_blobs(a, cfg_old), OLD),
        "new": (clean, lambda a: new.detect_blobs(a, cfg_new), NEW),
        "old_clutter": (clutter, lambda a: old.detect_blobs(a, cfg_old), OLD),
        "new_clutter": (clutter, lambda a: new.detect_blobs(a, cfg_new), NEW),
    }
    t = {k: [] for k in ops}
    names = list(ops)
    for i in range(20 + reps):
        # the order of the four calls reversed every other repetition: neither revision always goes first
        for k in names if i % 2 == 0 else names[::-1]:
            src, op, mods = ops[k]
            use(mods)  # the call's own revision behind its imports at call time (not timed)
            evict.max()
            src.max()
            t0 = time.perf_counter()
            op(src)
            if i >= 20:
                t[k].append(time.perf_counter() - t0)
    t = {k: np.asarray(v) for k, v in t.items()}
    print(f"revision {ARGS.rev} against this checkout, {reps} repetitions, medians:")
    for k, v in t.items():
        print(f"  {k:12s} {1e3 * np.median(v):.3f} ms")
    for label, a, b in (("two LEDs", "new", "old"), ("clutter", "new_clutter", "old_clutter")):
        r = t[a] / t[b]
        q1, q3 = np.percentile(r, [25, 75])
        print(f"  new / old, {label + ':':10s} {np.median(r):.3f} (paired ratios, quartiles {q1:.3f}-{q3:.3f})")


def main(argv=None) -> int:
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare with (e.g. HEAD~3, a commit id)")
    ap.add_argument("--reps", type=int, default=400)
    ap.add_argument("--check", action="store_true", help="compare outputs bit for bit instead of timing")
    ap.add_argument("--frames", type=int, default=6, help="--check: frame pairs per study variant")
    ap.add_argument("--tolerance", type=float, default=0.0, help="--check: relative difference allowed in float fields")
    ARGS = ap.parse_args(argv)
    global OLD, NEW
    import markercl.detect as new

    OLD = load_revision(ARGS.rev)
    NEW = markercl_modules()
    old = OLD["markercl.detect"]
    try:
        if ARGS.check:
            return 1 if check(old, new) else 0
        timing(old, new, ARGS.reps)
    finally:
        use(NEW)
    return 0


ARGS = None
OLD: dict = {}  # the revision's markercl modules, by name
NEW: dict = {}  # the checkout's

if __name__ == "__main__":
    raise SystemExit(main())
