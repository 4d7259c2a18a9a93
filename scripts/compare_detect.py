#!/usr/bin/env python
"""Detection time of this checkout against an earlier revision, interleaved in one process.

Loads ``markercl/detect/blobs.py`` of git revision ``REV`` beside the
current one and times ``detect_blobs`` of both, alternately, on the frames of
``scripts/bench_detect.py`` (two LEDs; three distractors and hot pixels),
every call from the same start as there (8 MB of other data read, then the
frame). Prints the medians and the median of the paired ratios new / old:
on a shared machine this is the way to see a change of a few percent, which
separate benchmark runs do not resolve.

Usage::

    python scripts/compare_detect.py REV [--reps 400]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _load_revision(rev: str):
    src = subprocess.run(
        ["git", "-C", str(HERE.parent), "show", f"{rev}:markercl/detect/blobs.py"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "blobs_at_revision.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("blobs_at_revision", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> int:
    import cv2

    from markercl.detect import blobs as new

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare with (e.g. HEAD~3, a commit id)")
    ap.add_argument("--reps", type=int, default=400)
    args = ap.parse_args(argv)
    old = _load_revision(args.rev)
    sys.path.insert(0, str(HERE))
    from bench_detect import _frames

    cv2.setNumThreads(1)
    clean, clutter, _ = _frames()
    evict = np.ones(8 << 20, dtype=np.uint8)
    cfg_old, cfg_new = old.DetectorConfig(), new.DetectorConfig()
    ops = {
        "old": (clean, lambda a: old.detect_blobs(a, cfg_old)),
        "new": (clean, lambda a: new.detect_blobs(a, cfg_new)),
        "old_clutter": (clutter, lambda a: old.detect_blobs(a, cfg_old)),
        "new_clutter": (clutter, lambda a: new.detect_blobs(a, cfg_new)),
    }
    t = {k: [] for k in ops}
    for i in range(20 + args.reps):
        for k, (src, op) in ops.items():
            evict.max()
            src.max()
            t0 = time.perf_counter()
            op(src)
            if i >= 20:
                t[k].append(time.perf_counter() - t0)
    t = {k: np.asarray(v) for k, v in t.items()}
    print(f"revision {args.rev} against this checkout, {args.reps} repetitions, medians:")
    for k, v in t.items():
        print(f"  {k:12s} {1e3 * np.median(v):.3f} ms")
    print(f"  new / old, two LEDs:  {np.median(t['new'] / t['old']):.3f}")
    print(f"  new / old, clutter:   {np.median(t['new_clutter'] / t['old_clutter']):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
