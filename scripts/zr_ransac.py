#!/usr/bin/env python
"""RANSAC over the Zhou-Roumeliotis minimal solvers + least squares, on simulated data with outliers.

For each seed: 20 time steps with the measurements of ``--pattern`` at every
step (``all``: distance and both bearings, 60 single measurements, sampled
with System 2; ``d,b1``: no mutual bearing, System 6; ``b1``: robot 1's
bearings only, System 8 by homotopy; ``d``: distances only, System 14 by
homotopy), bearings uniform in a cone of half-angle sigma_b, Gaussian
distances sigma_d, a fraction of the measurements replaced by outliers
(uniform random bearings, distances uniform in [0.5, 30] m). Reports per
setting: outliers accepted (inconsistent with the truth), good measurements
missed, RANSAC iterations, the difference to the least-squares optimum on the
same inliers started at the truth, the pose errors and the Mahalanobis^2 of
the error under the noise-propagated covariance (chi^2 with 6 dof: mean 6).

Usage::

    python scripts/zr_ransac.py                  # 200 seeds per setting, all measurements
    python scripts/zr_ransac.py --pattern b1 --seeds 20
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from markercl.geometry import so3_log  # noqa: E402
from markercl.minimal.ransac import PoseEstimator, RansacOptions, estimate_pose, refine_pose  # noqa: E402
from markercl.minimal.simulate import measure, pose_error, predicted_covariance, random_scenario, with_outliers  # noqa: E402


def steps_with_good_mutual(problem, bad) -> int:
    """Steps whose two bearings are both good: every supported minimal sample needs one."""
    good = {}
    for (i, k), is_bad in zip(problem.atoms, bad):
        if not is_bad:
            good.setdefault(i, set()).add(k)
    return sum(1 for kinds in good.values() if {"b1", "b2"} <= kinds)


PATTERNS = {"all": ("d", "b1", "b2"), "d,b1": ("d", "b1"), "b1": ("b1",), "d": ("d",)}


def one(seed, sigma_b, fraction, n_steps=20, threshold=3.0, pattern=("d", "b1", "b2")):
    rng = np.random.default_rng(seed)
    sigma_d = 10 * sigma_b
    sc = random_scenario(rng, n_steps)
    clean = measure(sc, {k: pattern for k in range(n_steps)}, rng=rng, sigma_b=sigma_b, sigma_d=sigma_d)
    problem, bad = with_outliers(rng, clean, fraction)
    t0 = time.perf_counter()
    out = estimate_pose(problem, sigma_b, sigma_d, rng=rng, options=RansacOptions(threshold=threshold))
    dt = time.perf_counter() - t0
    if out.status != "ok":
        return {"status": out.status, "seconds": dt, "both_bearings_good": steps_with_good_mutual(problem, bad)}
    est = PoseEstimator(problem, sigma_b, sigma_d)
    agrees = est.residuals((sc.R_12, sc.t_12)) <= threshold
    atoms = [a for a, keep in zip(problem.atoms, out.inliers) if keep]
    oracle = refine_pose(problem, sc.R_12, sc.t_12, sigma_b, sigma_d, atoms)
    cov = predicted_covariance(problem, sc.R_12, sc.t_12, sigma_b, sigma_d, atoms)
    err = np.concatenate([so3_log(out.R_12 @ sc.R_12.T), out.t_12 - sc.t_12])
    return {
        "status": "ok",
        "bad_accepted": int(np.count_nonzero(out.inliers & bad & ~agrees)),
        "good_missed": int(np.count_nonzero(~out.inliers & ~bad & agrees)),
        "n_good": int(np.count_nonzero(~bad & agrees)),
        "iterations": out.ransac.iterations,
        "vs_oracle": max(float(np.abs(out.R_12 - oracle.R_12).max()), float(np.abs(out.t_12 - oracle.t_12).max())),
        "rot": pose_error(out.R_12, out.t_12, sc)[0],
        "pos": pose_error(out.R_12, out.t_12, sc)[1],
        "maha2": float(err @ np.linalg.solve(cov, err)),
        "seconds": dt,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--pattern", choices=sorted(PATTERNS), default="all")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.0, 0.25, 0.5])
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.002, 0.01])
    args = ap.parse_args(argv)
    pattern = PATTERNS[args.pattern]
    print(
        "| sigma_b (rad) | outliers | failed (status) | outliers accepted | good missed | RANSAC iterations "
        "(median) | max diff to LS optimum | rot. error median (rad) | pos. error median (m) | "
        "mean Mahalanobis^2 (expect 6) | time median (ms) |"
    )
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for sigma_b in args.sigmas:
        for fraction in args.fractions:
            every = [one(1000 + s, sigma_b, fraction, pattern=pattern) for s in range(args.seeds)]
            rs = [r for r in every if r["status"] == "ok"]
            failed = [r for r in every if r["status"] != "ok"]
            note = ", ".join(sorted({r["status"] for r in failed}))
            if failed:
                note += f"; steps with both bearings good in those: {sorted(r['both_bearings_good'] for r in failed)}"
            good = sum(r["n_good"] for r in rs)
            print(
                f"| {sigma_b} | {fraction:.0%} | {len(failed)}/{len(every)} {note} | "
                f"{sum(r['bad_accepted'] for r in rs)} | "
                f"{sum(r['good_missed'] for r in rs)}/{good} | {np.median([r['iterations'] for r in rs]):.0f} | "
                f"{max(r['vs_oracle'] for r in rs):.1e} | {np.median([r['rot'] for r in rs]):.2e} | "
                f"{np.median([r['pos'] for r in rs]):.2e} | {np.mean([r['maha2'] for r in rs]):.2f} | "
                f"{1e3 * np.median([r['seconds'] for r in every]):.0f} |",
                flush=True,
            )
    print(
        f"\n(command: python scripts/zr_ransac.py --pattern {args.pattern} --seeds {args.seeds} "
        f"--fractions {' '.join(map(str, args.fractions))} --sigmas {' '.join(map(str, args.sigmas))})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
