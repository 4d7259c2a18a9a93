#!/usr/bin/env python
"""markercl benchmarks: prints a table, and as its last line one JSON object.

Each part lives in ``scripts/bench_<part>.py`` and defines
``run(quick: bool) -> list[tuple[str, float, str]]`` returning
``(metric_name, value, unit_or_note)`` rows; this script runs the parts
present, in one process, ``--runs`` times (default 5), the parts interleaved
round by round (part 1, part 2, ..., part 1, part 2, ...), so that the
machine's drift spreads over all of them. Ratios between metrics (e.g.
detection against one threshold pass) are taken inside a part's run, from
calls timed alternately.

Each metric is reported as the **median over the runs** with its **spread**
(the lowest and highest run, and the interquartile range), never the best
run; each run's own value is already a median over that run's repetitions.
The load average (``os.getloadavg``) before and after is printed beside
them: the machine is shared, so compare ratios within one run rather than
absolute numbers across runs.

Usage::

    python scripts/bench.py                 # all parts, 5 runs
    python scripts/bench.py solver detect   # some parts
    python scripts/bench.py --runs 7        # more runs
    python scripts/bench.py --quick         # fewer repetitions per run (smoke test; --runs 1 for one)
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def parts() -> list[str]:
    return sorted(p.stem[len("bench_") :] for p in HERE.glob("bench_*.py"))


def load(part: str):
    spec = importlib.util.spec_from_file_location(f"bench_{part}", HERE / f"bench_{part}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _spread(values: list[float]) -> dict:
    """Median, lowest, highest and quartiles of one metric's values over the runs."""
    v = sorted(values)
    return {
        "median": statistics.median(v),
        "min": v[0],
        "max": v[-1],
        "q1": _quantile(v, 0.25),
        "q3": _quantile(v, 0.75),
        "runs": values,
    }


def _quantile(v: list[float], p: float) -> float:
    """The ``p`` quantile of the sorted ``v`` (linear interpolation, numpy's default)."""
    x = p * (len(v) - 1)
    i = int(x)
    return v[i] if i + 1 >= len(v) else v[i] + (x - i) * (v[i + 1] - v[i])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", help=f"parts to run (default all: {', '.join(parts())})")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, for a smoke test")
    ap.add_argument("--runs", type=int, default=5, help="repeated runs of every part, interleaved (default 5)")
    args = ap.parse_args(argv)
    chosen = args.parts or parts()
    unknown = sorted(set(chosen) - set(parts()))
    if unknown:
        ap.error(f"unknown parts {unknown}; available: {parts()}")
    if args.runs < 1:
        ap.error("--runs must be at least 1")
    mods = {part: load(part) for part in chosen}
    values: dict[str, list[float]] = {}
    notes: dict[str, str] = {}
    load0 = _load()
    t0 = time.perf_counter()
    for k in range(args.runs):
        for part in chosen:
            for name, value, note in mods[part].run(quick=args.quick):
                values.setdefault(name, []).append(float(value))
                notes[name] = note
        print(f"run {k + 1}/{args.runs} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    load1 = _load()
    print(f"{args.runs} runs, load average {load0} before, {load1} after ({os.cpu_count()} cpus)")
    print(f"{'metric':<34} {'median':>12} {'min-max over runs':>24}  note")
    print("-" * 96)
    results: dict = {}
    for name, vals in values.items():
        sp = _spread(vals)
        results[name] = sp
        rng = f"{sp['min']:.4g}-{sp['max']:.4g}"
        print(f"{name:<34} {sp['median']:>12.6g} {rng:>24}  {notes[name]}", flush=True)
    results["_machine"] = f"{platform.machine()} {os.cpu_count()} cpus, python {platform.python_version()}"
    results["_load"] = {"before": load0, "after": load1}
    results["_runs"] = args.runs
    results["_seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(results))
    return 0


def _load() -> str:
    """The 1, 5 and 15 minute load averages ("n/a" where the system has none, e.g. Windows)."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except (AttributeError, OSError):
        return "n/a"


if __name__ == "__main__":
    raise SystemExit(main())
