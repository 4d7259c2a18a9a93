#!/usr/bin/env python
"""Accuracy of the mutual-bearing solvers against the Cramer-Rao bound (issue #3).

The paper's geometry (Dugas et al., Section 4): two rigs with a C905-like
camera (1600 x 1200 px, ~75 deg diagonal, mild barrel distortion), LEDs
0.831 m and 0.757 m apart with the camera midway; B at 3.5-6.5 m, seen by A
and seeing A (all four LED images at least 10 px inside the images), B's
optical axis within 25 deg of A's camera, any roll. Gaussian noise of
0.3 px on each raw pixel coordinate.

For (a) the paper's closed form (eqs. 1-18), (b) the exact closed form and
(c) the refined solution, it prints the RMS position and orientation errors
next to the Cramer-Rao bound of the same measurement model (the Fisher
information of the 8 pixel coordinates at the true pose,
``markercl.solver.crlb``), the ratio with a 2-sigma interval of the Monte
Carlo estimate, and the mean errors (the paper's statistic). A second part
checks noise-free recovery for random rigs with camera offsets up to 35% of
the baseline, d_L != d_R and tilted rods.

    python scripts/study_accuracy.py            # 50000 configurations (a few seconds)
    python scripts/study_accuracy.py --n 5000   # quicker
"""

from __future__ import annotations

import argparse

import numpy as np

from markercl.geometry import rotation_distance
from markercl.rig import Rig
from markercl.solver import CameraModel, RigGeometry, closed_form, pose_covariance, solve
from markercl.solver.problems import c905_like_camera, visible_problems


def _ratio(err2, bound2):
    """sqrt(mean err^2 / mean bound^2) and its 2-sigma Monte Carlo half-width."""
    r = np.sqrt(np.mean(err2) / np.mean(bound2))
    half = r * np.std(err2) / (np.mean(err2) * np.sqrt(err2.size))   # delta method, 2 * 0.5 * se
    return r, half


def accuracy(n: int, seed: int, sigma: float) -> str:
    cam = c905_like_camera()
    rig_a = Rig("A", cam, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
    rig_b = Rig("B", cam, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])
    rng = np.random.default_rng(seed)
    P, uv_a, uv_b = visible_problems(rng, n, rig_a, rig_b, distance=(3.5, 6.5), margin_px=10.0,
                                     cone_a=np.radians(30), cone_b=np.radians(25), roll=np.pi)
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    C = pose_covariance(P.R_ab, P.t_ab, ga, gb, CameraModel(cam), CameraModel(cam), sigma)
    b_pos2 = np.einsum("nii->n", C[:, 3:, 3:])
    b_rot2 = np.einsum("nii->n", C[:, :3, :3])
    na = uv_a + rng.normal(scale=sigma, size=uv_a.shape)
    nb = uv_b + rng.normal(scale=sigma, size=uv_b.shape)
    ra, rb = cam.rays_from_pixels(na), cam.rays_from_pixels(nb)
    rows = []
    results = {
        "(a) paper closed form, eqs. 1-18": closed_form(ra, rb, ga, gb, "paper"),
        "(b) exact closed form": closed_form(ra, rb, ga, gb, "exact"),
        "(c) refined (LM, 4 LEDs)": solve(na, nb, rig_a, rig_b, sigma_px=sigma),
    }
    noise_free = {
        "(a) paper closed form, eqs. 1-18": closed_form(P.rays_a, P.rays_b, ga, gb, "paper"),
        "(b) exact closed form": closed_form(P.rays_a, P.rays_b, ga, gb, "exact"),
        "(c) refined (LM, 4 LEDs)": solve(uv_a, uv_b, rig_a, rig_b, sigma_px=sigma),
    }
    for name, res in results.items():
        ok = res.status == "ok"
        ep = np.linalg.norm(res.t_ab - P.t_ab, axis=1)
        er = rotation_distance(res.R_ab, P.R_ab)
        rp, hp = _ratio(ep[ok] ** 2, b_pos2[ok])
        rr, hr = _ratio(er[ok] ** 2, b_rot2[ok])
        nf = noise_free[name]
        e0 = np.linalg.norm(nf.t_ab - P.t_ab, axis=1)
        rows.append((name, ok.mean(), 1e3 * np.sqrt(np.mean(ep[ok] ** 2)), 1e3 * np.sqrt(np.mean(b_pos2[ok])), rp, hp,
                     1e3 * np.sqrt(np.mean(er[ok] ** 2)), 1e3 * np.sqrt(np.mean(b_rot2[ok])), rr, hr,
                     1e3 * np.mean(ep[ok]), np.mean(er[ok]), 1e3 * np.max(e0)))
    # the closed forms' own first-order covariance, at the noisy pixels
    from markercl.solver.crlb import closed_form_covariance

    pred = []
    for name, m in (("(a) paper closed form, eqs. 1-18", "paper"), ("(b) exact closed form", "exact")):
        res = results[name]
        ok = res.status == "ok"
        Cc = closed_form_covariance(na[ok], nb[ok], rig_a, rig_b, res.R_ab[ok], res.t_ab[ok], sigma, m)
        pred.append(f"{name}: RMS predicted by its linearised covariance {1e3 * np.sqrt(np.mean(np.einsum('nii->n', Cc[:, 3:, 3:]))):.3f} mm, "
                    f"{1e3 * np.sqrt(np.mean(np.einsum('nii->n', Cc[:, :3, :3]))):.4f} mrad (noise only, without the "
                    f"method's own bias)")
    dist = np.linalg.norm(P.t_ab, axis=1)
    lines = [f"n = {n} configurations (seed {seed}), sigma = {sigma} px, range {dist.min():.2f}-{dist.max():.2f} m, "
             f"camera diagonal FOV {np.degrees(cam.diagonal_fov()):.1f} deg",
             "",
             "| method | ok | RMS pos (mm) | CRLB pos (mm) | ratio | RMS rot (mrad) | CRLB rot (mrad) | ratio | "
             "mean pos (mm) | mean rot (rad) | noise-free max pos err (mm) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (name, ok, p, bp, rp, hp, r, br, rr, hr, mp, mr, e0) in rows:
        lines.append(f"| {name} | {ok:.4f} | {p:.3f} | {bp:.3f} | {rp:.4f} +- {hp:.4f} | {r:.4f} | {br:.4f} | "
                     f"{rr:.4f} +- {hr:.4f} | {mp:.3f} | {mr:.5f} | {e0:.2e} |")
    return "\n".join(lines + [""] + pred)


def noise_free(families: int, per_family: int, seed: int) -> str:
    """Random rigs (offsets up to 35% of d, d_L != d_R, tilted rods), pixels without noise."""
    cam = c905_like_camera()
    rng = np.random.default_rng(seed)
    worst_cf = np.zeros(2)
    worst = np.zeros(2)
    count = 0
    fam = 0
    for _ in range(families):
        d_a, d_b = rng.uniform(0.4, 1.2, 2)
        rigs = []
        for d in (d_a, d_b):
            u = np.array([np.cos(a := rng.uniform(-0.5, 0.5)), 0.0, np.sin(a)])
            off = rng.normal(size=3)
            off -= off.dot(u) * u
            off *= rng.uniform(0, 0.35) * d / np.linalg.norm(off)
            dL = rng.uniform(0.15, 0.85) * d
            F = -off
            rigs.append(Rig("X", cam, L=F - dL * u, R=F + (d - dL) * u))
        P, uv_a, uv_b = visible_problems(rng, per_family, *rigs, distance=(3.5, 12.0), cone_a=np.radians(25),
                                         cone_b=np.radians(25), roll=np.pi)
        res = solve(uv_a, uv_b, *rigs)
        assert np.all(res.status == "ok"), np.unique(res.status)
        worst_cf = np.maximum(worst_cf, [np.max(np.linalg.norm(res.t_ab_init - P.t_ab, axis=1)),
                                         np.max(rotation_distance(res.R_ab_init, P.R_ab))])
        worst = np.maximum(worst, [np.max(np.linalg.norm(res.t_ab - P.t_ab, axis=1)),
                                   np.max(rotation_distance(res.R_ab, P.R_ab))])
        count += P.n
        fam += 1
    return (f"noise-free: {count} configurations of {fam} random rig pairs (offsets up to 35% of d, d_L/d in "
            f"[0.15, 0.85], rods tilted up to 0.5 rad, 3.5-12 m):\n"
            f"  exact closed form: max position error {worst_cf[0]:.2e} m, max rotation error {worst_cf[1]:.2e} rad\n"
            f"  refined:           max position error {worst[0]:.2e} m, max rotation error {worst[1]:.2e} rad")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50000, help="configurations (default 50000)")
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--sigma", type=float, default=0.3, help="pixel noise std (px)")
    args = ap.parse_args(argv)
    print(accuracy(args.n, args.seed, args.sigma))
    print()
    print(noise_free(40, max(args.n // 100, 50), args.seed + 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
