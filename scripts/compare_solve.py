#!/usr/bin/env python
"""The LED choice and the solve of this checkout against an earlier revision, field by field, on the same blobs.

Loads ``markercl.detect`` and ``markercl.pipeline`` of git revision ``REV`` beside the checkout's
(``scripts/_revision.py``: every module, each revision's put in ``sys.modules`` before its calls),
detects the blobs of every image pair once (with the checkout's detector), and gives both
revisions the same blobs: ``choose_leds`` (every field of the
:class:`~markercl.detect.LedSelection`) and the solve of the chosen pixels (``pipeline._solve_one``:
status, detail, pose, covariance, residual). It prints, per field, the number of pairs where the
two differ at all and the largest absolute difference: the check that a change of the fast paths
keeps the outputs bit for bit, or says by how much it does not.

The pairs: a simulated dataset as ``scripts/bench_solve.py`` renders it (48 frames, seed 5, zero
or one distractor per image: pairs of 2 to 4 blobs), the pair of ``scripts/compare_speed.py``, and
with ``--data DIR`` the image pairs of a dataset folder (e.g. the bundled ``data/``).

Usage::

    python scripts/compare_solve.py REV [--frames 48] [--data data/sample] [--sim-dir DIR]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

from _revision import load_revision, markercl_modules, use  # noqa: E402

SELECTION_FIELDS = (
    "status",
    "detail",
    "uv_a",
    "uv_b",
    "sigma_a",
    "sigma_b",
    "cov_a",
    "cov_b",
    "index_a",
    "index_b",
    "labels_by",
    "margin",
    "label_margin",
    "chi2",
    "residual_px",
    "R_ab",
    "t_ab",
    "n_candidates",
    "n_hypotheses",
    "rays_a",
    "rays_b",
)
SOLVE_FIELDS = ("status", "detail", "R_ab", "t_ab", "covariance", "residual_px", "n_hypotheses")


def _pairs(frames: int, data: Path | None, sim_dir: Path | None = None):
    """``(name, image_a, image_b, rig_a, rig_b)`` of the bench's simulated pairs, compare_speed's, ``data``'s."""
    import bench_solve
    import compare_speed

    from markercl.dataset import load_dataset
    from markercl.frames import pair_frames, read_image

    out = []
    img_a, img_b, rig_a, rig_b = compare_speed._pair()
    out.append(("compare_speed", img_a, img_b, rig_a, rig_b))
    roots = []
    with tempfile.TemporaryDirectory(prefix="markercl-cmp-") as tmp:
        if frames > 0:
            sim = sim_dir if sim_dir is not None else Path(tmp) / "ds"
            if not (sim / "dataset.yaml").exists():
                bench_solve._simulate(sim, frames)
            roots.append(("bench", sim))
        if data is not None:
            roots.append(("data", data))
        for tag, root in roots:
            ds = load_dataset(root)
            for p in pair_frames(ds).pairs:
                if p.image_a is None or p.image_b is None:
                    continue
                a, b = read_image(p.image_a), read_image(p.image_b)
                out.append((f"{tag}/{p.frame}", a, b, ds.rig_a, ds.rig_b))
    return out


def _diff(a, b) -> float | None:
    """0.0 when identical, the largest absolute difference of differing numbers, ``inf`` for differing
    shapes or non-numbers; None for two Nones."""
    if a is None or b is None:
        return None if a is None and b is None else math.inf
    if isinstance(a, str) or isinstance(b, str) or isinstance(a, tuple):
        return 0.0 if a == b else math.inf
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return math.inf
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    if np.all(same):
        return 0.0
    d = np.abs(a - b)[~same]
    return float(np.max(np.where(np.isfinite(d), d, np.inf)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare with (e.g. main, a commit id)")
    ap.add_argument("--frames", type=int, default=48, help="simulated bench frames (0: none)")
    ap.add_argument("--data", type=Path, default=None, help="also a dataset folder (e.g. data/sample)")
    ap.add_argument("--sim-dir", type=Path, default=None, help="keep (or reuse) the simulated frames here")
    args = ap.parse_args(argv)
    import markercl.detect as new_det
    import markercl.pipeline as new_pipe

    old_mods, new_mods = load_revision(args.rev), markercl_modules()
    old_pipe, old_det = old_mods["markercl.pipeline"], old_mods["markercl.detect"]
    mods = {id(old_det): old_mods, id(new_det): new_mods, id(old_pipe): old_mods, id(new_pipe): new_mods}

    def run(module, fn, *a, **k):  # a revision's function, with its own modules behind its imports at call time
        use(mods[id(module)])
        try:
            return getattr(module, fn)(*a, **k)
        finally:
            use(new_mods)

    stats: dict[str, list] = {}

    def record(name, d):
        n, worst = stats.setdefault(name, [0, 0.0])[:2]
        if d is not None and d != 0.0:
            stats[name] = [n + 1, max(worst, d)]

    pairs = _pairs(args.frames, args.data, args.sim_dir)
    cfg = new_det.DetectorConfig()
    for _name, img_a, img_b, rig_a, rig_b in pairs:
        det = new_det.detect_pair(img_a, img_b, rig_a, rig_b, cfg)
        ba, bb = det.blobs_a, det.blobs_b
        sels = [run(m, "choose_leds", ba, bb, rig_a, rig_b) for m in (old_det, new_det)]
        for f in SELECTION_FIELDS:
            record(f"choose_leds.{f}", _diff(getattr(sels[0], f), getattr(sels[1], f)))
        if not sels[0].ok or not sels[1].ok:
            continue
        res = []
        for pipe, sel in zip((old_pipe, new_pipe), sels):
            sigma = np.stack([sel.sigma_a, sel.sigma_b])
            res.append(run(pipe, "_solve_one", sel.uv_a, sel.uv_b, rig_a, rig_b, sigma, True, selection=sel))
        for f in SOLVE_FIELDS:
            record(f"solve.{f}", _diff(getattr(res[0], f), getattr(res[1], f)))
    print(f"{args.rev} (old) against this checkout (new), {len(pairs)} image pairs, the same blobs")
    print(f"{'field':<28} {'pairs differing':>16} {'max abs diff':>14}")
    for f, (n, worst) in stats.items():
        print(f"{f:<28} {n:>16d} {worst:>14.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
