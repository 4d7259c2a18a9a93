"""Benchmark part ``minimal``: time per solve of every Zhou-Roumeliotis base system (run by scripts/bench.py).

Per base system (3 and 4 included: they return a family), ``RUNS`` runs; in
each, the median wall time of one solve through the Python API,
``solve_minimal``, on random noise-free problems of the Section VI
simulation put in a non-base form (robots swapped, steps reversed, at steps
1..k of k + 1: reduction + solve + mapping back), and of the base solver on
the base form. Reported: the median of the run medians, with the lowest and
highest run median beside it (the machine is shared: compare within a run).

Standalone::

    python scripts/bench_minimal.py            # all systems, 5 runs, prints a Markdown table
    python scripts/bench_minimal.py --runs 7 --systems 13 14
    python scripts/bench_minimal.py --systems 14 --backend numba numpy   # both trackers, same problems

``--backend``: the path tracker of the homotopy solvers
(:data:`markercl.minimal.homotopy.BACKEND`); with two, each run times both on
the same problems, one after the other, and the table gets a row per backend.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import markercl.minimal.homotopy as homotopy  # noqa: E402
from markercl.minimal import SOLVERS, base_system, solve_minimal  # noqa: E402
from markercl.minimal.simulate import measure, random_scenario  # noqa: E402
from markercl.minimal.taxonomy import swap_robots  # noqa: E402

RUNS = 5
#: problems per run: cheap closed forms get many, the homotopy systems fewer
PER_RUN = {"closed form": 200, "eigenproblem": 200, "template": 100, "family": 200, "homotopy": 12}


def _problems(number: int, n: int, rng):
    comb = base_system(number).combination
    k = len(comb)
    base, other = [], []
    for _ in range(n):
        sc = random_scenario(rng, k + 1)
        base.append(measure(sc, dict(zip(range(k), comb))))
        other.append(measure(sc, dict(zip(list(range(1, k + 1))[::-1], swap_robots(comb)))))
    return base, other


def _median_ms(fn, items) -> float:
    times = []
    for x in items:
        t0 = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def measure_system(number: int, runs: int, quick: bool, seed: int = 0, backends=(None,)) -> list[dict]:
    """Per backend: the run medians of ``solve_minimal`` and of the base solver (ms)."""
    entry = SOLVERS[number]
    n = PER_RUN[entry.method] // (4 if quick else 1)
    rng = np.random.default_rng([seed, number])
    out = [{"system": number, "method": entry.method, "n": n, "api": [], "base": [], "backend": b} for b in backends]
    default = homotopy.BACKEND
    try:
        for _ in range(runs):
            b, o = _problems(number, max(n, 4), rng)
            for r in out:
                homotopy.BACKEND = default if r["backend"] is None else r["backend"]
                solve_minimal(o[0])  # a compiled tracker loads its code on its first call
                r["api"].append(_median_ms(solve_minimal, o))
                r["base"].append(_median_ms(entry.solve, b))
    finally:
        homotopy.BACKEND = default
    return out


def run(quick: bool) -> list[tuple[str, float, str]]:
    rows = []
    for number in sorted(SOLVERS):
        (r,) = measure_system(number, 2 if quick else RUNS, quick)
        for key, what in (("api", "solve_minimal, swapped + reordered form"), ("base", "base solver, base form")):
            v = r[key]
            rows.append(
                (
                    f"minimal_system{number}_{key}_ms",
                    float(np.median(v)),
                    f"median of {len(v)} run medians [{min(v):.3g}, {max(v):.3g}], {r['n']}/run, {what}",
                )
            )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=RUNS)
    ap.add_argument("--systems", type=int, nargs="+", default=sorted(SOLVERS))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--backend", nargs="+", choices=("numba", "numpy"), default=None)
    args = ap.parse_args(argv)
    backends = tuple(args.backend) if args.backend else (None,)
    print(
        f"homotopy tracker: {' / '.join(b or homotopy.BACKEND for b in backends)}; "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}\n"
    )
    print(
        "| System | method | tracker | problems per run | solve_minimal (ms): median of run medians "
        "[lowest, highest] | base solver (ms) |"
    )
    print("|---:|---|---|---:|---|---|")
    for number in args.systems:
        for r in measure_system(number, args.runs, args.quick, backends=backends):
            a, b = r["api"], r["base"]
            tracker = (r["backend"] or homotopy.BACKEND) if r["method"] == "homotopy" or number >= 8 else "-"
            print(
                f"| {number} | {r['method']} | {tracker} | {r['n']} | "
                f"{np.median(a):.3g} [{min(a):.3g}, {max(a):.3g}] | "
                f"{np.median(b):.3g} [{min(b):.3g}, {max(b):.3g}] |",
                flush=True,
            )
    print(
        f"\n(command: python scripts/bench_minimal.py --runs {args.runs}; {args.runs} runs per system; "
        f"load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
