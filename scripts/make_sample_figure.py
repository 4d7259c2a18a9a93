#!/usr/bin/env python3
"""Draw one frame pair of ``data/sample`` side by side with its LEDs annotated, for the README.

    python scripts/make_sample_figure.py      # writes docs/img/sample_pair.png

The images are shown with a display stretch (gamma 0.4) because, as in the
paper's low-exposure images, almost everything but the LEDs is black. Circles
and labels come from ``truth_centroids.csv`` (the true projections).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=ROOT / "data" / "sample")
    ap.add_argument("--frame", default="000000")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "sample_pair.png")
    args = ap.parse_args(argv)

    import cv2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(args.dataset / "truth_centroids.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["frame"] == args.frame]
    if not rows:
        print(f"error: frame {args.frame} not in {args.dataset / 'truth_centroids.csv'}", file=sys.stderr)
        return 1
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.2), dpi=100, gridspec_kw={"height_ratios": [3, 2]})
    titles = {"A": "rig A's camera: sees rig B's LEDs", "B": "rig B's camera: sees rig A's LEDs"}
    color = "#ff5a36"
    for col, cam in enumerate("AB"):
        path = next((args.dataset / cam.lower()).glob(f"{args.frame}.*"))
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.float64)
        top = 65535.0 if img.max() > 255 else 255.0
        disp = (img / top) ** 0.5
        if disp.ndim == 3:
            disp = disp[:, :, ::-1]
        other = "B" if cam == "A" else "A"
        leds = [(float(r["u"]), float(r["v"]), r["marker"]) for r in rows if r["camera"] == cam]
        full, zoom = axes[0, col], axes[1, col]
        full.imshow(disp, cmap="gray", vmin=0, vmax=1, interpolation="antialiased")
        us, vs = np.array([l[0] for l in leds]), np.array([l[1] for l in leds])
        pad = 25
        x0, x1 = us.min() - pad, us.max() + pad
        y0, y1 = vs.mean() - (x1 - x0) / 5, vs.mean() + (x1 - x0) / 5
        y0, y1 = min(y0, vs.min() - pad), max(y1, vs.max() + pad)
        full.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, color=color, lw=1.2))
        full.set_title(titles[cam], fontsize=11)
        zoom.imshow(disp, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        zoom.set_xlim(x0, x1)
        zoom.set_ylim(y1, y0)
        for u, v, m in leds:
            zoom.add_patch(plt.Circle((u, v), 6, fill=False, color=color, lw=1.5))
            zoom.annotate(
                f"{other}.{m}",
                (u, v),
                xytext=(0, -14),
                textcoords="offset points",
                ha="center",
                va="top",
                color=color,
                fontsize=11,
                fontweight="bold",
            )
        zoom.set_title("zoom (box above), true LED projections circled", fontsize=9)
        for ax in (full, zoom):
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(
        f"markercl sample data, frame {args.frame} (display stretched). B's left LED appears on "
        "the right of A's image.",
        fontsize=10,
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
