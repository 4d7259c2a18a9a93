#!/usr/bin/env python
"""How often every base system's solver finds the truth, over many random instances (issue 18).

For each system: ``--trials`` random noise-free problems of the Section VI
simulation, each measured in a random Lemma-1 form (robots swapped half the
time, steps permuted, placed at random increasing steps among k + 2) and
solved through the Python API, ``solve_minimal`` (reduction, base solver,
mapping back). Counted: the truth among the returned solutions (to 1e-9 rad
and 1e-9 m), the largest measurement residual of any returned solution
(feasible ones against the measurements, the others with the bearings as
lines), the statuses, the number of real solutions, the time per solve.
Systems 3 and 4: whether the returned circle of poses holds the truth.

Usage::

    python scripts/zr_check.py                         # 10^4 per system, all systems, 2 processes
    python scripts/zr_check.py --trials 1000 --systems 13 14
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from markercl.minimal import SOLVERS, base_system, measurement_errors, solve_minimal  # noqa: E402
from markercl.minimal.simulate import closest_solution, measure, random_scenario  # noqa: E402
from markercl.minimal.taxonomy import swap_robots  # noqa: E402

TOL = 1e-9


def _form(rng, comb):
    if rng.random() < 0.5:
        comb = swap_robots(comb)
    comb = [comb[i] for i in rng.permutation(len(comb))]
    n_steps = len(comb) + 2
    steps = np.sort(rng.choice(n_steps, len(comb), replace=False))
    return dict(zip(steps.tolist(), comb)), n_steps


def chunk(args):
    number, seed, n = args
    rng = np.random.default_rng([seed, number])
    comb = base_system(number).combination
    out = {"found": 0, "n": 0, "worst": 0.0, "status": {}, "n_real": {}, "used": {}, "times": [], "misses": []}
    for i in range(n):
        pattern, n_steps = _form(rng, comb)
        sc = random_scenario(rng, n_steps)
        problem = measure(sc, pattern)
        t0 = time.perf_counter()
        res = solve_minimal(problem)
        out["times"].append(time.perf_counter() - t0)
        out["n"] += 1
        out["status"][res.status] = out["status"].get(res.status, 0) + 1
        out["n_real"][len(res.solutions)] = out["n_real"].get(len(res.solutions), 0) + 1
        used = res.base.details.get("method", SOLVERS[number].method)  # the fallback (homotopy) when it answered
        out["used"][used] = out["used"].get(used, 0) + 1
        if res.family is not None:
            rot, pos = res.family.distance_to(sc.R_12, sc.t_12)
            ok = rot <= 1e-8 and pos <= 1e-8
        else:
            for s in res.solutions:
                e = measurement_errors(problem, s.R_12, s.t_12, up_to_sign=not s.feasible).max()
                out["worst"] = max(out["worst"], float(e))
            best, err = closest_solution(res.solutions, sc)
            ok = best is not None and err[0] <= TOL and err[1] <= TOL
        out["found"] += ok
        if not ok:
            out["misses"].append((seed, i, res.status))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10_000)
    ap.add_argument("--systems", type=int, nargs="+", default=sorted(SOLVERS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=18)
    args = ap.parse_args(argv)
    print(
        "| System | method used (trials) | trials | truth found | largest residual | statuses | real solutions: count "
        "(trials) | time per solve, median [p90] (ms) |"
    )
    print("|---:|---|---:|---:|---:|---|---|---|")
    for number in args.systems:
        per = 250
        jobs = [
            (number, args.seed * 100_000 + c, min(per, args.trials - c * per)) for c in range(-(-args.trials // per))
        ]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as ex:
            parts = list(ex.map(chunk, jobs))
        agg = {"found": 0, "n": 0, "worst": 0.0, "status": {}, "n_real": {}, "used": {}, "times": [], "misses": []}
        for p in parts:
            agg["found"] += p["found"]
            agg["n"] += p["n"]
            agg["worst"] = max(agg["worst"], p["worst"])
            agg["times"] += p["times"]
            agg["misses"] += p["misses"]
            for key in ("status", "n_real", "used"):
                for k, v in p[key].items():
                    agg[key][k] = agg[key].get(k, 0) + v
        t = 1e3 * np.array(agg["times"])
        st = ", ".join(f"{k} {v}" for k, v in sorted(agg["status"].items()))
        nr = ", ".join(f"{k}: {v}" for k, v in sorted(agg["n_real"].items()))
        used = ", ".join(f"{k} {v}" for k, v in sorted(agg["used"].items()))
        print(
            f"| {number} | {used} | {agg['n']} | "
            f"{agg['found']} ({100 * agg['found'] / agg['n']:.2f} %) | "
            f"{agg['worst']:.1e} | {st} | {nr} | {np.median(t):.3g} [{np.percentile(t, 90):.3g}] |",
            flush=True,
        )
        if agg["misses"]:
            print(f"    misses (seed, index, status): {agg['misses'][:20]}", file=sys.stderr, flush=True)
        print(f"    ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(f"\n(command: python scripts/zr_check.py --trials {args.trials} --seed {args.seed})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
