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
the baseline, d_L != d_R and tilted rods; then the paper's camera-point bias
at 10 m, the convergence of the camera-point iteration and of the refinement,
and the consistency score and residual for right and swapped L/R labels.

    python scripts/study_accuracy.py            # 50000 configurations (a few seconds)
    python scripts/study_accuracy.py --n 5000   # quicker
"""

from __future__ import annotations

import argparse

import numpy as np

from markercl.geometry import rotation_distance
from markercl.rig import Rig
from markercl.solver import CameraModel, RigGeometry, closed_form, pose_covariance, solve, solve_one
from markercl.solver.problems import c905_like_camera, visible_problems


def _ratio(err2, bound2):
    """sqrt(mean err^2 / mean bound^2) and its 2-sigma Monte Carlo half-width."""
    r = np.sqrt(np.mean(err2) / np.mean(bound2))
    half = r * np.std(err2) / (np.mean(err2) * np.sqrt(err2.size))  # delta method, 2 * 0.5 * se
    return r, half


def accuracy(n: int, seed: int, sigma: float) -> str:
    cam = c905_like_camera()
    rig_a = Rig("A", cam, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
    rig_b = Rig("B", cam, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])
    rng = np.random.default_rng(seed)
    P, uv_a, uv_b = visible_problems(
        rng,
        n,
        rig_a,
        rig_b,
        distance=(3.5, 6.5),
        margin_px=10.0,
        cone_a=np.radians(30),
        cone_b=np.radians(25),
        roll=np.pi,
    )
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
        rows.append(
            (
                name,
                ok.mean(),
                1e3 * np.sqrt(np.mean(ep[ok] ** 2)),
                1e3 * np.sqrt(np.mean(b_pos2[ok])),
                rp,
                hp,
                1e3 * np.sqrt(np.mean(er[ok] ** 2)),
                1e3 * np.sqrt(np.mean(b_rot2[ok])),
                rr,
                hr,
                1e3 * np.mean(ep[ok]),
                np.mean(er[ok]),
                1e3 * np.max(e0),
            )
        )
    # the closed forms' own first-order covariance, at the noisy pixels
    from markercl.solver.crlb import closed_form_covariance

    pred = []
    for name, m in (("(a) paper closed form, eqs. 1-18", "paper"), ("(b) exact closed form", "exact")):
        res = results[name]
        ok = res.status == "ok"
        Cc = closed_form_covariance(na[ok], nb[ok], rig_a, rig_b, res.R_ab[ok], res.t_ab[ok], sigma, m)
        pred.append(
            f"{name}: RMS predicted by its linearised covariance "
            f"{1e3 * np.sqrt(np.mean(np.einsum('nii->n', Cc[:, 3:, 3:]))):.3f} mm, "
            f"{1e3 * np.sqrt(np.mean(np.einsum('nii->n', Cc[:, :3, :3]))):.4f} mrad (noise only, without the "
            f"method's own bias)"
        )
    # the one-pose fast path (what the pipeline calls per frame) on the first configurations
    k = min(n, 5000)
    one = [solve_one(na[i], nb[i], rig_a, rig_b, sigma) for i in range(k)]
    ok1 = np.array([r.status == "ok" for r in one])
    t1 = np.stack([r.t_ab for r in one])
    R1 = np.stack([r.R_ab for r in one])
    ep1 = np.linalg.norm(t1 - P.t_ab[:k], axis=1)[ok1]
    er1 = rotation_distance(R1, P.R_ab[:k])[ok1]
    rp1, hp1 = _ratio(ep1**2, b_pos2[:k][ok1])
    rr1, hr1 = _ratio(er1**2, b_rot2[:k][ok1])
    ref = results["(c) refined (LM, 4 LEDs)"]
    dt1 = np.max(np.abs(t1 - ref.t_ab[:k])[ok1])
    pred.append(
        f"(c) one pose at a time (solve_one), first {k} configurations: ok {ok1.mean():.4f}, RMS pos "
        f"{1e3 * np.sqrt(np.mean(ep1**2)):.3f} mm = {rp1:.4f} +- {hp1:.4f} x CRLB, RMS rot "
        f"{1e3 * np.sqrt(np.mean(er1**2)):.4f} mrad = {rr1:.4f} +- {hr1:.4f} x CRLB; "
        f"max |t - t(batched)| {dt1:.1e} m"
    )
    dist = np.linalg.norm(P.t_ab, axis=1)
    lines = [
        f"n = {n} configurations (seed {seed}), sigma = {sigma} px, range {dist.min():.2f}-{dist.max():.2f} m, "
        f"camera diagonal FOV {np.degrees(cam.diagonal_fov()):.1f} deg",
        "",
        "| method | ok | RMS pos (mm) | CRLB pos (mm) | ratio | RMS rot (mrad) | CRLB rot (mrad) | ratio | "
        "mean pos (mm) | mean rot (rad) | noise-free max pos err (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, ok, p, bp, rp, hp, r, br, rr, hr, mp, mr, e0 in rows:
        lines.append(
            f"| {name} | {ok:.4f} | {p:.3f} | {bp:.3f} | {rp:.4f} +- {hp:.4f} | {r:.4f} | {br:.4f} | "
            f"{rr:.4f} +- {hr:.4f} | {mp:.3f} | {mr:.5f} | {e0:.2e} |"
        )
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
        P, uv_a, uv_b = visible_problems(
            rng, per_family, *rigs, distance=(3.5, 12.0), cone_a=np.radians(25), cone_b=np.radians(25), roll=np.pi
        )
        res = solve(uv_a, uv_b, *rigs)
        assert np.all(res.status == "ok"), np.unique(res.status)
        worst_cf = np.maximum(
            worst_cf,
            [np.max(np.linalg.norm(res.t_ab_init - P.t_ab, axis=1)), np.max(rotation_distance(res.R_ab_init, P.R_ab))],
        )
        worst = np.maximum(
            worst, [np.max(np.linalg.norm(res.t_ab - P.t_ab, axis=1)), np.max(rotation_distance(res.R_ab, P.R_ab))]
        )
        count += P.n
        fam += 1
    return (
        f"noise-free: {count} configurations of {fam} random rig pairs (offsets up to 35% of d, d_L/d in "
        f"[0.15, 0.85], rods tilted up to 0.5 rad, 3.5-12 m):\n"
        f"  exact closed form: max position error {worst_cf[0]:.2e} m, max rotation error {worst_cf[1]:.2e} rad\n"
        f"  refined:           max position error {worst[0]:.2e} m, max rotation error {worst[1]:.2e} rad"
    )


def convergence(seed: int) -> str:
    """Contraction of the camera-point iteration, iteration counts, and the refinement's step sizes."""
    from markercl.solver import _vec as V
    from markercl.solver.closedform import _exact_step
    from markercl.solver.problems import random_problems

    rng = np.random.default_rng(seed)
    lines = [
        "camera-point iteration (noise-free, 2000 random configurations each): ratio of successive changes "
        "|c_{k+1} - c_k| / |c_k - c_{k-1}|, iterations of the exact closed form"
    ]
    for name, kw in (
        ("paper rigs, 3.5-6.5 m", dict()),
        ("offsets up to 35% of d, 3.5-6.5 m", dict(max_offset=0.35)),
        ("paper rigs, 10-30 m", dict(distance=(10.0, 30.0))),
        ("offsets up to 35%, 1.5 m", dict(distance=(1.5, 1.5), max_offset=0.35)),
        ("offsets up to 35%, 6.5 m", dict(distance=(6.5, 6.5), max_offset=0.35)),
    ):
        P = random_problems(rng, 2000, **kw)
        a1, a2 = V.soa(P.rays_a[:, 0]), V.soa(P.rays_a[:, 1])
        b1, b2 = V.soa(P.rays_b[:, 0]), V.soa(P.rays_b[:, 1])
        ga, gb = P.rig_a, P.rig_b
        with np.errstate(invalid="ignore", divide="ignore"):
            mb = V.cross(b1, b2)
            sb2 = V.dot(mb, mb)
            from markercl.solver.closedform import _b_coefficients

            D = dict(
                a1=a1,
                a2=a2,
                cot=V.dot(b1, b2) / np.sqrt(sb2),
                ku=np.stack(_b_coefficients(gb.u, b1, b2, mb, sb2)),
                kS=None if gb.collinear else np.stack(_b_coefficients(gb.S, b1, b2, mb, sb2)),
            )
            c = V.unit(gb.d_R * a1 + gb.d_L * a2)
            l = None
            deltas = []
            for it in range(6):
                l, _, c_new, _ = _exact_step(c, l, D, ga, gb, 0, it == 0)
                deltas.append(V.norm(c_new - c))
                c = c_new
            d = np.array(deltas)
            rate = d[2:5] / d[1:4]
        rate = rate[np.isfinite(rate) & (d[1:4] > 1e-13)]
        it = closed_form(P.rays_a, P.rays_b, ga, gb).hypotheses.iterations[:, 0]
        lines.append(
            f"  {name:36s} ratio median {np.median(rate):.1e}, max {np.max(rate):.1e}; "
            f"iterations mean {it.mean():.2f}, max {it.max()}"
        )
    # refinement: squared Mahalanobis length of successive Gauss-Newton steps from the exact closed form
    from markercl.geometry import so3_exp
    from markercl.solver.refinement import residuals

    cam = c905_like_camera()
    rig_a = Rig("A", cam, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
    rig_b = Rig("B", cam, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])
    P, uv_a, uv_b = visible_problems(
        rng, 5000, rig_a, rig_b, distance=(3.5, 6.5), cone_a=np.radians(25), cone_b=np.radians(25), roll=0.5
    )
    uv_a = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    uv_b = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    cf = closed_form(cam.rays_from_pixels(uv_a), cam.rays_from_pixels(uv_b), ga, gb)
    R, t = cf.R_ab, cf.t_ab
    XB, XA = np.stack([gb.L_m, gb.R_m], 1), np.stack([ga.L_m, ga.R_m], 1)
    w = np.full((P.n, 2), 1 / 0.3)
    lines.append(
        "Gauss-Newton from the exact closed form (5000 poses, 0.3 px): squared Mahalanobis step length d^T J^T J d"
    )
    for k in range(4):
        r, J = residuals(R, t, XB, XA, CameraModel(cam), CameraModel(cam), uv_a, uv_b, w, w)
        JTJ = np.swapaxes(J, 1, 2) @ J
        d = -np.linalg.solve(JTJ, np.einsum("nki,nk->ni", J, r)[..., None])[..., 0]
        m2 = np.einsum("ni,nij,nj->n", d, JTJ, d)
        lines.append(f"  step {k + 1}: median {np.median(m2):.1e}, 99% {np.percentile(m2, 99):.1e}, max {m2.max():.1e}")
        R, t = so3_exp(d[:, :3]) @ R, t + d[:, 3:]
    return "\n".join(lines)


def labels(seed: int) -> str:
    """Consistency score and refined residual for right and swapped L/R labels; the both-swapped pose."""
    from markercl.geometry import rotation_about_axis
    from markercl.solver import consistency_score

    cam = c905_like_camera()
    out = [
        "L/R labels (5000 poses, 3.5-6.5 m, 0.3 px): | rigs | labels | score median (mrad) | score 99% | "
        "residual median (px) | residual 99% | ok |"
    ]
    for name, rigs in (
        (
            "paper",
            (Rig("A", cam, L=[-0.4155, 0, 0], R=[0.4155, 0, 0]), Rig("B", cam, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])),
        ),
        (
            "asymmetric d_L/d = 0.36, 0.33",
            (Rig("A", cam, L=[-0.3, 0, 0], R=[0.531, 0, 0]), Rig("B", cam, L=[-0.25, 0, 0], R=[0.507, 0, 0])),
        ),
    ):
        rng = np.random.default_rng(seed)
        P, ua, ub = visible_problems(
            rng, 5000, *rigs, distance=(3.5, 6.5), cone_a=np.radians(25), cone_b=np.radians(25), roll=0.5
        )
        na = ua + rng.normal(scale=0.3, size=ua.shape)
        nb = ub + rng.normal(scale=0.3, size=ub.shape)
        for lab, (a, b) in (
            ("right", (na, nb)),
            ("swapped in A's image", (na[:, ::-1], nb)),
            ("swapped in B's image", (na, nb[:, ::-1])),
            ("swapped in both", (na[:, ::-1], nb[:, ::-1])),
        ):
            sc = consistency_score(cam.rays_from_pixels(a), cam.rays_from_pixels(b), *rigs)
            r = solve(a, b, *rigs)
            out.append(
                f"  | {name} | {lab} | {1e3 * np.median(sc):.3g} | {1e3 * np.percentile(sc, 99):.3g} | "
                f"{np.nanmedian(r.residual_px):.3g} | {np.nanpercentile(r.residual_px, 99):.3g} | "
                f"{np.mean(r.status == 'ok'):.3f} ({', '.join(sorted(set(r.status)))}) |"
            )
        if name == "paper":
            both = closed_form(P.rays_a[:, ::-1], P.rays_b[:, ::-1], *rigs)
            flipped = rotation_about_axis(P.t_ab, np.pi) @ P.R_ab
            dr = np.degrees(rotation_distance(both.R_ab, flipped))
            dt = np.linalg.norm(both.t_ab - P.t_ab, axis=1)
            out.append(
                f"  both swapped, noise-free, paper rigs: pose vs B turned 180 deg about the line of sight: "
                f"rotation median {np.median(dr):.2f} deg, max {dr.max():.2f} deg; position median "
                f"{100 * np.median(dt):.2f} cm, max {100 * dt.max():.2f} cm"
            )
    return "\n".join(out)


def paper_bias_at_10m(seed: int) -> str:
    """Section 3 quotes 0.57 cm and 0.05 deg of extra error from eqs. 1-2 at about 10 m."""
    from markercl.solver.problems import observe, random_poses

    rng = np.random.default_rng(seed)
    ga = RigGeometry.from_markers([-0.4155, 0, 0], [0.4155, 0, 0])
    gb = RigGeometry.from_markers([-0.3785, 0, 0], [0.3785, 0, 0])
    out = ["noise-free error of the paper's closed form (eqs. 1-2 interpolate the camera point), 9.5-10.5 m:"]
    for cone in (0.0, 10.0, 30.0):
        R, t = random_poses(rng, 4000, (9.5, 10.5), cone_b=np.radians(cone) + 1e-9, roll=0.3)
        res = closed_form(*observe(R, t, ga, gb), ga, gb, "paper")
        ep = np.linalg.norm(res.t_ab - t, axis=1)
        er = np.degrees(rotation_distance(res.R_ab, R))
        out.append(
            f"  B's axis within {cone:4.0f} deg of A's camera: mean {100 * ep.mean():.2f} cm, {er.mean():.3f} deg"
        )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50000, help="configurations (default 50000)")
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--sigma", type=float, default=0.3, help="pixel noise std (px)")
    args = ap.parse_args(argv)
    print(accuracy(args.n, args.seed, args.sigma))
    print()
    print(noise_free(40, max(args.n // 100, 50), args.seed + 1))
    print()
    print(paper_bias_at_10m(args.seed + 2))
    print()
    print(convergence(args.seed + 3))
    print()
    print(labels(args.seed + 4))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
