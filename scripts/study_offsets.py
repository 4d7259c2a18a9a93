#!/usr/bin/env python
"""Dugas et al., Section 6: cameras offset from their LED line, and the correction of eq. 26.

The paper's experiment: both cameras offset by 35% of their baseline (28 cm
for d = 0.8 m) in the direction of n_A (eq. 9, the normal of the plane of
A's rod and B's camera: "up" for rigs facing each other), B at l = 11 m,
ideal (noise-free) bearings as in the paper's MATLAB simulation. The paper
reports, after correction, position errors up to 20 cm at sharp beta and
below 3 cm (orientation about 0.006 rad) with B within 45 deg of A's
optical axis.

Printed, per band of B's angle off A's optical axis: the mean and maximum
position error and the mean orientation error of

* the paper's closed form without correction (eqs. 1-18),
* with the correction of eqs. 19-26 (``paper_eq26``),
* the exact closed form (camera offsets in the model), and
* the refined solution (Levenberg-Marquardt on the four bearings),

then the paper's comparison with bearing noise (sigma_phi = 0.0003 rad on
each ray, "approximately 0.3 pixel"), and with ``--readings`` the evidence
for the reading of the garbled eq. 26: the error of every sign choice.

    python scripts/study_offsets.py
    python scripts/study_offsets.py --readings
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from markercl.geometry import normalize, rotation_distance
from markercl.solver import BearingModel, RigGeometry, closed_form, refine
from markercl.solver import _vec as V
from markercl.solver.paper import EQ26_READING, paper_core
from markercl.solver.problems import cap_directions, observe

D_A, D_B = 0.831, 0.757
FRACTION = 0.35
BANDS = [(0, 15), (15, 30), (30, 45), (45, 60), (60, 75)]


def configurations(rng, n, l=11.0, max_off_axis=np.radians(75), side=1.0, which="AB"):
    """B at distance l within max_off_axis of A's optical axis, facing A (10 deg, roll 0.2 rad);
    offsets of FRACTION * d along side * n_A (both cameras, or only 'A' / 'B')."""
    t = cap_directions(rng, n, [0.0, 0.0, 1.0], max_off_axis) * l
    z = cap_directions(rng, n, -t, np.radians(10))
    e = np.broadcast_to([-1.0, 0.0, 0.0], z.shape)
    x0 = normalize(e - np.sum(e * z, axis=1, keepdims=True) * z)
    R = np.stack([x0, np.cross(z, x0), z], axis=2)
    roll = rng.uniform(-0.2, 0.2, n)
    c, s = np.cos(roll), np.sin(roll)
    Rz = np.zeros((n, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R = R @ Rz
    u = np.array([1.0, 0.0, 0.0])
    n_A = side * normalize(np.cross(u, t))  # eq. 9 with C_A R_A along u
    S_A = FRACTION * D_A * n_A if "A" in which else np.zeros((n, 3))
    nb = np.einsum("nji,nj->ni", R, n_A)  # n_A in B's frame, perpendicular to B's rod
    nb = normalize(nb - np.outer(nb @ u, u))
    S_B = FRACTION * D_B * nb if "B" in which else np.zeros((n, 3))
    ga = RigGeometry.from_markers(-S_A - D_A / 2 * u, -S_A + D_A / 2 * u)
    gb = RigGeometry.from_markers(-S_B - D_B / 2 * u, -S_B + D_B / 2 * u)
    ra, rb = observe(R, t, ga, gb)
    off_axis = np.degrees(np.arccos(t[:, 2] / l))
    return R, t, ra, rb, ga, gb, off_axis


def errors(R_est, t_est, R, t):
    return np.linalg.norm(t_est - t, axis=1), rotation_distance(R_est, R)


def methods(R, t, ra, rb, ga, gb, sigma=None):
    out = {}
    for name, m in (
        ("no correction (eqs. 1-18)", "paper"),
        ("eq. 26 correction", "paper_eq26"),
        ("exact closed form", "exact"),
    ):
        res = closed_form(ra, rb, ga, gb, m)
        out[name] = (res.R_ab, res.t_ab)
    ex = closed_form(ra, rb, ga, gb, "exact")
    ma, mb = BearingModel(ra), BearingModel(rb)
    w = np.full((len(t), 2), 1.0 if sigma is None else 1.0 / sigma)
    rr = refine(ex.R_ab, ex.t_ab, ma.observation, mb.observation, ga, gb, ma, mb, w, w)
    out["refined (4 bearings)"] = (rr.R_ab, rr.t_ab)
    return out


def table(n, seed) -> str:
    rng = np.random.default_rng(seed)
    R, t, ra, rb, ga, gb, off = configurations(rng, n)
    res = methods(R, t, ra, rb, ga, gb)
    lines = [
        f"l = 11 m, offsets {FRACTION:.0%} of d along +n_A on both cameras ({FRACTION * D_A:.3f} m and "
        f"{FRACTION * D_B:.3f} m), ideal bearings, n = {n} (seed {seed})",
        "",
        "| B off A's axis (deg) | n | method | mean pos (cm) | max pos (cm) | mean rot (rad) | max rot (rad) |",
        "|---|---|---|---|---|---|---|",
    ]
    for lo, hi in BANDS:
        band = (off >= lo) & (off < hi)
        for name, (Re, te) in res.items():
            ep, er = errors(Re[band], te[band], R[band], t[band])
            lines.append(
                f"| {lo}-{hi} | {band.sum()} | {name} | {100 * ep.mean():.3g} | {100 * ep.max():.3g} | "
                f"{er.mean():.3g} | {er.max():.3g} |"
            )
    # the paper's headline: within 45 deg of A's axis
    band = off < 45
    lines += ["", "B within 45 deg of A's optical axis:"]
    for name, (Re, te) in res.items():
        ep, er = errors(Re[band], te[band], R[band], t[band])
        lines.append(
            f"  {name:28s} position mean {100 * ep.mean():.3g} cm, max {100 * ep.max():.3g} cm; "
            f"orientation mean {er.mean():.3g} rad"
        )
    # offsets on the other side of A's rod plane (-n_A): eq. 26's angles are unsigned
    R2, t2, ra2, rb2, ga2, gb2, off2 = configurations(np.random.default_rng(seed + 1), n, side=-1.0)
    res2 = methods(R2, t2, ra2, rb2, ga2, gb2)
    lines += ["", "offsets along -n_A instead (B within 45 deg of A's axis):"]
    band = off2 < 45
    for name, (Re, te) in res2.items():
        ep, er = errors(Re[band], te[band], R2[band], t2[band])
        lines.append(
            f"  {name:28s} position mean {100 * ep.mean():.3g} cm, max {100 * ep.max():.3g} cm; "
            f"orientation mean {er.mean():.3g} rad"
        )
    return "\n".join(lines)


def noise_comparison(n, seed, sigma_phi=3e-4) -> str:
    """The paper's comparison: the correction's residual error against the error bearing noise causes."""
    rng = np.random.default_rng(seed + 2)
    R, t, ra, rb, ga, gb, off = configurations(rng, n, max_off_axis=np.radians(45))
    # the paper's method on collinear rigs with bearing noise
    g0a = RigGeometry.from_markers([-D_A / 2, 0, 0], [D_A / 2, 0, 0])
    g0b = RigGeometry.from_markers([-D_B / 2, 0, 0], [D_B / 2, 0, 0])
    ra0, rb0 = observe(R, t, g0a, g0b)

    def noisy(rays):
        x = rays + rng.normal(scale=sigma_phi, size=rays.shape)
        return x / np.linalg.norm(x, axis=-1, keepdims=True)

    res0 = closed_form(noisy(ra0), noisy(rb0), g0a, g0b, "paper")
    e_noise, _ = errors(res0.R_ab, res0.t_ab, R, t)
    corr = closed_form(ra, rb, ga, gb, "paper_eq26")
    e_corr, _ = errors(corr.R_ab, corr.t_ab, R, t)
    # the same noise with the offset rigs: eq. 26 vs refinement vs the bound
    nra, nrb = noisy(ra), noisy(rb)
    res = methods(R, t, nra, nrb, ga, gb, sigma=sigma_phi)
    from markercl.solver import BearingModel as BM
    from markercl.solver import pose_covariance

    C = pose_covariance(R, t, ga, gb, BM(ra), BM(rb), sigma_phi)
    bound = np.sqrt(np.mean(np.einsum("nii->n", C[:, 3:, 3:])))
    lines = [
        f"bearing noise sigma_phi = {sigma_phi} rad on each ray, B within 45 deg of A's axis, n = {n}:",
        f"  mean position error of eq. 26 without noise (its bias): {100 * e_corr.mean():.3g} cm",
        f"  mean position error from the noise alone (collinear rigs, eqs. 1-18): {100 * e_noise.mean():.3g} cm",
        f"  ratio: {e_corr.mean() / e_noise.mean():.2f} (the paper: 'generally less than 40%')",
        "  with noise and offsets (RMS position error):",
    ]
    for name, (Re, te) in res.items():
        ep, er = errors(Re, te, R, t)
        lines.append(f"    {name:28s} {100 * np.sqrt(np.mean(ep**2)):.3g} cm")
    lines.append(f"    {'Cramer-Rao bound':28s} {100 * bound:.3g} cm")
    return "\n".join(lines)


def readings(n, seed) -> str:
    """Every sign choice of eq. 26 (eps_l, R_eps^A, R_eps^B), one offset at a time and both."""
    lines = [
        "eq. 26 readings: mean position error (cm) / mean orientation error (rad), B within 45 deg of A's axis",
        "",
        "| offset | direction | none | " + " | ".join(str(r) for r in itertools.product((1, -1), repeat=3)) + " |",
        "|---|---|---|" + "---|" * 8,
    ]
    for which, side, along in (("A", 1.0, "n_A"), ("B", 1.0, "n_A"), ("AB", 1.0, "n_A"), ("A", 1.0, "P_B")):
        rng = np.random.default_rng(seed + 3)
        R, t, ra, rb, ga, gb, off = configurations(rng, n, max_off_axis=np.radians(45), side=side, which=which)
        if along == "P_B":  # A's camera moved towards B: fixes the sign of eps_l (eqs. 19-21)
            u = np.array([1.0, 0, 0])
            S_A = FRACTION * D_A * normalize(t)
            ga = RigGeometry.from_markers(-S_A - D_A / 2 * u, -S_A + D_A / 2 * u)
            gb = RigGeometry.from_markers([-D_B / 2, 0, 0], [D_B / 2, 0, 0])
            ra, rb = observe(R, t, ga, gb)
        cells = []
        for corr, rd in [(False, EQ26_READING)] + [(True, r) for r in itertools.product((1, -1), repeat=3)]:
            core = paper_core(
                V.soa(ra[:, 0]), V.soa(ra[:, 1]), V.soa(rb[:, 0]), V.soa(rb[:, 1]), ga, gb, correction=corr, reading=rd
            )[0]
            ep, er = errors(V.mat_aos(core["R"]), V.aos(core["t"]), R, t)
            mark = "**" if corr and rd == EQ26_READING else ""
            cells.append(f"{mark}{100 * ep.mean():.3g} / {er.mean():.2g}{mark}")
        lines.append(f"| {which} | {along} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"chosen reading {EQ26_READING} (bold): R_eps^B T_eps T R_eps^A R2 R1 F'_B, S_i from the camera "
        "to its rod, both rotations right-handed about L_A -> R_A",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--readings", action="store_true", help="print the eq. 26 sign readings table")
    args = ap.parse_args(argv)
    print(table(args.n, args.seed))
    print()
    print(noise_comparison(args.n, args.seed))
    if args.readings:
        print()
        print(readings(args.n, args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
