#!/usr/bin/env python
"""Accuracy of corner detection and calibration on rendered boards (docs/calibrate.md).

Usage::

    python scripts/study_calibrate.py corners            # detector accuracy vs the rendered truth
    python scripts/study_calibrate.py calib [--seeds 5]  # calibration accuracy over seeds and cameras
    python scripts/study_calibrate.py compare CAM TRUE   # a calibration file against the true one

``corners`` renders views of a 9x6 board (800x600, the built-in cameras,
blur 0.7 px, noise 2 grey levels) and compares SB's own corners, SB +
cornerSubPix, classic + cornerSubPix, markercl's detector (SB, classic
fallback, cornerSubPix, validation) and ChArUco corners with the projected
truth (RMS, 99th percentile, max; corners
matched by position since a symmetric board may be numbered from any
corner).

``calib`` simulates views and calibrates them with the library
(:func:`markercl.calibration.calibrate_detections`) for each camera and
seed, and prints the relative errors of fx, fy, cx, cy and the largest of
them in the fit's own standard deviations (``|z|``), the RMS, and along the
image border both the true error of the calibration (where it puts the true
rays of the border pixels) and its own predicted 1-sigma uncertainty.

``compare`` does the last part for two calibration files, e.g. the output of
``markercl calibrate`` on ``markercl simulate-board`` views and the
``camera_true.yaml`` beside them.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from markercl.calibration import Board, calibrate_detections, detect_board  # noqa: E402
from markercl.calibration.calibrate import _border_pixels  # noqa: E402
from markercl.calibration.detect import corner_spacing_px, refine_corners  # noqa: E402
from markercl.camera import Camera  # noqa: E402
from markercl.sim import checkerboard as sim  # noqa: E402


def border_error_px(cam: Camera, true: Camera, n: int = 50) -> np.ndarray:
    """Where ``cam`` puts the true rays of the image border's pixels, distance in pixels."""
    px = _border_pixels(true.size, n)
    return np.linalg.norm(cam.pixels_from_rays(true.rays_from_pixels(px)) - px, axis=1)


def nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).min(axis=1)


def study_corners(args) -> None:
    import cv2

    board = Board("checkerboard", 9, 6, 0.03)
    charuco = Board("charuco", 9, 6, 0.03, marker=args.marker * 0.03)
    print(f"{'camera':8} {'method':14} {'views':>5} {'corners':>7} {'rms px':>8} {'p99 px':>8} {'max px':>8}")
    for model in ("radtan", "fisheye"):
        cam = sim.preset_camera(model)
        r = sim.BoardRenderer(cam, 2)
        rows = {"sb raw": [], "sb+subpix": [], "classic+subpix": [], "markercl": [], "charuco": []}
        nviews = {k: 0 for k in rows}
        for seed in range(args.seeds):
            for b in (board, charuco):
                views = sim.simulate_board_views(cam, b, 10, 100 + seed, renderer=r, **sim.PRESET_POSES[model])
                for v in views:
                    if b.kind == "charuco":
                        d = detect_board(v.image, b)
                        if d.ok:
                            rows["charuco"].append(np.linalg.norm(d.uv_px - v.uv_px[d.corner_ids], axis=1))
                            nviews["charuco"] += 1
                        continue
                    g = v.image
                    ok, c = cv2.findChessboardCornersSB(
                        g, b.pattern_size, flags=cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
                    )
                    if ok:
                        c = c.reshape(-1, 2).astype(np.float64)
                        rows["sb raw"].append(nearest(c, v.uv_px))
                        ref = refine_corners(g, c, corner_spacing_px(c, np.arange(b.n_corners), b.cols))
                        rows["sb+subpix"].append(nearest(ref, v.uv_px))
                        nviews["sb raw"] += 1
                        nviews["sb+subpix"] += 1
                    ok, c = cv2.findChessboardCorners(
                        g, b.pattern_size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
                    )
                    if ok:
                        c = c.reshape(-1, 2).astype(np.float64)
                        ref = refine_corners(g, c, corner_spacing_px(c, np.arange(b.n_corners), b.cols))
                        rows["classic+subpix"].append(nearest(ref, v.uv_px))
                        nviews["classic+subpix"] += 1
                    d = detect_board(g, b)
                    if d.ok:
                        rows["markercl"].append(nearest(d.uv_px, v.uv_px))
                        nviews["markercl"] += 1
        for k, errs in rows.items():
            if not errs:
                print(f"{model:8} {k:14} {0:5d}")
                continue
            e = np.concatenate(errs)
            print(
                f"{model:8} {k:14} {nviews[k]:5d} {e.size:7d} {np.sqrt(np.mean(e * e)):8.3f} "
                f"{np.percentile(e, 99):8.3f} {e.max():8.3f}"
            )


CASES = {
    "radtan 800x600, 15 views": dict(model="radtan", size=(800, 600), views=15, marker=None),
    "radtan 800x600, 15, ChArUco 0.75": dict(model="radtan", size=(800, 600), views=15, marker=0.75),
    "radtan 800x600, 15, ChArUco 0.6": dict(model="radtan", size=(800, 600), views=15, marker=0.6),
    "fisheye 800x600, 16 views": dict(model="fisheye", size=(800, 600), views=16, marker=None),
    "radtan 1280x960, 40 views": dict(model="radtan", size=(1280, 960), views=40, marker=None),
}


def study_calib(args) -> None:
    print(
        f"{'case':36} {'seed':>4} {'used':>5} {'max|rel| f,c %':>14} {'max|z| f,c':>10} {'rms px':>7} "
        f"{'border err px':>13} {'border std px':>13} {'err/std':>7} {'time s':>6}"
    )
    summary = {}
    for name, c in CASES.items():
        if args.quick and "1280" in name:
            continue
        cam = sim.preset_camera(c["model"], *c["size"])
        board = (
            Board("checkerboard", 9, 6, 0.03)
            if c["marker"] is None
            else Board("charuco", 9, 6, 0.03, marker=c["marker"] * 0.03)
        )
        r = sim.BoardRenderer(cam, 2)
        for seed in range(args.seeds):
            views = sim.simulate_board_views(
                cam, board, c["views"], 200 + seed, renderer=r, **sim.PRESET_POSES[c["model"]]
            )
            t0 = time.perf_counter()
            dets = [(f"view_{k:03d}", detect_board(v.image, board)) for k, v in enumerate(views)]
            rep = calibrate_detections(dets, board, cam.size, model=c["model"])
            dt = time.perf_counter() - t0
            got = rep.camera
            rel = np.abs([got.fx / cam.fx - 1, got.fy / cam.fy - 1, got.cx / cam.cx - 1, got.cy / cam.cy - 1])
            # error of fx, fy, cx, cy in the fit's own standard deviations
            z = np.abs(rep.fit.params[:4] - [cam.fx, cam.fy, cam.cx, cam.cy]) / rep.fit.std[:4]
            be = border_error_px(got, cam)
            ratio = be.max() / rep.border_std_px
            summary.setdefault(name, []).append((rel.max(), rep.rms_px, be.max(), rep.border_std_px, z.max(), ratio))
            print(
                f"{name:36} {seed:4d} {len(rep.used):5d} {100 * rel.max():14.3f} {z.max():10.2f} {rep.rms_px:7.3f} "
                f"{be.max():13.2f} {rep.border_std_px:13.2f} {ratio:7.2f} {dt:6.1f}"
            )
    print("\nmedians over seeds (max over seeds in brackets):")
    for name, rows in summary.items():
        a = np.array(rows)
        print(
            f"  {name:36} |rel| {100 * np.median(a[:, 0]):.3f} % [{100 * a[:, 0].max():.3f}], "
            f"rms {np.median(a[:, 1]):.3f} px [{a[:, 1].max():.3f}], border error {np.median(a[:, 2]):.2f} px "
            f"[{a[:, 2].max():.2f}], predicted border std {np.median(a[:, 3]):.2f} px, max |z| "
            f"{a[:, 4].max():.2f}, border err/std {a[:, 5].min():.2f}-{a[:, 5].max():.2f}"
        )


def compare(args) -> None:
    from markercl.io.calibration import load_camera

    cam, true = load_camera(args.cam), load_camera(args.true)
    for n in ("fx", "fy", "cx", "cy"):
        a, b = getattr(cam, n), getattr(true, n)
        print(f"{n}: {a:.4f} vs {b:.4f}  ({100 * (a / b - 1):+.4f} %)")
    print("dist:", np.round(cam.dist, 6).tolist(), "vs", np.round(true.dist, 6).tolist())
    be = border_error_px(cam, true)
    print(f"error along the image border: median {np.median(be):.3f} px, max {be.max():.3f} px")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("corners")
    a.add_argument("--seeds", type=int, default=2)
    a.add_argument("--marker", type=float, default=0.6, help="ChArUco marker side / square side")
    a = sub.add_parser("calib")
    a.add_argument("--seeds", type=int, default=5)
    a.add_argument("--quick", action="store_true", help="skip the 1280x960 case")
    a = sub.add_parser("compare")
    a.add_argument("cam")
    a.add_argument("true")
    args = ap.parse_args(argv)
    {"corners": study_corners, "calib": study_calib, "compare": compare}[args.what](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
