"""Polynomial systems with parameters: a small builder and a compiled, vectorised evaluator.

The homotopy solvers (:mod:`markercl.minimal.homotopy`) need, for a square
polynomial system ``F(x; P) = 0`` (``n`` unknowns ``x``, parameters ``P``),
the values ``F`` and the Jacobian ``dF/dx`` at many points at once. A system is
written once with :class:`Poly` (plain sparse polynomials in the unknowns *and*
the parameters, real or complex coefficients), then compiled into a
:class:`CompiledSystem`:

* the coefficient matrix is ``A(P) = sum_k phi_k(P) T_k``: ``phi`` are the
  monomials in the parameters ("features") that occur, ``T`` a fixed
  tensor ``(K, n_eq, M)``;
* ``F(x) = A m(x)`` with ``m(x)`` the ``M`` monomials in the unknowns: those
  of ``F``, their first-order divisors (``dm/dx`` is then a scaled gather of
  ``m`` itself) and whatever parents the others need, so that ``m`` is
  computed degree by degree with one product per monomial.

Pure numpy, no symbolic package: the builder runs once per system when the
solver module is imported (a few milliseconds).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Poly", "PolyBuilder", "CompiledSystem", "compile_system"]


class Poly:
    """A sparse polynomial: ``{exponent tuple: coefficient}`` over ``nvars`` variables (real or complex)."""

    __slots__ = ("terms", "nvars")

    def __init__(self, terms: dict, nvars: int):
        self.terms = {e: c for e, c in terms.items() if c != 0.0}
        self.nvars = nvars

    @staticmethod
    def const(c: complex, nvars: int) -> Poly:
        """The constant polynomial ``c``."""
        return Poly({(0,) * nvars: c}, nvars)

    @staticmethod
    def var(i: int, nvars: int) -> Poly:
        """The variable ``i``."""
        e = [0] * nvars
        e[i] = 1
        return Poly({tuple(e): 1.0}, nvars)

    def _lift(self, other) -> Poly:
        return other if isinstance(other, Poly) else Poly.const(other, self.nvars)

    def __add__(self, other) -> Poly:
        other = self._lift(other)
        t = dict(self.terms)
        for e, c in other.terms.items():
            t[e] = t.get(e, 0.0) + c
        return Poly(t, self.nvars)

    __radd__ = __add__

    def __neg__(self) -> Poly:
        return Poly({e: -c for e, c in self.terms.items()}, self.nvars)

    def __sub__(self, other) -> Poly:
        return self + (-self._lift(other))

    def __rsub__(self, other) -> Poly:
        return self._lift(other) - self

    def __mul__(self, other) -> Poly:
        other = self._lift(other)
        t: dict = {}
        for e1, c1 in self.terms.items():
            for e2, c2 in other.terms.items():
                e = tuple(a + b for a, b in zip(e1, e2))
                t[e] = t.get(e, 0.0) + c1 * c2
        return Poly(t, self.nvars)

    __rmul__ = __mul__

    def degree(self, mask: Sequence[bool] | None = None) -> int:
        """Total degree (in the variables selected by ``mask``, default all)."""
        if not self.terms:
            return 0
        if mask is None:
            return max(sum(e) for e in self.terms)
        return max(sum(a for a, m in zip(e, mask) if m) for e in self.terms)


def dot(a: Iterable[Poly], b: Iterable[Poly]) -> Poly:
    """``sum a_i b_i`` of two sequences of polynomials."""
    out = None
    for x, y in zip(a, b):
        out = x * y if out is None else out + x * y
    return out


class PolyBuilder:
    """Names unknowns and parameter blocks, hands out their :class:`Poly` variables.

    ``unknowns``: names of the unknowns (in order); ``params``: ``(name,
    size)`` blocks of parameters (e.g. ``("s1", 3)``). All polynomials of one
    system share the variable list ``unknowns + parameters``.
    """

    def __init__(self, unknowns: Sequence[str], params: Sequence[tuple[str, int]]):
        self.unknowns = tuple(unknowns)
        self.blocks: dict[str, slice] = {}
        o = 0
        for name, size in params:
            self.blocks[name] = slice(o, o + size)
            o += size
        self.n_unknowns = len(self.unknowns)
        self.n_params = o
        self.nvars = self.n_unknowns + self.n_params

    def x(self, name: str) -> Poly:
        """The unknown ``name``."""
        return Poly.var(self.unknowns.index(name), self.nvars)

    def p(self, name: str) -> list[Poly]:
        """The parameters of block ``name``, one :class:`Poly` each."""
        s = self.blocks[name]
        return [Poly.var(self.n_unknowns + i, self.nvars) for i in range(s.start, s.stop)]

    def const(self, c: complex) -> Poly:
        """The constant ``c``."""
        return Poly.const(c, self.nvars)


class CompiledSystem:
    """A square polynomial system ``F(x; P) = A(P) m(x)``, compiled for vectorised evaluation.

    Attributes:
        n: number of unknowns (= number of equations).
        exponents: ``(M, n)`` int, the monomials in the unknowns, sorted by degree.
        features: ``(K, n_params)`` int, the monomials in the parameters.
        T: ``(K, n, M)`` complex, ``A(P) = sum_k features_k(P) T[k]``.
        param_degree: the largest total degree of a feature (the degree of
            ``A(P(s))`` in ``s`` along a straight line of parameters).
        blocks: parameter name -> slice into the parameter vector.
        unknowns: names of the unknowns.
    """

    def __init__(self, exponents: ArrayLike, features: ArrayLike, T: ArrayLike, blocks: dict, unknowns: Sequence[str]):
        self.exponents = np.asarray(exponents, dtype=np.int64)
        self.features = np.asarray(features, dtype=np.int64)
        self.T = np.asarray(T, dtype=np.complex128)
        self.blocks = dict(blocks)
        self.unknowns = tuple(unknowns)
        self.n = self.exponents.shape[1]
        self.M = self.exponents.shape[0]
        self.n_params = self.features.shape[1]
        self.param_degree = int(self.features.sum(axis=1).max()) if len(self.features) else 0
        E = self.exponents
        index = {tuple(e): k for k, e in enumerate(E)}
        deg = E.sum(axis=1)
        # m is filled degree by degree: m[k] = m[parent[k]] * x[var[k]]
        self._layers = []
        for d in range(1, int(deg.max()) + 1 if len(deg) else 1):
            ks = np.flatnonzero(deg == d)
            if len(ks) == 0:
                continue
            parents, vars_ = [], []
            for k in ks:
                for i in np.flatnonzero(E[k]):
                    e = E[k].copy()
                    e[i] -= 1
                    if tuple(e) in index:
                        parents.append(index[tuple(e)])
                        vars_.append(int(i))
                        break
            # the monomials of one degree are consecutive (sorted by degree): a slice, not a scatter
            dest = slice(int(ks[0]), int(ks[-1]) + 1) if ks[-1] - ks[0] + 1 == len(ks) else ks
            parents, vars_ = np.array(parents), np.array(vars_)
            if isinstance(dest, slice) and d == 1 and np.all(parents == 0) and np.array_equal(vars_, np.arange(self.n)):
                parents = vars_ = None  # m[k] = x_k: a copy
            self._layers.append((dest, parents, vars_))
        # dm_k/dx_i = E[k, i] * m[k - e_i]; index M points at a zero column
        self._d_idx = np.full((self.M, self.n), self.M, dtype=np.int64)
        self._d_scale = np.zeros((self.M, self.n))
        for k, e in enumerate(E):
            for i in range(self.n):
                if e[i] > 0:
                    f = e.copy()
                    f[i] -= 1
                    self._d_idx[k, i] = index[tuple(f)]
                    self._d_scale[k, i] = e[i]
        self._T_real = self.T.real.copy() if not np.any(self.T.imag) else None
        # phi_k(P) = prod_i P_i^features[k, i] as a product of gathered factors (each parameter index
        # repeated by its exponent, padded with index n_params, a column of ones): no complex power
        width = max(1, self.param_degree)
        self._phi_idx = np.full((len(self.features), width), self.n_params, dtype=np.int64)
        for k, f in enumerate(self.features):
            idx = np.repeat(np.arange(self.n_params), f)
            self._phi_idx[k, : len(idx)] = idx

    # ------------------------------------------------------------------ coefficients

    def coefficients(self, P: np.ndarray) -> np.ndarray:
        """``A(P)`` for a batch of parameter vectors ``P (B, n_params)`` -> ``(B, n, M)``."""
        P = np.atleast_2d(P)
        if self._T_real is not None and not np.iscomplexobj(P):  # real data, real system: real coefficients
            T = self._T_real
        else:
            T, P = self.T, P.astype(np.complex128)
        # phi_k(P) = prod_i P_i^features[k, i], with P^0 = 1 (also for P = 0)
        Pext = np.concatenate([P, np.ones((len(P), 1), dtype=P.dtype)], axis=1)
        phi = np.prod(Pext[:, self._phi_idx], axis=2)
        return np.tensordot(phi, T, axes=(1, 0))

    def line_coefficients(self, P0: np.ndarray, P1: np.ndarray) -> np.ndarray:
        """Coefficients of ``A(P0 + s (P1 - P0))`` as a polynomial in ``s``: ``(D + 1, n, M)``, low -> high.

        ``A`` has degree ``D = param_degree`` in ``s``; it is sampled at the
        ``D + 1`` roots of unity and transformed back exactly (a DFT, which is
        perfectly conditioned).
        """
        D = max(self.param_degree, 0)
        nodes = np.exp(2j * np.pi * np.arange(D + 1) / (D + 1))
        P = P0[None, :] + nodes[:, None] * (P1 - P0)[None, :]
        vals = self.coefficients(P)  # (D + 1, n, M)
        return np.fft.fft(vals, axis=0) / (D + 1)  # coefficient j of s^j: (1/N) sum_k v_k w_k^{-j}

    # ------------------------------------------------------------------ monomials

    def monomials(self, x: np.ndarray) -> np.ndarray:
        """``m(x)`` for ``x (N, n)`` -> ``(N, M + 1)``; the last column is 0 (used by the gather)."""
        N = x.shape[0]
        m = np.empty((N, self.M + 1), dtype=x.dtype)
        m[:, 0] = 1.0  # exponents are sorted by degree: the constant comes first
        m[:, self.M] = 0.0
        for ks, parents, vars_ in self._layers:
            if isinstance(ks, slice) and parents is None:  # the unknowns themselves
                m[:, ks] = x
            elif isinstance(ks, slice):
                np.multiply(m[:, parents], x[:, vars_], out=m[:, ks])
            else:
                m[:, ks] = m[:, parents] * x[:, vars_]
        return m

    def monomial_jacobian(self, m: np.ndarray) -> np.ndarray:
        """``dm/dx (N, M, n)`` from ``m (N, M + 1)`` of :meth:`monomials`."""
        return m[:, self._d_idx] * self._d_scale


def compile_system(equations: Sequence[Poly], builder: PolyBuilder) -> CompiledSystem:
    """Compile polynomials in ``builder``'s unknowns and parameters into a :class:`CompiledSystem`.

    Raises:
        ValueError: when the system is not square.
    """
    nu = builder.n_unknowns
    if len(equations) != nu:
        raise ValueError(f"{len(equations)} equations for {nu} unknowns")
    monos: set = {(0,) * nu}
    feats: dict = {}
    for eq in equations:
        for e in eq.terms:
            eu = e[:nu]
            monos.add(eu)
            feats.setdefault(e[nu:], len(feats))
    # the monomials needed: those of F, their first-order divisors (for dF/dx), and for each a parent
    # (one variable less) so that m is built degree by degree
    need = set(monos)
    for e in list(monos):
        for i in range(nu):
            if e[i] > 0:
                f = list(e)
                f[i] -= 1
                need.add(tuple(f))
    stack = sorted(need, key=sum, reverse=True)
    while stack:
        e = stack.pop()
        if sum(e) == 0:
            continue
        parents = [tuple(a - (j == i) for j, a in enumerate(e)) for i in range(nu) if e[i] > 0]
        if not any(p in need for p in parents):
            need.add(parents[0])
            stack.append(parents[0])
    monos = need
    exps = sorted(monos, key=lambda e: (sum(e), tuple(-a for a in e)))
    mindex = {e: k for k, e in enumerate(exps)}
    flist = sorted(feats, key=lambda f: (sum(f), f))
    findex = {f: k for k, f in enumerate(flist)}
    T = np.zeros((len(flist), nu, len(exps)), dtype=np.complex128)
    for r, eq in enumerate(equations):
        for e, c in eq.terms.items():
            T[findex[e[nu:]], r, mindex[e[:nu]]] += c
    return CompiledSystem(exps, flist, T, builder.blocks, builder.unknowns)
