#!/usr/bin/env python3
"""Regenerate the bundled sample dataset ``data/sample/`` and its calibrations ``calib/``.

    python scripts/make_sample.py            # writes data/sample/ and calib/cam_a.yaml, calib/cam_b.yaml

30 frame pairs of the paper's setup (Dugas et al. Section 4: rig A static,
rig B on a tripod at independent poses 3.5-6.5 m away), with a Motive
mocap take. The images are 800x600 (the C905's 800x600 mode, same 75 deg
field of view) rather than 1600x1200 so that the folder stays well under
25 MB: noisy sensor images do not compress, ~0.74 MB per 1600x1200 PNG
against ~0.19 MB at 800x600. A few distractors (dim floor reflections,
small blobs) and hot pixels make the detection realistic but not hard.
``dataset.yaml`` refers to the calibrations as ``../../calib/cam_*.yaml``,
so there is one copy of them. The output is byte-identical for this seed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from markercl.sim.dataset import simulate_dataset  # noqa: E402
from markercl.sim.scene import SimConfig  # noqa: E402

SAMPLE_SEED = 2026
SAMPLE_CONFIG = dict(
    frames=30,
    seed=SAMPLE_SEED,
    width=800,
    height=600,
    distractors=(0, 1),
    distractor_kinds=("reflection", "blob"),
    hot_pixels=10,
)
LIMIT_MB = 25.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "sample")
    ap.add_argument("--calib-dir", type=Path, default=ROOT / "calib")
    args = ap.parse_args(argv)
    cfg = SimConfig(**SAMPLE_CONFIG)
    res = simulate_dataset(args.out, cfg, calib_dir=args.calib_dir, overwrite=True)
    print(res.summary())
    data_dir = args.out.parent
    total = sum(p.stat().st_size for p in data_dir.rglob("*") if p.is_file())
    print(f"{data_dir}: {total / 1e6:.1f} MB in total (limit {LIMIT_MB:.0f} MB)")
    if total / 1e6 >= LIMIT_MB:
        print("error: the sample data is too large", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
