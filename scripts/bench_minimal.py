"""Benchmark part ``minimal``: median time of the Zhou-Roumeliotis closed forms (run by scripts/bench.py).

Per registered system: the median wall time of one solve on random
noise-free problems of the Section VI simulation (base form), and of
``solve_minimal`` on the same problems with the robots swapped and the steps
reordered (reduction + solve + mapping back). One run, medians; compare
ratios within a run.
"""

from __future__ import annotations

import time

import numpy as np

from markercl.minimal import SOLVERS, base_system, solve_minimal
from markercl.minimal.simulate import measure, random_scenario


def _median_us(fn, items, repeat):
    times = []
    for _ in range(repeat):
        for x in items:
            t0 = time.perf_counter()
            fn(x)
            times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def run(quick: bool) -> list[tuple[str, float, str]]:
    rng = np.random.default_rng(0)
    n = 200 if quick else 2000
    rows = []
    for number, entry in sorted(SOLVERS.items()):
        comb = base_system(number).combination
        k = len(comb)
        base, other = [], []
        for _ in range(n):
            sc = random_scenario(rng, k + 1)
            base.append(measure(sc, dict(zip(range(k), comb))))
            # swap the robots' roles and put the mutual-bearing step last: a non-base form
            swapped = [frozenset({"b1": "b2", "b2": "b1"}.get(x, x) for x in s) for s in comb]
            other.append(measure(sc, dict(zip(list(range(1, k + 1))[::-1], swapped))))
        rows.append(
            (
                f"minimal_system{number}_us",
                _median_us(entry.solve, base, 1),
                f"median per solve, System {number} {entry.notation}, {n} problems",
            )
        )
        rows.append(
            (
                f"minimal_system{number}_reduced_us",
                _median_us(solve_minimal, other, 1),
                "median, solve_minimal on a swapped + reordered form",
            )
        )
    return rows
