#!/usr/bin/env python
"""Where a System 14 solve spends its time: the numpy tracker and the compiled one (issue 18).

On the problems of ``scripts/bench_minimal.py`` (random noise-free System 14
problems, robots swapped and steps reversed, solved through ``solve_minimal``):

* per solve: steps per path (mean, slowest), the numpy tracker's lock-step
  iterations and evaluations of ``H``, ``H_x``, ``H_t`` (40 x 7 each), and a
  cProfile split of the numpy tracker's time (evaluation, linear solves, the
  tracker's own array bookkeeping, the rest);
* the compiled tracker's kernels, each timed over 20000 calls: the
  coefficients at one ``t``, one evaluation, one 7 x 7 solve;
* numba's first call: compilation into an empty cache, then loading the
  cache in a new process.

Usage::

    python scripts/zr_profile14.py            # 12 problems
    python scripts/zr_profile14.py --problems 24 --no-compile
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_minimal import _problems  # noqa: E402

import markercl.minimal.homotopy as hm  # noqa: E402
from markercl.minimal import solve_minimal  # noqa: E402


def _count(problems) -> list[dict]:
    """Steps, iterations and evaluations per solve with the numpy tracker."""
    rows = []
    evaluate, track = hm._Homotopy.evaluate, hm._track_numpy
    calls = {"eval": 0, "rows": 0}
    tracks: list = []

    def counting_evaluate(self, x, t):
        calls["eval"] += 1
        calls["rows"] += len(x)
        return evaluate(self, x, t)

    def recording_track(H, x0, o):
        r = track(H, x0, o)
        tracks.append(r)
        return r

    hm._Homotopy.evaluate, hm._track_numpy = counting_evaluate, recording_track
    try:
        for p in problems:
            calls["eval"] = calls["rows"] = 0
            tracks.clear()
            solve_minimal(p)
            first = tracks[0]
            rows.append(
                {
                    "evaluations": calls["eval"],
                    "rows_per_step": calls["rows"] / sum(r.steps.sum() for r in tracks),
                    "iterations": sum(r.iterations for r in tracks),
                    "tracks": len(tracks),
                    "mean_steps": float(first.steps.mean()),
                    "max_steps": int(first.steps.max()),
                    "path_steps": int(sum(r.steps.sum() for r in tracks)),
                }
            )
    finally:
        hm._Homotopy.evaluate, hm._track_numpy = evaluate, track
    return rows


def _split(problems) -> dict:
    """cProfile of the numpy tracker: seconds per solve in each part."""
    pr = cProfile.Profile()
    pr.enable()
    for p in problems:
        solve_minimal(p)
    pr.disable()
    st = pstats.Stats(pr).stats  # {(file, line, name): (cc, nc, tottime, cumtime, callers)}
    total = sum(v[2] for v in st.values())

    def cum(name, file_part):
        return sum(v[3] for k, v in st.items() if k[2] == name and file_part in k[0])

    def own(name, file_part):
        return sum(v[2] for k, v in st.items() if k[2] == name and file_part in k[0])

    ev = cum("evaluate", "homotopy.py")
    solves = cum("_solve", "homotopy.py")
    tracker = cum("_track_numpy", "homotopy.py") - ev - solves
    n = len(problems)
    return {
        "total": total / n,
        "evaluation": ev / n,
        "monomials": cum("monomials", "polysys.py") / n,
        "solves": solves / n,
        "bookkeeping": tracker / n,
        "rest": (total - cum("_track_numpy", "homotopy.py")) / n,
        "evaluate_calls": sum(v[1] for k, v in st.items() if k[2] == "evaluate" and "homotopy.py" in k[0]) / n,
        "own_eval": own("evaluate", "homotopy.py") / n,
    }


def _kernels() -> dict:
    """Microseconds per call of the compiled kernels on System 14's homotopy."""
    from numba import njit

    from markercl.minimal import _track_numba as tn
    from markercl.minimal.homotopy_solvers import GAMMAS, start_system

    f, P0, X0 = start_system(14)
    rng = np.random.default_rng(0)
    P1 = P0 + 0.3 * (rng.standard_normal(P0.shape) + 1j * rng.standard_normal(P0.shape))
    H = hm._Homotopy(f.system, f.system.line_coefficients(P0, P1), GAMMAS[0])
    parent, var, fc, fpos, jsrc, jscale, jpos, kJ = H.sparse()
    n, M = f.system.n, f.system.M
    cF = [np.zeros(n * M) for _ in range(4)]
    cJ = [np.zeros(n * n * kJ) for _ in range(2)]
    mr, mi = np.empty(M), np.empty(M)
    F, Fs, J, A = (np.empty(n, complex), np.empty(n, complex), np.empty((n, n), complex), np.empty((n, n), complex))
    o1, o2 = np.empty(n, complex), np.empty(n, complex)
    x = np.ascontiguousarray(X0[0], dtype=complex)

    @njit
    def coefficients(k, g, fc, fpos, jsrc, jscale, jpos, a, b, c, d, e, h):
        acc = 0j
        for i in range(k):
            acc += tn._coefficients(0.3 + 1e-9 * i, g, fc, fpos, jsrc, jscale, jpos, a, b, c, d, e, h)
        return acc

    @njit
    def evaluate(k, x, parent, var, a, b, c, d, e, h, mr, mi, F, Fs, J):
        for _ in range(k):
            x[0] += 1e-12
            tn._evaluate(x, True, parent, var, a, b, c, d, e, h, mr, mi, F, Fs, J)

    @njit
    def solve(k, J, A, b1, b2, o1, o2):
        for _ in range(k):
            tn._solve2(J, b1, b2, True, A, o1, o2)

    args_c = (H.gamma, fc, fpos, jsrc, jscale, jpos, *cF, *cJ)
    args_e = (x, parent, var, *cF, *cJ, mr, mi, F, Fs, J)
    out = {}
    for name, fn, args in (
        ("coefficients", coefficients, args_c),
        ("evaluation", evaluate, args_e),
        ("solve", solve, (J, A, F, Fs, o1, o2)),
    ):
        fn(10, *args)
        K = 20000
        t0 = time.perf_counter()
        fn(K, *args)
        out[name] = 1e6 * (time.perf_counter() - t0) / K
    return out


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import markercl.minimal.homotopy as hm
from markercl.minimal.homotopy_solvers import GAMMAS, start_system
import numpy as np
t1 = time.perf_counter()
f, P0, X0 = start_system(14)
t2 = time.perf_counter()
hm.solve_parameter_homotopy(f.system, P0, X0, P0 * 1.01, GAMMAS[0], backend="numba")
t3 = time.perf_counter()
hm.solve_parameter_homotopy(f.system, P0, X0, P0 * 1.02, GAMMAS[0], backend="numba")
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, t4 - t3)
"""


def _first_calls() -> list[tuple[float, float, float]]:
    """(import s, first call s, second call s): into an empty numba cache, then from it."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            r = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL], cwd=ROOT, env=env, capture_output=True, text=True, check=True
            )
            out.append(tuple(float(v) for v in r.stdout.split()))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-compile", action="store_true", help="skip the first-call (compile) measurement")
    args = ap.parse_args(argv)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    _, problems = _problems(14, args.problems, np.random.default_rng([args.seed, 14]))
    default = hm.BACKEND
    hm.BACKEND = "numpy"
    try:
        solve_minimal(problems[0])
        rows = _count(problems)
        split = _split(problems)
    finally:
        hm.BACKEND = default
    med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    rng_ = {k: (min(r[k] for r in rows), max(r[k] for r in rows)) for k in rows[0]}
    print(f"\nper solve, median [min, max] over {len(rows)} problems:")
    for k, label in (
        ("mean_steps", "steps per path, mean (first route)"),
        ("max_steps", "steps of the slowest path (= numpy lock-step iterations)"),
        ("path_steps", "path steps in all (all tracks)"),
        ("tracks", "track calls (1 + retries)"),
        ("evaluations", "numpy tracker: evaluations of H, H_x, H_t"),
        ("rows_per_step", "numpy tracker: path evaluations per path step (the batch evaluates converged rows too)"),
    ):
        print(f"  {label}: {med[k]:.4g} [{rng_[k][0]:.4g}, {rng_[k][1]:.4g}]")
    t = split["total"]
    print(f"\nnumpy tracker, cProfile (inflates the Python-level calls): {1e3 * t:.1f} ms per solve")
    for k in ("evaluation", "monomials", "solves", "bookkeeping", "rest"):
        print(f"  {k}: {1e3 * split[k]:.1f} ms ({100 * split[k] / t:.0f} %)")
    print(f"  per evaluation call: {1e3 * split['evaluation'] / split['evaluate_calls']:.3f} ms")
    if hm._numba_track is not None:
        k = _kernels()
        print("\ncompiled kernels (us per call): " + ", ".join(f"{a} {b:.2f}" for a, b in k.items()))
        e = med["rows_per_step"]
        per_step = 2 * k["coefficients"] + e * (k["evaluation"] + k["solve"])
        print(
            f"  a step (2 coefficient updates, at most {e:.1f} evaluations and solves): ~{per_step:.0f} us; "
            f"x {med['path_steps']:.0f} path steps = ~{per_step * med['path_steps'] / 1e3:.0f} ms"
        )
        if not args.no_compile:
            for what, (imp, first, second) in zip(("empty cache", "cache filled"), _first_calls()):
                print(f"  new process, {what}: import {imp:.2f} s, first track {first:.2f} s, second {second:.3f} s")
    print(f"\nload average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
