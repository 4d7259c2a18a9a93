"""Moments of a pixel window by small matrix products, and closed-form sums over its rectangle.

One blob at a time: the sums over a window are moments computed by two small
matrix products with cached coordinate powers (:func:`_moments`), and
closed-form sums of coordinate powers over the window's rectangle
(:func:`_psum`), so that the Python overhead per blob is a few dozen
operations whatever the window size. Coordinates are relative to the
window's centre pixel.
"""

from __future__ import annotations

import functools

import numpy as np


@functools.lru_cache(maxsize=4096)
def _psum(a: int, b: int) -> tuple[float, float, float, float]:
    """``sum_{x=a}^{b} x^p`` for ``p = 0..3`` (integers ``a <= b``, any sign)."""

    def P(n):  # sum_{x=1}^{n} x^p, p = 1..3, extended to n < 0 by P(n) = -(-1)^p P(-n-1)
        if n >= 0:
            s1 = n * (n + 1) / 2.0
            return s1, n * (n + 1) * (2 * n + 1) / 6.0, s1 * s1
        q1, q2, q3 = P(-n - 1)
        return q1, -q2, q3

    hi, lo = P(b), P(a - 1)
    return float(b - a + 1), hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]


def _inv3(N):
    """Inverse of a symmetric 3x3 matrix given as nested lists (``None`` if singular)."""
    (a, b, c), (_, d, e), (_, _, f) = N
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    if not abs(det) > 1e-12 * max(abs(a * d * f), 1e-300):
        return None
    D = a * f - c * c
    E = b * c - a * e
    F = a * d - b * b
    return [[A / det, B / det, C / det], [B / det, D / det, E / det], [C / det, E / det, F / det]]


@functools.lru_cache(maxsize=1024)
def _powers(a: int, n: int) -> np.ndarray:
    """``(3, n)``: rows ``1, x, x^2`` of the ``n`` integer coordinates from ``a`` (read-only, cached)."""
    x = np.arange(a, a + n, dtype=np.float64)
    p = np.stack([np.ones(n), x, x * x])
    p.flags.writeable = False
    return p


@functools.lru_cache(maxsize=1024)
def _powers_t(a: int, n: int) -> np.ndarray:
    """``(n, 3)``: :func:`_powers` transposed (the same view a ``.T`` gives, cached: one numpy call less per
    use, the same memory layout for the matrix products)."""
    return _powers(a, n).T


def _moments(img: np.ndarray, xa: int, ya: int) -> tuple:
    """``sum I``, ``sum I x``, ``sum I y``, ``sum I x^2``, ``sum I x y``, ``sum I y^2`` of a float64 window
    whose first pixel has coordinates ``(xa, ya)``: two small matrix products ``[1 y y^2] I [1 x x^2]^T``."""
    n, m = img.shape
    M = np.dot(np.dot(_powers(ya, n), img), _powers_t(xa, m)).tolist()  # M[q][p] = sum I x^p y^q
    return M[0][0], M[0][1], M[1][0], M[0][2], M[1][1], M[2][0]
