"""The eight intersection points of three quadrics in the projective space P^3, by a small eigenproblem.

Systems 8, 9 and 10 each reduce to three quadrics in four homogeneous
unknowns (:mod:`markercl.minimal.system8_10`); for generic coefficients these
meet in ``2 x 2 x 2 = 8`` points (Bezout), which are all the complex solutions.
They are found by the Macaulay-matrix (Stetter) construction, with no chart
(no real point is "at infinity") and no iteration:

* **degree 4**: the 30 products ``m f_k`` of the three quadrics ``f_k`` with the
  10 quadratic monomials ``m``, written in the 35 quartic monomials, span a
  space of dimension 27 (the Hilbert function of a complete intersection of
  three quadrics in ``P^3`` is 1, 4, 7, 8, 8, ... in degrees 0, 1, 2, 3, 4, and the
  three Koszul syzygies ``f_i f_j - f_j f_i`` are the only relations among the
  30); the null space of this ``30 x 35`` matrix is 8-dimensional and spanned
  by the quartic monomial vectors ``v4(xi_i)`` of the 8 points;
* **shifts**: for a null basis ``V = [v4(xi_1) ... v4(xi_8)] T`` (``T`` unknown,
  invertible), the rows of ``V`` at the monomials ``x_j m3`` (``m3`` the 20
  cubics) are ``W_j = V3 D_j T`` with ``V3 = [v3(xi_i)]`` (rank 8) and ``D_j =
  diag(x_j(xi_i))``; with a random linear form ``l``, ``W_l^+ W_j = T^-1 D_l^-1 D_j
  T``: a commuting family whose eigenvalues are ``x_j / l`` at the 8 points.

One SVD of ``30 x 35``, one QR of ``20 x 8`` and one ``8 x 8`` eigenproblem.
"""

from __future__ import annotations

from itertools import combinations_with_replacement

import numpy as np

__all__ = ["intersect_three_quadrics", "quadric_residuals"]


def _monomials(degree: int) -> list[tuple[int, ...]]:
    out = []
    for c in combinations_with_replacement(range(4), degree):
        e = [0, 0, 0, 0]
        for i in c:
            e[i] += 1
        out.append(tuple(e))
    return out


_M2, _M3, _M4 = _monomials(2), _monomials(3), _monomials(4)
_I4 = {e: k for k, e in enumerate(_M4)}
_PAIRS = [(a, b) for a in range(4) for b in range(a, 4)]  # the 10 coefficients of a quadric, a <= b


def _shift(e, *idx):
    e = list(e)
    for i in idx:
        e[i] += 1
    return tuple(e)


# _PLACE[i, p, c] = 1 when quadratic monomial i times the pair p is quartic monomial c
_PLACE = np.zeros((10, 10, 35))
for _i, _m in enumerate(_M2):
    for _p, (_a, _b) in enumerate(_PAIRS):
        _PLACE[_i, _p, _I4[_shift(_m, _a, _b)]] = 1.0
# rows of the quartic null basis at x_j * m3
_SHIFT3 = np.array([[_I4[_shift(m, j)] for m in _M3] for j in range(4)])
_PAIR_A = np.array([a for a, _ in _PAIRS])
_PAIR_B = np.array([b for _, b in _PAIRS])
#: fixed random linear forms (reproducible): the eigen chart l and the combination r whose eigenvectors are used
_FORMS = np.random.default_rng(20261217).standard_normal((4, 2, 4))


def _coefficients(Q: np.ndarray) -> np.ndarray:
    """``(3, 10)``: the coefficients of ``x^T Q_k x`` at the monomials ``x_a x_b`` (``a <= b``)."""
    c = Q[:, _PAIR_A, _PAIR_B] + Q[:, _PAIR_B, _PAIR_A]
    return np.where(_PAIR_A == _PAIR_B, 0.5 * c, c)


def quadric_residuals(Q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``|x^T Q_k x| / (|Q_k| |x|^2)``, the largest over ``k``, for points ``X (N, 4)`` (complex) -> ``(N,)``."""
    nq = np.linalg.norm(Q.reshape(len(Q), -1), axis=1)
    vals = np.einsum("ni,kij,nj->nk", X, Q, X)
    return np.abs(vals / nq).max(axis=1) / np.maximum(np.sum(np.abs(X) ** 2, axis=1), 1e-300)


def intersect_three_quadrics(Q: np.ndarray) -> tuple[np.ndarray, dict]:
    """The 8 common zeros in ``P^3`` of ``x^T Q_k x`` for ``Q (3, 4, 4)`` (real or complex, symmetric).

    Args:
        Q: the three quadrics as ``4 x 4`` matrices (only ``Q + Q^T`` matters).

    Returns:
        ``(X, info)``: ``X (8, 4)`` complex, the points scaled to unit norm
        (real points come out real up to rounding and a common phase, which is
        removed: the largest entry is real positive); ``info`` holds
        ``"residual"`` (:func:`quadric_residuals` of every point), ``"gap"``
        (singular values 27 and 28 of the Macaulay matrix over the largest:
        the first must be clearly above 0 for a finite intersection) and
        ``"tries"``.
    """
    Q = np.asarray(Q)
    Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
    Q = Q / np.linalg.norm(Q.reshape(3, -1), axis=1)[:, None, None]
    c = _coefficients(Q)
    mac = np.einsum("kp,ipc->kic", c, _PLACE).reshape(30, 35)
    _, sv, vh = np.linalg.svd(mac)
    V = vh[27:].conj().T  # (35, 8): the null space
    W = V[_SHIFT3]  # (4, 20, 8)
    best = None
    for tries, (lform, rform) in enumerate(_FORMS, start=1):
        A = np.einsum("j,jmk->mk", lform, W)
        q, R = np.linalg.qr(A)
        with np.errstate(all="ignore"):
            Mj = np.linalg.solve(R, np.einsum("mi,jmk->jik", q.conj(), W))  # (4, 8, 8)
            Mr = np.einsum("j,jik->ik", rform, Mj)
            try:
                _, U = np.linalg.eig(Mr)
                X = np.einsum("ia,jab,bi->ij", np.linalg.inv(U), Mj, U)  # (8, 4): x_j / l at every point
            except np.linalg.LinAlgError:
                continue
        if not np.isfinite(X).all():
            continue
        big = np.argmax(np.abs(X), axis=1)
        X = X * (np.abs(X[np.arange(8), big]) / X[np.arange(8), big])[:, None]
        X = X / np.linalg.norm(X, axis=1)[:, None]
        res = quadric_residuals(Q, X)
        if best is None or res.max() < best[1].max():
            best = (X, res, tries)
        if res.max() < 1e-9:
            break
    gap = (sv[26] / sv[0], sv[27] / sv[0])
    if best is None:
        return np.full((8, 4), np.nan, dtype=complex), {"residual": np.full(8, np.inf), "gap": gap, "tries": 4}
    return best[0], {"residual": best[1], "gap": gap, "tries": best[2]}
