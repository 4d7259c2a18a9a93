"""What the profiling scripts share (``profile_detect.py``, ``profile_choose.py``): a part's median time
in a hot loop, and the table of parts over repeated runs."""

from __future__ import annotations

import statistics
import time


def median_us(f, reps: int) -> float:
    """The median time of ``reps`` calls of ``f`` in a row, microseconds."""
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(ts)


def report(
    command: str,
    runs: list[dict[str, float]],
    load_before: float,
    load_after: float,
    head: tuple[str, str] = ("part", "median µs"),
    digits: int = 1,
) -> None:
    """Print the command, the load, and each part's median over ``runs`` with the lowest and highest run
    (``head``: the first two column titles; ``digits``: decimals, 1 for µs, 3 for ms and ratios)."""
    print(f"command: {command}")
    print(f"load average {load_before:.2f} before, {load_after:.2f} after")
    print(f"| {head[0]} | {head[1]} | lowest-highest run |")
    print("|---|---|---|")
    for key in runs[0]:
        v = sorted(r[key] for r in runs)
        print(f"| {key} | {statistics.median(v):.{digits}f} | {v[0]:.{digits}f}-{v[-1]:.{digits}f} |")
