"""Benchmark part ``sim``: simulator speed, memory on long runs, smooth-motion coverage.

Run through the driver: ``python scripts/bench.py sim [--quick]``.
"""

from __future__ import annotations

import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

_PEAK_RSS = """
import resource, sys
from markercl.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _peak_rss_mb(out: Path, frames: int) -> float:
    # static poses at 1 Hz: 120 mocap samples per frame, so the long run spans several mocap chunks
    args = ["simulate", str(out), "-n", str(frames), "--resolution", "320x240", "--quiet"]
    r = subprocess.run([sys.executable, "-c", _PEAK_RSS, *args], capture_output=True, text=True, check=True)
    return int(r.stdout.strip().splitlines()[-1]) / 1024.0  # Linux: kB


def _window_centroid(img: np.ndarray, uv: np.ndarray, r: int) -> np.ndarray:
    i0, j0 = int(round(uv[1])) - r, int(round(uv[0])) - r
    outer = img[i0 - 4 : i0 + 2 * r + 5, j0 - 4 : j0 + 2 * r + 5]
    inner = img[i0 : i0 + 2 * r + 1, j0 : j0 + 2 * r + 1]
    w = inner - (outer.sum() - inner.sum()) / (outer.size - inner.size)
    jj, ii = np.meshgrid(np.arange(j0, j0 + 2 * r + 1), np.arange(i0, i0 + 2 * r + 1))
    return np.array([(w * jj).sum() / w.sum(), (w * ii).sum() / w.sum()])


def run(quick: bool) -> list[tuple[str, float, str]]:
    import cv2

    from markercl.sim.dataset import render_frame, simulate_dataset
    from markercl.sim.render import SensorNoise, Spots, render_image
    from markercl.sim.scene import SimConfig, build_scene, make_camera, project_leds
    from markercl.sim.writer import encode_png

    reps = 3 if quick else 9
    rows = []
    rng = np.random.default_rng(0)
    spots = Spots.make([[800.3, 600.7], [900.1, 610.2]], 1.03, peak=0.9)
    t_render, t_png = [], []
    for _ in range(reps):
        t = time.perf_counter()
        img = render_image(1600, 1200, spots, background=0.01, noise=SensorNoise(), rng=rng)
        t_render.append(time.perf_counter() - t)
        t = time.perf_counter()
        data = encode_png(img)
        t_png.append(time.perf_counter() - t)
    rows.append(("sim_render_1600x1200_ms", 1e3 * float(np.median(t_render)), "render_image, grey 8-bit, noise on"))
    rows.append(("sim_png_1600x1200_ms", 1e3 * float(np.median(t_png)), "encode_png of that image"))
    rows.append(("sim_png_1600x1200_kB", len(data) / 1e3, "default noise: sensor noise does not compress"))

    cfg = SimConfig(frames=reps)
    ca, cb = make_camera(cfg, "A", np.random.default_rng(1)), make_camera(cfg, "B", np.random.default_rng(2))
    scene = build_scene(cfg, ca, cb, np.random.default_rng(3))
    t_pair = []
    for k in range(reps):
        t = time.perf_counter()
        render_frame(scene, k)
        t_pair.append(time.perf_counter() - t)
    rows.append(("sim_frame_pair_1600x1200_ms", 1e3 * float(np.median(t_pair)), "render_frame: both images"))

    # flat memory: peak RSS of a short and a 10x longer simulation
    n_short, n_long = (20, 200) if quick else (50, 500)
    with tempfile.TemporaryDirectory() as d:
        short = _peak_rss_mb(Path(d) / "short", n_short)
        long = _peak_rss_mb(Path(d) / "long", n_long)
    rows.append((f"sim_peak_rss_{n_short}_frames_MB", short, "320x240, static 1 Hz, 120 Hz mocap"))
    rows.append((f"sim_peak_rss_{n_long}_frames_MB", long, "same, 10x the frames"))
    rows.append(("sim_peak_rss_ratio_long_short", long / short, "flat memory: close to 1"))

    # how well the images show the truth: windowed centroid (+-3 px, ring background) vs truth_centroids
    n_img = 3 if quick else 10
    errs = []
    with tempfile.TemporaryDirectory() as d:
        for seed in range(1, 1 + (1 if quick else 4)):
            out = Path(d) / f"s{seed}"
            simulate_dataset(out, SimConfig(frames=n_img, seed=seed, mocap=False))
            with open(out / "truth_centroids.csv", newline="") as f:
                for r in csv.DictReader(f):
                    img = cv2.imread(str(out / r["camera"].lower() / f"{r['frame']}.png"), cv2.IMREAD_UNCHANGED)
                    uv = np.array([float(r["u"]), float(r["v"])])
                    errs.append(float(np.linalg.norm(_window_centroid(img.astype(np.float64), uv, 3) - uv)))
    errs = np.array(errs)
    rows.append(
        (
            "sim_led_centroid_err_median_px",
            float(np.median(errs)),
            f"{errs.size} LEDs, default 1600x1200 images, +-3 px window vs truth",
        )
    )
    rows.append(("sim_led_centroid_err_max_px", float(errs.max()), "same"))

    # hand-eye conditioning: spread of B's relative rotations between the default static poses
    from markercl.geometry import so3_log

    scene = build_scene(SimConfig(frames=40), ca, cb, np.random.default_rng(5))
    R_ab, _ = scene.trajectory.relative_at(scene.frame_times)
    i, j = np.triu_indices(len(R_ab), 1)
    rv = so3_log(np.swapaxes(R_ab[i], 1, 2) @ R_ab[j])
    sv = np.linalg.svd(rv, compute_uv=False) / np.sqrt(len(rv))
    rows.append(
        (
            "sim_relative_rotation_median_deg",
            float(np.degrees(np.median(np.linalg.norm(rv, axis=1)))),
            "between pairs of 40 default static poses of B",
        )
    )
    rows.append(
        (
            "sim_relative_rotation_weakest_axis_deg",
            float(np.degrees(sv[-1])),
            "rms rotation about the least-excited axis (hand-eye conditioning)",
        )
    )

    # smooth motion: how often an LED leaves the view between control poses
    n = 300 if quick else 3000
    cfg = SimConfig(frames=n, motion="smooth", fps=15.0)
    scene = build_scene(cfg, ca, cb, np.random.default_rng(4))
    R_ab, t_ab = scene.trajectory.relative_at(scene.frame_times)
    out = sum(int(np.sum(~project_leds(scene.rig_a, scene.rig_b, R_ab[k], t_ab[k]).in_view)) for k in range(n))
    rows.append(("sim_smooth_leds_out_of_view_pct", 100.0 * out / (4 * n), f"{n} frames at 15 Hz, default ranges"))
    return rows


if __name__ == "__main__":
    for name, value, note in run(quick="--quick" in sys.argv):
        print(f"{name:40s} {value:12.3f}  {note}")
