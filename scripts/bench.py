#!/usr/bin/env python
"""markercl benchmarks: prints a table, and as its last line one JSON object.

Each part lives in ``scripts/bench_<part>.py`` and defines
``run(quick: bool) -> list[tuple[str, float, str]]`` returning
``(metric_name, value, unit_or_note)`` rows; this script runs the parts
present, in one process, one after the other, so that ratios between metrics
(e.g. detection against one threshold pass) are measured in the same run.

Usage::

    python scripts/bench.py            # all parts
    python scripts/bench.py solver     # some parts
    python scripts/bench.py --quick    # fewer repetitions (smoke test)

All figures are medians over repetitions; the machine is shared and noisy,
so compare ratios within one run rather than absolute numbers across runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", help=f"parts to run (default all: {', '.join(parts())})")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, for a smoke test")
    args = ap.parse_args(argv)
    chosen = args.parts or parts()
    unknown = sorted(set(chosen) - set(parts()))
    if unknown:
        ap.error(f"unknown parts {unknown}; available: {parts()}")
    results: dict[str, float] = {}
    print(f"{'metric':<34} {'value':>14}  note")
    print("-" * 72)
    t0 = time.perf_counter()
    for part in chosen:
        for name, value, note in load(part).run(quick=args.quick):
            results[name] = value
            print(f"{name:<34} {value:>14.6g}  {note}", flush=True)
    results["_machine"] = f"{platform.machine()} {os.cpu_count()} cpus, python {platform.python_version()}"
    results["_seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
