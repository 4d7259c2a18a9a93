#!/usr/bin/env python
"""Fig. 4 and Fig. 5 of Zhou & Roumeliotis (Section VI), extended to every base system with isolated solutions.

For each system (1, 2, 5-14; Systems 3 and 4 determine only a circle of
poses) and each bearing-noise level sigma_b (rad): random problems from the
simulation of Section VI (``markercl.minimal.simulate``: robots start 1-2 m
apart and move 3-6 m between measurements, random orientations), bearings
uniform in a cone of half-angle sigma_b, distances with Gaussian noise
sigma_d = 10 sigma_b (clipped at 1 mm). The same trajectories at every noise
level. Each problem is solved by the system's solver in base form; the real
solution closest to the truth is the estimate (footnote 6). Reported:

* Fig. 4: median and 25/75 percentiles of the orientation error
  ``|delta theta|`` (eqs. 30-31, the angle of ``C_true C_est^T``) and of the
  position error, over the trials with a real solution;
* Fig. 5: how often each number of real solutions occurs (whatever the sign
  of the distances, as the paper counts them).

Usage::

    python scripts/zr_fig4_fig5.py      # 10^4 trials (closed forms), 500 (homotopy); docs/img/zr_fig4.png, zr_fig5.png
    python scripts/zr_fig4_fig5.py --trials 500 --trials-homotopy 50 --no-plots   # quick look
    python scripts/zr_fig4_fig5.py --trials 2000 --trials-homotopy 2000 --json out.json   # keep the numbers
    python scripts/zr_fig4_fig5.py --from-json out.json      # tables and figures again, no trials
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from markercl.minimal import SOLVERS, base_system  # noqa: E402
from markercl.minimal.simulate import closest_solution, measure_combination, random_scenario  # noqa: E402

SYSTEMS = tuple(n for n in sorted(SOLVERS) if SOLVERS[n].max_solutions is not None)
# the paper's x-axis values are not in the text we have; this grid spans noise-free, moderate and large noise
DEFAULT_SIGMAS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1)


def chunk(args):
    """Trials ``[start, start + n)`` of one system at every noise level (same trajectories per trial)."""
    number, seed, start, n, sigmas = args
    comb = base_system(number).combination
    out = {s: {"rot": [], "pos": [], "n_real": []} for s in sigmas}
    for i in range(start, start + n):
        sc = random_scenario(np.random.default_rng([seed, number, i]), len(comb))
        for k, s in enumerate(sigmas):
            rng = np.random.default_rng([seed, number, i, k, 1])
            problem = measure_combination(sc, comb, rng=rng, sigma_b=s, sigma_d=10 * s)
            res = SOLVERS[number].solve(problem)
            out[s]["n_real"].append(res.n_real)
            if res.solutions:
                _, e = closest_solution(res.solutions, sc)
                out[s]["rot"].append(e[0])
                out[s]["pos"].append(e[1])
    return number, out


def collect(systems, trials, trials_homotopy, sigmas, seed, workers):
    jobs = []
    for number in systems:
        n = trials if SOLVERS[number].method == "closed form" else trials_homotopy
        per = max(1, min(500, n // 8))
        jobs += [(number, seed, a, min(per, n - a), sigmas) for a in range(0, n, per)]
    merged = {n: {s: {"rot": [], "pos": [], "n_real": []} for s in sigmas} for n in systems}
    with ProcessPoolExecutor(workers) as ex:
        for number, out in ex.map(chunk, jobs):
            for s in sigmas:
                for key in ("rot", "pos", "n_real"):
                    merged[number][s][key] += out[s][key]
    results = []
    for number in systems:
        for s in sigmas:
            m = merged[number][s]
            rot, pos, nr = np.array(m["rot"]), np.array(m["pos"]), np.array(m["n_real"])
            q = [25, 50, 75]
            results.append(
                {
                    "system": number,
                    "sigma_b": s,
                    "sigma_d": 10 * s,
                    "trials": len(nr),
                    "with_solution": len(rot),
                    "rot_q25_50_75": np.percentile(rot, q).tolist() if len(rot) else [math.nan] * 3,
                    "pos_q25_50_75": np.percentile(pos, q).tolist() if len(pos) else [math.nan] * 3,
                    "real_pct": {str(k): 100.0 * np.count_nonzero(nr == k) / len(nr) for k in range(int(nr.max()) + 1)},
                }
            )
    return results


def tables(results) -> str:
    lines = [
        "Fig. 4: orientation error |dtheta| (rad) and position error |dp| (m), median [25%, 75%] over the trials "
        "with a real solution",
        "",
        "| System | sigma_b (rad) | sigma_d (m) | orientation median [25%, 75%] | position median [25%, 75%] | "
        "trials with a solution |",
        "|---:|---:|---:|---|---|---:|",
    ]
    for r in results:
        a, b = r["rot_q25_50_75"], r["pos_q25_50_75"]
        lines.append(
            f"| {r['system']} | {r['sigma_b']:.3f} | {r['sigma_d']:.2f} | {a[1]:.3g} [{a[0]:.3g}, {a[2]:.3g}] | "
            f"{b[1]:.3g} [{b[0]:.3g}, {b[2]:.3g}] | {r['with_solution']}/{r['trials']} |"
        )
    lines += ["", "Fig. 5: percentage of trials with k real solutions (k: percentage, zero shares left out)", ""]
    sigmas = sorted({r["sigma_b"] for r in results})
    lines.append("| System | " + " | ".join(f"sigma_b = {s:g}" for s in sigmas) + " |")
    lines.append("|---:|" + "---|" * len(sigmas))
    by = {(r["system"], r["sigma_b"]): r for r in results}
    for number in sorted({r["system"] for r in results}):
        cells = []
        for s in sigmas:
            p = by[(number, s)]["real_pct"]
            cells.append(", ".join(f"{k}: {v:.1f}" for k, v in p.items() if v > 0))
        lines.append(f"| {number} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Fig. 4's two columns: the closed forms, and the systems solved by eigenproblems, templates, homotopy
GROUPS = ((1, 2, 5, 6, 7), (8, 9, 10, 11, 12, 13, 14))


def plots(results, outdir: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir.mkdir(parents=True, exist_ok=True)
    systems = sorted({r["system"] for r in results})
    groups = [g for g in ([n for n in grp if n in systems] for grp in GROUPS) if g]
    groups += (
        [[n for n in systems if not any(n in g for g in GROUPS)]]
        if any(not any(n in g for g in GROUPS) for n in systems)
        else []
    )
    colors = plt.get_cmap("tab10")
    trials = {r["system"]: r["trials"] for r in results}
    fig, axes = plt.subplots(2, len(groups), figsize=(6.2 * len(groups), 8.4), sharey="row", squeeze=False)
    for col, group in enumerate(groups):
        for row, (key, label) in enumerate(
            (("rot_q25_50_75", "orientation error |δθ| (rad)"), ("pos_q25_50_75", "position error |δp| (m)"))
        ):
            ax = axes[row, col]
            for k, system in enumerate(group):
                rs = [r for r in results if r["system"] == system and r["sigma_b"] > 0]
                x = np.array([r["sigma_b"] for r in rs]) * (1.0 + 0.04 * (k - (len(group) - 1) / 2))
                q = np.array([r[key] for r in rs])
                ax.errorbar(
                    x,
                    q[:, 1],
                    yerr=[q[:, 1] - q[:, 0], q[:, 2] - q[:, 1]],
                    marker="os^dv<>"[k % 7],
                    ms=5,
                    capsize=2.5,
                    lw=1.4,
                    color=colors(k),
                    label=f"System {system} ({trials[system]} trials/level)",
                )
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            if row == 1:
                ax.set_xlabel("bearing noise σ_b (rad); distance noise σ_d = 10 σ_b (m)")
            if col == 0:
                ax.set_ylabel(label)
            if row == 0:
                kind = "closed forms" if set(group) <= set(GROUPS[0]) else "eigenproblems, templates, homotopy"
                ax.set_title(f"Systems {group[0]}-{group[-1]}: {kind}", fontsize=10)
                ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Zhou & Roumeliotis Fig. 4 for every system (markercl): median, bars 25-75 % quartiles")
    fig.tight_layout()
    fig.savefig(outdir / "zr_fig4.png", dpi=100)
    plt.close(fig)

    ks_all = sorted({int(k) for r in results for k, v in r["real_pct"].items() if v > 0})
    kcolor = {k: plt.get_cmap("tab10")(i % 10) for i, k in enumerate(ks_all)}
    ncol = 4
    nrow = -(-len(systems) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 2.9 * nrow + 0.8), sharey=True, squeeze=False)
    for ax, system in zip(axes.flat, systems):
        rs = [r for r in results if r["system"] == system]
        ks = [k for k in ks_all if any(r["real_pct"].get(str(k), 0) > 0 for r in rs)]
        x = np.arange(len(rs))
        width = 0.8 / max(1, len(ks))
        for j, k in enumerate(ks):
            ax.bar(
                x + (j - len(ks) / 2 + 0.5) * width,
                [r["real_pct"].get(str(k), 0) for r in rs],
                width,
                color=kcolor[k],
            )
        ax.set_xticks(x, [f"{r['sigma_b']:g}" for r in rs], fontsize=8)
        ax.set_ylim(0, 103)
        ax.set_title(f"System {system} ({rs[0]['trials']} trials/level)", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    for ax in list(axes.flat)[len(systems) :]:
        ax.axis("off")
    handles = [plt.Rectangle((0, 0), 1, 1, color=kcolor[k]) for k in ks_all]
    fig.legend(
        handles, [str(k) for k in ks_all], title="real solutions", ncol=len(ks_all), loc="lower center", fontsize=8
    )
    fig.supylabel("% of trials")
    fig.suptitle("Zhou & Roumeliotis Fig. 5 for every system (markercl): number of real solutions vs σ_b (rad)")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(outdir / "zr_fig5.png", dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10_000, help="trials per level, closed forms (paper: 10^4)")
    ap.add_argument("--trials-homotopy", type=int, default=500, help="trials per level, homotopy systems")
    ap.add_argument("--sigmas", type=float, nargs="+", default=list(DEFAULT_SIGMAS), help="sigma_b values (rad)")
    ap.add_argument("--systems", type=int, nargs="+", default=list(SYSTEMS))
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--outdir", type=Path, default=ROOT / "docs" / "img")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--json", type=Path, help="write the numbers here")
    ap.add_argument("--from-json", type=Path, help="no trials: tables and figures from the numbers of a --json run")
    args = ap.parse_args(argv)
    if args.from_json:
        results = json.loads(args.from_json.read_text())
        print(tables(results))
        if not args.no_plots:
            plots(results, args.outdir)
            print(f"figures: {args.outdir / 'zr_fig4.png'}, {args.outdir / 'zr_fig5.png'}")
        return 0
    t0 = time.perf_counter()
    results = collect(args.systems, args.trials, args.trials_homotopy, tuple(args.sigmas), args.seed, args.workers)
    print(tables(results))
    print(
        f"\n(total {time.perf_counter() - t0:.0f} s; command: python scripts/zr_fig4_fig5.py --trials {args.trials} "
        f"--trials-homotopy {args.trials_homotopy} --seed {args.seed})"
    )
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    if not args.no_plots:
        plots(results, args.outdir)
        print(f"figures: {args.outdir / 'zr_fig4.png'}, {args.outdir / 'zr_fig5.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
