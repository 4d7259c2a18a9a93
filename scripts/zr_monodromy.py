#!/usr/bin/env python
"""Start solutions of the Zhou-Roumeliotis systems by monodromy, and their number of solutions.

For each chosen base system: a random complex quaternion chart and patch
(``markercl.minimal.formulation``), a random
complex instance built with one known solution (``Formulation.random_instance``),
then monodromy loops (``markercl.minimal.homotopy.monodromy``) until
``--stop-after`` consecutive loops find no new solution. The number found is
the number of complex solutions of a generic instance (of the component of
genuine poses). Every solution is checked: residual of the polynomial
system, distinct from the others, Jacobian well conditioned.

Writes ``markercl/minimal/data/zr_start.npz`` (the start systems the homotopy
solvers ship with) for the systems in ``--ship``; prints a table of counts.
Seeded: the same command writes the same file.

Usage::

    python scripts/zr_monodromy.py                      # Systems 8-14, writes the package data
    python scripts/zr_monodromy.py --systems 1 2 5 6 7 8 9 10 11 12 13 14 --no-write   # counts only

Requirements: numpy (the package's own tracker); nothing else.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from markercl.minimal.formulation import formulation  # noqa: E402
from markercl.minimal.homotopy import TrackOptions, _Homotopy, _solve, monodromy  # noqa: E402
from markercl.minimal.taxonomy import base_system  # noqa: E402

SHIPPED = (8, 9, 10, 11, 12, 13, 14)
OUT = ROOT / "markercl" / "minimal" / "data" / "zr_start.npz"


def check(f, P, X):
    """Residual, smallest pairwise distance and worst Jacobian condition of solutions X at P."""
    S = f.system
    H = _Homotopy(S, S.coefficients(P[None]), 1.0)
    F, J, _ = H.evaluate(X, np.zeros(len(X)))
    res = float(np.abs(F).max())
    D = np.linalg.norm(X[:, None, :] - X[None, :, :], axis=2) + np.eye(len(X)) * 1e300
    cond = float(np.max(np.linalg.cond(J)))
    # Newton step size at the solutions (should be at rounding level)
    step = float(np.abs(_solve(J, F)).max())
    return res, float(D.min()), cond, step


def run(number: int, seed: int, stop_after: int):
    rng = np.random.default_rng([seed, number])
    chart = (rng.standard_normal(4) + 1j * rng.standard_normal(4)) / np.sqrt(2)
    patch = (rng.standard_normal(4) + 1j * rng.standard_normal(4)) / np.sqrt(2)
    comb = base_system(number).combination
    k = formulation(comb, chart).n_y
    f = formulation(comb, chart, patch[: k + 1] if k else None)
    P0, x0 = f.random_instance(rng)
    t0 = time.perf_counter()
    out = monodromy(f.system, P0, x0, rng, stop_after=stop_after, options=TrackOptions(predictor_tol=1e-4))
    dt = time.perf_counter() - t0
    res, dmin, cond, step = check(f, P0, out.X)
    return f, P0, out, {"residual": res, "min_distance": dmin, "max_cond": cond, "newton_step": step, "seconds": dt}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--systems", type=int, nargs="+", default=list(SHIPPED))
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--stop-after", type=int, default=50, help="loops without a new solution before stopping")
    ap.add_argument("--no-write", action="store_true", help="do not write the package data")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if not args.no_write and not set(SHIPPED) <= set(args.systems):
        ap.error(f"writing the package data needs all of Systems {SHIPPED}; add --no-write for a partial run")
    arrays: dict = {}
    meta: dict = {"seed": args.seed, "stop_after": args.stop_after, "systems": {}}
    print("| System | Table I | unknowns | monomials | solutions | loops | history (solutions after each loop) |")
    print("|---:|---|---:|---:|---:|---:|---|")
    for number in args.systems:
        f, P0, out, info = run(number, args.seed, args.stop_after)
        hist = out.history
        first_full = hist.index(len(out.X))
        print(
            f"| {number} | `{f.notation}` | {f.system.n} | {f.system.M} | {len(out.X)} | {out.loops} | "
            f"{hist[: first_full + 1]} then {out.loops - first_full} loops without a new one |",
            flush=True,
        )
        print(
            f"    residual {info['residual']:.1e}, closest pair {info['min_distance']:.2e}, "
            f"max cond(J) {info['max_cond']:.1e}, Newton step {info['newton_step']:.1e}, {info['seconds']:.0f} s",
            file=sys.stderr,
            flush=True,
        )
        meta["systems"][str(number)] = {"solutions": len(out.X), "loops": out.loops, "history": hist, **info}
        if number in SHIPPED:
            arrays[f"s{number}_chart"] = f.chart
            if f.patch is not None:
                arrays[f"s{number}_patch"] = f.patch
            arrays[f"s{number}_P0"] = P0
            arrays[f"s{number}_X0"] = out.X
    if not args.no_write and arrays:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        arrays["meta"] = np.array(json.dumps(meta))
        np.savez_compressed(args.out, **arrays)
        print(f"\nwrote {args.out} ({args.out.stat().st_size} bytes)")
    print(
        f"\n(command: python scripts/zr_monodromy.py --systems {' '.join(map(str, args.systems))} --seed {args.seed})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
