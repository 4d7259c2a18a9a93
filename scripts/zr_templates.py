#!/usr/bin/env python
"""Generate the elimination templates of Systems 11-13 (action-matrix solvers), written to package data.

For each system, the measurement equations of ``markercl.minimal.formulation``
in the real quaternion chart ``w = 1`` (unknowns ``z = (x, y, z)`` of ``q = (1,
x, y, z)``, plus ``lambda`` or ``p``) are taken over the finite field
``Z/32003`` with random parameters (exact arithmetic), and:

1. Macaulay2 computes a Groebner basis (GRevLex) and the standard monomials
   ``B`` of the quotient ring: ``|B|`` is the number of solutions of the
   system as written (for Systems 11, 12 it includes spurious solutions with
   ``q^T q = 0``, which are never real);
2. for an action variable ``x_a``, the monomials ``R = x_a B \\ B`` must be
   reduced to ``B``: all multiples ``m f_i`` up to a degree are stacked into a
   Macaulay matrix with the columns ordered (others ``E``, ``R``, ``B``), and
   the degree is raised until every ``R`` column is a pivot, i.e.
   ``rank [E R] = rank E + |R|``;
3. rows (multiples) are removed greedily while that holds, then the ``E``
   columns left empty; the action variable giving the smallest template is
   kept.

The result (``markercl/minimal/data/zr_templates.npz``: per system the
multiples, the column monomials, ``|E|``, ``|R|``, ``B`` and the action
variable) is what :mod:`markercl.minimal.template` reads. Development tools:
Macaulay2 (GPL, ``apt-get install macaulay2``) and python-flint (exact ranks
over ``Z/p``), neither imported by markercl.

Usage::

    python scripts/zr_templates.py                  # Systems 11-13, writes the npz
    python scripts/zr_templates.py --systems 13 --no-write
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from itertools import combinations_with_replacement
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from markercl.minimal.template import CHART, template_formulation  # noqa: E402

PRIME = 32003
OUT = Path(__file__).resolve().parents[1] / "markercl" / "minimal" / "data" / "zr_templates.npz"


def modp_coefficients(f, rng) -> np.ndarray:
    """``(n, M)`` int: the system's coefficients at random parameters mod p (the features are products of them)."""
    s = f.system
    P = rng.integers(1, PRIME, s.n_params)
    phi = np.ones(len(s.features), dtype=np.int64)
    for k, e in enumerate(s.features):
        for i in np.flatnonzero(e):
            phi[k] = phi[k] * pow(int(P[i]), int(e[i]), PRIME) % PRIME
    T = np.round(s.T.real).astype(np.int64) % PRIME
    return np.einsum("k,kem->em", phi, T) % PRIME


def support(f) -> list[list[int]]:
    """Per equation the monomials (indices into ``f.system.exponents``) with a nonzero coefficient somewhere."""
    T = f.system.T
    return [np.flatnonzero(np.abs(T[:, e, :]).max(axis=0) > 0).tolist() for e in range(f.system.n)]


def m2_standard_basis(f, A: np.ndarray) -> list[tuple[int, ...]]:
    """The GRevLex standard monomials of the ideal of the polynomials ``A m(x)`` over Z/p (Macaulay2)."""
    names = [f"v{i}" for i in range(f.system.n)]
    E = f.system.exponents

    def mono(e):
        parts = [f"{v}^{k}" if k > 1 else v for v, k in zip(names, e) if k]
        return "*".join(parts) if parts else "1"

    polys = []
    for row in A:
        terms = [f"{int(c)}*{mono(E[k])}" for k, c in enumerate(row) if c % PRIME]
        polys.append(" + ".join(terms))
    prog = f"kk = ZZ/{PRIME}\nR = kk[{','.join(names)}, MonomialOrder => GRevLex]\n"
    prog += "I = ideal(" + ", ".join(polys) + ")\n"
    prog += 'print("DIMDEG " | toString(dim I) | " " | toString(degree I))\n'
    prog += "B = flatten entries basis(R/I)\n"
    prog += 'scan(B, b -> print("MONO " | toString(first exponents lift(b, R))))\n'
    with tempfile.NamedTemporaryFile("w", suffix=".m2", delete=False) as fh:
        fh.write(prog)
        path = fh.name
    out = subprocess.run([shutil.which("M2"), "--script", path], capture_output=True, text=True, timeout=3600)
    Path(path).unlink()
    text = out.stdout + out.stderr
    m = re.search(r"DIMDEG (-?\d+) (\d+)", text)
    if not m or m.group(1) != "0":
        raise RuntimeError(f"not zero-dimensional:\n{text[-2000:]}")
    basis = [
        tuple(int(v) for v in re.findall(r"-?\d+", line[5:])) for line in text.splitlines() if line.startswith("MONO ")
    ]
    assert len(basis) == int(m.group(2)), (len(basis), m.group(2))
    return basis


def monomials_upto(n: int, d: int) -> list[tuple[int, ...]]:
    out = []
    for deg in range(d + 1):
        for c in combinations_with_replacement(range(n), deg):
            e = [0] * n
            for i in c:
                e[i] += 1
            out.append(tuple(e))
    return out


class Expansion:
    """All multiples ``m f_i`` with ``deg(m f_i) <= d`` as rows over Z/p, columns ordered (E, R, B)."""

    def __init__(self, f, A, supp, d, B, R):
        n = f.system.n
        E = f.system.exponents
        degs = [max(int(E[k].sum()) for k in s) for s in supp]
        rows = []  # (equation, multiplier)
        for i, dg in enumerate(degs):
            for m in monomials_upto(n, d - dg):
                rows.append((i, m))
        cols: dict = {}
        entries = []
        for r, (i, m) in enumerate(rows):
            for k in supp[i]:
                e = tuple(a + b for a, b in zip(m, E[k]))
                cols.setdefault(e, len(cols))
                entries.append((r, cols[e], int(A[i, k])))
        Bset, Rset = set(B), set(R)
        missing = [b for b in list(B) + list(R) if b not in cols]
        for b in missing:
            cols[b] = len(cols)
        others = sorted((c for c in cols if c not in Bset and c not in Rset), key=lambda e: (-sum(e), e))
        order = others + list(R) + list(B)
        pos = {e: j for j, e in enumerate(order)}
        self.rows, self.order, self.nE, self.nR, self.nB = rows, order, len(others), len(R), len(B)
        self.dense = np.zeros((len(rows), len(order)), dtype=np.int64)
        inv = {j: e for e, j in cols.items()}
        for r, c, v in entries:
            self.dense[r, pos[inv[c]]] = (self.dense[r, pos[inv[c]]] + v) % PRIME


def _rank(M: np.ndarray) -> int:
    import flint

    if M.shape[0] == 0 or M.shape[1] == 0:
        return 0
    return flint.nmod_mat(M.shape[0], M.shape[1], M.ravel().tolist(), PRIME).rank()


def works(M: np.ndarray, nE: int, nR: int) -> bool:
    """Whether every R column is a pivot after the E columns: ``rank [E R] = rank E + |R|``."""
    return _rank(M[:, : nE + nR]) == _rank(M[:, :nE]) + nR


def _to_numpy(m, shape) -> np.ndarray:
    return np.array([int(x) for x in m.entries()], dtype=np.int64).reshape(shape)


def prune(M: np.ndarray, nE: int, nR: int, order) -> np.ndarray:
    """A small set of rows that still works, preferring the rows early in ``order``.

    Two facts make this one pass instead of a greedy search: (1) a row whose
    ``[E R]`` part depends on the others can go (both ranks stay); (2) among
    rows independent in ``[E R]``, the combinations free of ``E`` are the left
    null space of the ``E`` block (dimension ``|R|``), and a row outside the
    support of every null vector can go (both ranks drop by one). So: take a
    row basis of ``[E R]`` (the first independent rows of ``order``), drop the
    rows no null vector of the ``E`` block uses, repeat until none is dropped.
    """
    import flint

    rows = np.asarray(order)
    while True:
        usedE = np.flatnonzero((M[rows][:, :nE] != 0).any(axis=0))
        sub = np.concatenate([M[rows][:, usedE], M[rows][:, nE : nE + nR]], axis=1)
        rref, rank = flint.nmod_mat(sub.shape[1], sub.shape[0], sub.T.ravel().tolist(), PRIME).rref()
        Rn = _to_numpy(rref, (sub.shape[1], sub.shape[0]))
        rows = rows[[int(np.flatnonzero(Rn[i])[0]) for i in range(rank)]]
        EE = M[rows][:, usedE]
        X, nullity = flint.nmod_mat(EE.shape[1], EE.shape[0], EE.T.ravel().tolist(), PRIME).nullspace()
        used = (_to_numpy(X, (EE.shape[0], EE.shape[0]))[:, :nullity] != 0).any(axis=1)
        if used.all():
            return rows
        rows = rows[used]


def build(f, A, supp, B, a, max_degree=12, orders=4, verbose=True):
    """A pruned template for action variable ``a``: returns a dict or None."""
    n = f.system.n
    Bset = set(B)
    R = sorted({tuple(b[j] + (j == a) for j in range(n)) for b in B} - Bset, key=lambda e: (-sum(e), e))
    d0 = max(max(sum(b) for b in R), max(int(f.system.exponents[k].sum()) for s in supp for k in s))
    for d in range(d0, max_degree + 1):
        X = Expansion(f, A, supp, d, B, R)
        t0 = time.time()
        ok = works(X.dense, X.nE, X.nR)
        if verbose:
            print(f"    action x{a}: degree {d}: {X.dense.shape}, works: {ok} ({time.time() - t0:.1f} s)", flush=True)
        if ok:
            break
    else:
        return None
    M, nE, nR = X.dense, X.nE, X.nR
    # prefer the multiples of lowest degree, then try a few shuffles of that order: keep the smallest
    base = sorted(range(len(X.rows)), key=lambda r: (sum(X.rows[r][1]), r))
    best_rows = None
    shuffle = np.random.default_rng(0)
    for attempt in range(orders):
        order = base if attempt == 0 else sorted(base, key=lambda r: (sum(X.rows[r][1]), shuffle.random()))
        rows = prune(M, nE, nR, order)
        if verbose:
            print(f"    pruned (order {attempt}): {len(rows)} rows", flush=True)
        if best_rows is None or len(rows) < len(best_rows):
            best_rows = rows
    keep = np.zeros(len(X.rows), dtype=bool)
    keep[best_rows] = True
    sub = M[keep]
    usedE = np.flatnonzero(np.any(sub[:, :nE] != 0, axis=0))
    cols = [X.order[j] for j in usedE] + X.order[nE:]
    rows = [X.rows[r] for r in np.flatnonzero(keep)]
    rank_E = _rank(sub[:, usedE])
    return {
        "rank_E": rank_E,
        "rows": rows,
        "cols": cols,
        "nE": len(usedE),
        "nR": nR,
        "B": list(B),
        "R": R,
        "action": a,
        "shape": (len(rows), len(cols)),
    }


def _pivots(M: np.ndarray) -> list[int]:
    """Pivot columns of the reduced row echelon form of ``M`` over Z/p."""
    import flint

    R, rank = flint.nmod_mat(M.shape[0], M.shape[1], M.ravel().tolist(), PRIME).rref()
    E = np.array([int(x) for x in R.entries()], dtype=np.int64).reshape(M.shape)
    return [int(np.flatnonzero(E[i])[0]) for i in range(rank)]


def square(f, A, rows, cols, nE, nR) -> tuple[list, int]:
    """Drop the E columns that are not pivots (for generic data): the rows then are ``rank E + |R|`` and the
    block ``[E R]`` is square and invertible, so that one LU solve eliminates E (the dropped columns lie in the
    span of the kept ones and cannot change which combinations are free of E)."""
    E = f.system.exponents
    supp = support(f)
    pos = {tuple(e): j for j, e in enumerate(cols)}
    M = np.zeros((len(rows), len(cols)), dtype=np.int64)
    for r, (i, m) in enumerate(rows):
        for k in supp[i]:
            M[r, pos[tuple(a + b for a, b in zip(m, E[k]))]] = A[i, k] % PRIME
    piv = _pivots(M[:, :nE])
    assert len(rows) == len(piv) + nR, (len(rows), len(piv), nR)
    assert works(np.concatenate([M[:, piv], M[:, nE:]], axis=1), len(piv), nR)
    return [cols[j] for j in piv] + list(cols[nE:]), len(piv)


def generate(number: int, seed: int, actions=None, orders=4, verbose=True) -> dict:
    f = template_formulation(number)
    rng = np.random.default_rng([seed, number])
    A = modp_coefficients(f, rng)
    supp = support(f)
    B = m2_standard_basis(f, A)
    if verbose:
        print(f"System {number}: {len(B)} standard monomials, unknowns {f.system.unknowns}", flush=True)
    best = None
    n = f.system.n
    for a in sorted({0, n - 1}) if actions is None else actions:
        t = build(f, A, supp, B, a, orders=orders, verbose=verbose)
        if t is None:
            continue
        if verbose:
            print(f"  action x{a}: template {t['shape']} (E {t['nE']}, R {t['nR']}, B {len(B)})", flush=True)
        if best is None or t["shape"][0] * t["shape"][1] < best["shape"][0] * best["shape"][1]:
            best = t
    best["cols"], best["nE"] = square(f, A, best["rows"], best["cols"], best["nE"], best["nR"])
    best["rank_E"] = best["nE"]
    best["shape"] = (len(best["rows"]), len(best["cols"]))
    # the same template must work for another random instance
    A2 = modp_coefficients(f, np.random.default_rng([seed + 1, number]))
    assert set(m2_standard_basis(f, A2)) == set(B), "standard basis differs between instances"
    return best


def to_arrays(number: int, t: dict) -> dict:
    return {
        f"s{number}_row_eq": np.array([i for i, _ in t["rows"]], dtype=np.int64),
        f"s{number}_row_mult": np.array([m for _, m in t["rows"]], dtype=np.int64),
        f"s{number}_cols": np.array(t["cols"], dtype=np.int64),
        f"s{number}_nE": np.array(t["nE"]),
        f"s{number}_nR": np.array(t["nR"]),
        f"s{number}_rank_E": np.array(t["rank_E"]),
        f"s{number}_action": np.array(t["action"]),
        f"s{number}_chart": np.asarray(CHART, dtype=float),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--systems", type=int, nargs="+", default=[11, 12, 13])
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--actions", type=int, nargs="+", help="action variables to try (default: the first and last)")
    ap.add_argument("--orders", type=int, default=4, help="row orders tried when pruning (the first is by degree)")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument(
        "--square-only", action="store_true", help="only drop the non-pivot E columns of the templates already written"
    )
    args = ap.parse_args(argv)
    if shutil.which("M2") is None:
        print("Macaulay2 (M2) not found: apt-get install macaulay2", file=sys.stderr)
        return 2
    arrays = {}
    if OUT.exists():
        with np.load(OUT) as z:
            arrays = {k: z[k] for k in z.files}
    if args.square_only:
        for number in args.systems:
            k = f"s{number}_"
            if k + "cols" not in arrays:
                continue
            f = template_formulation(number)
            A = modp_coefficients(f, np.random.default_rng([args.seed, number]))
            rows = list(zip(arrays[k + "row_eq"].tolist(), map(tuple, arrays[k + "row_mult"].tolist())))
            cols = [tuple(c) for c in arrays[k + "cols"].tolist()]
            cols, nE = square(f, A, rows, cols, int(arrays[k + "nE"]), int(arrays[k + "nR"]))
            arrays[k + "cols"] = np.array(cols, dtype=np.int64)
            arrays[k + "nE"] = arrays[k + "rank_E"] = np.array(nE)
            print(f"System {number}: {len(rows)} x {len(cols)}")
        np.savez_compressed(OUT, **arrays)
        return 0
    for number in args.systems:
        t0 = time.time()
        t = generate(number, args.seed, args.actions, args.orders)
        print(f"System {number}: template {t['shape']}, |B| = {len(t['B'])}, ({time.time() - t0:.0f} s)", flush=True)
        arrays = {k: v for k, v in arrays.items() if not k.startswith(f"s{number}_")}
        arrays.update(to_arrays(number, t))
    if not args.no_write:
        np.savez_compressed(OUT, **arrays)
        print(f"wrote {OUT} ({OUT.stat().st_size / 1e3:.1f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
