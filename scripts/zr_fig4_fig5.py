#!/usr/bin/env python
"""Reproduce Fig. 4 and Fig. 5 of Zhou & Roumeliotis (Section VI) with markercl's solvers.

For each bearing-noise level sigma_b (rad) and each of Systems 1, 2 and 5:
``--trials`` random problems (default 10^4, as in the paper) from the
simulation of Section VI (robots start 1-2 m apart and move 3-6 m between
measurements, random orientations), bearings perturbed uniformly in a cone
of half-angle sigma_b, distances by Gaussian noise of sigma_d = 10 sigma_b
(clipped at 1 mm: a measured distance is positive). Each problem is solved
by the closed form; the solution closest to the truth is the estimate
(footnote 6). Reported:

* Fig. 4: median and 25/75 percentiles of the orientation error
  ``|delta theta|`` (eqs. 30-31, the angle of ``C_true C_est^T``) and of the
  position error ``|p_est - p_true|``, over the trials with a real solution;
* Fig. 5: the percentage of trials with 0, 2 or 4 real solutions (whatever
  the sign of the distances, as the paper counts them).

Usage::

    python scripts/zr_fig4_fig5.py                       # 10^4 trials, writes docs/img/zr_fig4.png, zr_fig5.png
    python scripts/zr_fig4_fig5.py --trials 500 --no-plots   # quick look
    python scripts/zr_fig4_fig5.py --json results.json   # also the numbers as JSON

Prints the tables (Markdown) that docs/minimal.md shows.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from markercl.geometry import matrix_from_quat_xyzw  # noqa: E402
from markercl.minimal import solve_system1, solve_system2, solve_system5  # noqa: E402

SYSTEMS = (1, 2, 5)
N_STEPS = {1: 2, 2: 2, 5: 3}
# the paper's x-axis values are not in the text we have; this grid spans noise-free, moderate and large noise
DEFAULT_SIGMAS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.07, 0.1)


# --------------------------------------------------------------------------- batched simulation


def _unit(rng, shape):
    v = rng.standard_normal(shape + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rotations(rng, shape):
    """Uniformly random rotations: normalised Gaussian quaternions."""
    return matrix_from_quat_xyzw(rng.standard_normal(shape + (4,)))


def scenarios(rng, n, k):
    """n scenarios of k steps: positions p1 (n,k,3), p2 (n,k,3), truth R (n,3,3), t (n,3).

    Orientations at the later steps do not enter Systems 1, 2, 5 once the
    bearings are expressed in the initial frames (``b_i := {}^1_iC {}^ib_j``),
    and cone noise is rotation invariant, so only positions are drawn per step.
    The library's simulator (markercl.minimal.simulate), used by the tests,
    draws full poses; this one is the same distribution, batched.
    """

    def positions():
        p = np.zeros((n, k, 3))
        steps = _unit(rng, (n, k - 1)) * rng.uniform(3.0, 6.0, (n, k - 1, 1))
        p[:, 1:] = np.cumsum(steps, axis=1)
        return p

    p1, p2 = positions(), positions()
    R = _rotations(rng, (n,))
    t = _unit(rng, (n,)) * rng.uniform(1.0, 2.0, (n, 1))
    return p1, p2, R, t


def cone(rng, b, sigma):
    """Unit vectors uniform in the cone of half-angle sigma around unit b (n, 3)."""
    if sigma <= 0:
        return b.copy()
    n = len(b)
    cos_t = rng.uniform(math.cos(sigma), 1.0, n)
    sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t**2))
    phi = rng.uniform(0, 2 * math.pi, n)
    helper = np.where(np.abs(b[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(b, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(b, u)
    out = cos_t[:, None] * b + sin_t[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def rotation_error(R_true, R_est):
    """|delta theta| of eqs. 30-31: the angle of R_true R_est^T (2 asin(|R_t - R_e|_F / 2 sqrt 2))."""
    f = np.linalg.norm(R_true - R_est)
    return 2.0 * math.asin(min(1.0, f / (2.0 * math.sqrt(2.0))))


# --------------------------------------------------------------------------- one noise level


def run_level(system, sigma_b, sc, rng):
    p1, p2, R, t = sc
    n = len(t)
    sigma_d = 10.0 * sigma_b
    rel = t[:, None, :] + np.einsum("nij,nkj->nki", R, p2) - p1  # r_k, frame {1}
    dist = np.linalg.norm(rel, axis=2)
    u = rel / dist[..., None]
    b1 = cone(rng, u[:, 0], sigma_b)  # b_1 in {1}
    b2 = cone(rng, -np.einsum("nji,nj->ni", R, u[:, 0]), sigma_b)  # b_2 in {2}
    d = dist + (rng.normal(0.0, sigma_d, dist.shape) if sigma_d > 0 else 0.0)
    used = {1: [0, 1], 2: [], 5: [1, 2]}[system]  # the distances the system uses
    clipped_pct = 100.0 * np.count_nonzero(d[:, used] < 1e-3) / max(1, d[:, used].size)
    d = np.maximum(d, 1e-3)
    b3 = cone(rng, u[:, 1], sigma_b) if system == 2 else None  # b_3 in {1}
    rot, pos, n_real = [], [], np.zeros(n, dtype=int)
    for i in range(n):
        if system == 1:
            res = solve_system1(d[i, 0], b1[i], b2[i], p1[i, 1], p2[i, 1], d[i, 1])
        elif system == 2:
            res = solve_system2(b1[i], b2[i], b3[i], p1[i, 1], p2[i, 1])
        else:
            res = solve_system5(b1[i], b2[i], p1[i, 1], p2[i, 1], d[i, 1], p1[i, 2], p2[i, 2], d[i, 2])
        n_real[i] = res.n_real
        if res.solutions:
            errs = [(rotation_error(R[i], s.R_12), float(np.linalg.norm(s.t_12 - t[i]))) for s in res.solutions]
            e = min(errs, key=max)  # footnote 6: closest to the truth
            rot.append(e[0])
            pos.append(e[1])
    rot, pos = np.array(rot), np.array(pos)
    q = [25, 50, 75]
    return {
        "system": system,
        "sigma_b": sigma_b,
        "sigma_d": sigma_d,
        "trials": n,
        "with_solution": int(len(rot)),
        "distance_clipped_pct": float(clipped_pct),
        "rot_q25_50_75": np.percentile(rot, q).tolist() if len(rot) else [math.nan] * 3,
        "pos_q25_50_75": np.percentile(pos, q).tolist() if len(pos) else [math.nan] * 3,
        "real_pct": {str(k): 100.0 * np.count_nonzero(n_real == k) / n for k in (0, 1, 2, 3, 4)},
    }


# --------------------------------------------------------------------------- output


def tables(results) -> str:
    lines = []
    lines.append(
        "Fig. 4: orientation error |dtheta| (rad) and position error |dp| (m), "
        "median [25%, 75%] over the trials with a real solution"
    )
    lines.append("")
    lines.append(
        "| sigma_b (rad) | sigma_d (m) | System | orientation median [25%, 75%] | "
        "position median [25%, 75%] | trials with a solution |"
    )
    lines.append("|---:|---:|---:|---|---|---:|")
    for r in results:
        a, b = r["rot_q25_50_75"], r["pos_q25_50_75"]
        lines.append(
            f"| {r['sigma_b']:.3f} | {r['sigma_d']:.2f} | {r['system']} | "
            f"{a[1]:.3g} [{a[0]:.3g}, {a[2]:.3g}] | {b[1]:.3g} [{b[0]:.3g}, {b[2]:.3g}] | "
            f"{r['with_solution']}/{r['trials']} |"
        )
    lines.append("")
    lines.append("Fig. 5: percentage of trials with 0, 2 or 4 real solutions")
    lines.append("")
    lines.append("| sigma_b (rad) | System 1: 0 / 2 | System 2: 0 / 2 | System 5: 0 / 2 / 4 |")
    lines.append("|---:|---|---|---|")
    by = {(r["system"], r["sigma_b"]): r for r in results}
    for s in sorted({r["sigma_b"] for r in results}):
        cells = []
        for system in SYSTEMS:
            r = by.get((system, s))
            if r is None:
                cells.append("-")
                continue
            p = r["real_pct"]
            ks = ("0", "2") if system in (1, 2) else ("0", "2", "4")
            odd = p["1"] + p["3"]
            cells.append(" / ".join(f"{p[k]:.1f}" for k in ks) + (f" (odd {odd:.2f})" if odd else ""))
        lines.append(f"| {s:.3f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plots(results, outdir: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir.mkdir(parents=True, exist_ok=True)
    markers = {1: "o", 2: "s", 5: "^"}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in (
        (axes[0], "rot_q25_50_75", "orientation error |δθ| (rad)"),
        (axes[1], "pos_q25_50_75", "position error (m)"),
    ):
        for k, system in enumerate(SYSTEMS):
            rs = [r for r in results if r["system"] == system and r["sigma_b"] > 0]
            x = np.array([r["sigma_b"] for r in rs]) * (1.0 + 0.06 * (k - 1))  # small offsets, log axis
            q = np.array([r[key] for r in rs])
            ax.errorbar(
                x,
                q[:, 1],
                yerr=[q[:, 1] - q[:, 0], q[:, 2] - q[:, 1]],
                marker=markers[system],
                capsize=3,
                label=f"System {system}",
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("bearing noise σ_b (rad), σ_d = 10 σ_b (m)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    fig.suptitle(f"Zhou & Roumeliotis Fig. 4 (markercl): median, 25-75% quartiles, {results[0]['trials']} trials/point")
    fig.tight_layout()
    fig.savefig(outdir / "zr_fig4.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, system in zip(axes, SYSTEMS):
        rs = [r for r in results if r["system"] == system]
        x = np.arange(len(rs))
        width = 0.27
        for j, k in enumerate(("0", "2", "4")):
            ax.bar(x + (j - 1) * width, [r["real_pct"][k] for r in rs], width, label=f"{k} real")
        ax.set_xticks(x, [f"{r['sigma_b']:g}" for r in rs], rotation=45)
        ax.set_xlabel("σ_b (rad)")
        ax.set_title(f"System {system}")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("% of trials")
    axes[0].legend()
    fig.suptitle("Zhou & Roumeliotis Fig. 5 (markercl): number of real solutions")
    fig.tight_layout()
    fig.savefig(outdir / "zr_fig5.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10_000, help="trials per noise level and system (paper: 10^4)")
    ap.add_argument("--sigmas", type=float, nargs="+", default=list(DEFAULT_SIGMAS), help="sigma_b values (rad)")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--outdir", type=Path, default=ROOT / "docs" / "img")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--json", type=Path, help="write the numbers here")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    results = []
    t0 = time.perf_counter()
    for system in SYSTEMS:
        sc = scenarios(rng, args.trials, N_STEPS[system])  # the same trajectories at every noise level
        for s in args.sigmas:
            r = run_level(system, s, sc, rng)
            results.append(r)
            print(
                f"system {system} sigma_b {s:.3f}: {r['with_solution']}/{r['trials']} solved, real {r['real_pct']}",
                file=sys.stderr,
            )
    results.sort(key=lambda r: (r["sigma_b"], r["system"]))
    print(tables(results))
    print(
        f"\n(total {time.perf_counter() - t0:.0f} s; command: python scripts/zr_fig4_fig5.py "
        f"--trials {args.trials} --seed {args.seed})"
    )
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    if not args.no_plots:
        plots(results, args.outdir)
        print(f"figures: {args.outdir / 'zr_fig4.png'}, {args.outdir / 'zr_fig5.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
