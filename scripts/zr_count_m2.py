#!/usr/bin/env python
"""Second count of the complex solutions of every base system: a Groebner basis in Macaulay2.

Independent of the numerical homotopy (``scripts/zr_monodromy.py``): for each
base system, the measurement equations of ``markercl.minimal.formulation``
(the same polynomials: quaternion ``q`` with ``C = Q(q) / q^T q``, every
equation multiplied by ``q^T q``, distances squared, bearings as two normal
vectors) are written with random parameters over the finite field
``ZZ/32003``, in the chart ``a^T q = 1`` for a random ``a``; the ideal is
saturated by ``q^T q`` (removing the spurious solutions with ``q^T q = 0``) and
Macaulay2 prints its dimension and degree. Dimension 0 and degree N: N
solutions for generic data (with probability close to 1 over the random
parameters; each system is run with two seeds). For Systems 3 and 4,
generic (inconsistent) data has no solution at all: the ideal is the unit
ideal (dimension -1).

Requirements: Macaulay2 (``apt-get install macaulay2``; GPL, a development
tool only, never imported by markercl). Usage::

    python scripts/zr_count_m2.py              # all 14 systems, prints a Markdown table
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from markercl.minimal.taxonomy import base_system  # noqa: E402

HEADER = """kk = ZZ/32003
setRandomSeed {seed}
rv = () -> random(kk)
vec = () -> matrix{{{{rv()}},{{rv()}},{{rv()}}}}
dt = (u, v) -> (transpose(u) * v)_(0, 0)
"""


def m2_program(number: int, seed: int) -> str:
    comb = base_system(number).combination
    k0 = set(comb[0])
    first = "p" if {"d", "b1"} <= k0 else ("lambda" if "b1" in k0 else "free")
    extra = {"p": "", "lambda": ",l", "free": ",px,py,pz"}[first]
    lines = [HEADER.format(seed=seed)]
    lines.append(f"R = kk[w,x,y,z{extra}]")
    lines.append(
        "Q = matrix {{w^2+x^2-y^2-z^2, 2*(x*y-w*z), 2*(x*z+w*y)}, {2*(x*y+w*z), w^2-x^2+y^2-z^2, 2*(y*z-w*x)}, "
        "{2*(x*z-w*y), 2*(y*z+w*x), w^2-x^2-y^2+z^2}}"
    )
    lines.append("nq = w^2+x^2+y^2+z^2")
    lines.append("a = {rv(),rv(),rv(),rv()}")
    lines.append("eqs = {a#0*w+a#1*x+a#2*y+a#3*z-1}")
    if first == "lambda":
        lines.append("u0 = vec(); p = l * u0")
    elif first == "p":
        lines.append("p = vec()")
    else:
        lines.append("p = matrix{{px},{py},{pz}}; dd0 = rv(); eqs = append(eqs, dt(p, p) - dd0)")
    if "b2" in k0:  # the mutual bearing: (b1 or p)^T C f = 0 for two f normal to b2
        lhs = "u0" if first == "lambda" else "p"
        lines.append(f"for j from 1 to 2 do (f = vec(); eqs = append(eqs, (transpose({lhs}) * Q * f)_(0, 0)))")
    for k in range(1, len(comb)):
        lines.append("s = vec(); q = vec(); ps = p - s; Cq = Q * q")
        if "d" in comb[k]:
            if first == "free":
                lines.append("eqs = append(eqs, (dd0 - 2*dt(p, s) + dt(s, s) + dt(q, q) - rv())*nq + 2*dt(ps, Cq))")
            else:
                lines.append("eqs = append(eqs, (dt(ps, ps) + dt(q, q) - rv())*nq + 2*dt(ps, Cq))")
        if "b1" in comb[k]:
            lines.append("for j from 1 to 2 do (e = vec(); eqs = append(eqs, dt(e, ps)*nq + dt(e, Cq)))")
        if "b2" in comb[k]:
            lines.append(
                "for j from 1 to 2 do (f = vec(); eqs = append(eqs, (transpose(ps) * Q * f)_(0, 0) + dt(f, q)*nq))"
            )
    lines.append("J = saturate(ideal eqs, nq)")
    lines.append('print("RESULT " | toString(dim J) | " " | toString(degree J))')
    return "\n".join(lines) + "\n"


def count(number: int, seed: int, m2: str) -> tuple[int, int]:
    with tempfile.NamedTemporaryFile("w", suffix=".m2", delete=False) as fh:
        fh.write(m2_program(number, seed))
        path = fh.name
    out = subprocess.run([m2, "--script", path], capture_output=True, text=True, timeout=3600)
    Path(path).unlink()
    m = re.search(r"RESULT (-?\d+) (\d+)", out.stdout + out.stderr)
    if not m:
        raise RuntimeError(f"System {number}: Macaulay2 said:\n{out.stdout}\n{out.stderr}")
    return int(m.group(1)), int(m.group(2))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--systems", type=int, nargs="+", default=list(range(1, 15)))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--print-program", type=int, help="print the Macaulay2 program of one system and stop")
    args = ap.parse_args(argv)
    if args.print_program:
        print(m2_program(args.print_program, args.seeds[0]))
        return 0
    m2 = shutil.which("M2")
    if m2 is None:
        print("Macaulay2 (M2) not found: apt-get install macaulay2", file=sys.stderr)
        return 2
    print("| System | Table I | dimension, degree (one per seed) | complex solutions |")
    print("|---:|---|---|---:|")
    for n in args.systems:
        res = [count(n, s, m2) for s in args.seeds]
        dims = {d for d, _ in res}
        if dims == {0}:
            degs = {g for _, g in res}
            verdict = str(degs.pop()) if len(degs) == 1 else f"seeds disagree {sorted(degs)}"
        elif dims == {-1}:
            verdict = "none for generic data"
        else:
            verdict = f"dimension {sorted(dims)}"
        print(
            f"| {n} | `{base_system(n).notation}` | {', '.join(f'({d}, {g})' for d, g in res)} | {verdict} |",
            flush=True,
        )
    print(f"\n(command: python scripts/zr_count_m2.py --seeds {' '.join(map(str, args.seeds))})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
