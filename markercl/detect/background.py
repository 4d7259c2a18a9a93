"""The local background of a centroid window: a constant or a plane fitted on a ring around it.

The ring is the one-pixel border of a square ``gap`` pixels outside the
centroid window (where an LED's wings are negligible). Outliers on it (a hot
pixel, the edge of another light) are clipped (:func:`_robust_ring`); the
plane is kept where its slope is significant at 3 sigma (the flank of a lamp)
or where asked for (:func:`fit_background`).
"""

from __future__ import annotations

import functools

import numpy as np

from markercl.detect.moments import _inv3

__all__ = ["BACKGROUND_GAP_PX", "fit_background"]

BACKGROUND_GAP_PX = 2  # the background ring lies this many pixels outside the centroid window

_amax = np.maximum.reduce  # ndarray.max without its Python wrapper (the same reduction)


def _robust_ring(Gb: np.ndarray, xa: int, ya: int, noise: float):
    """Ring sums ``(sum I, sum I x, sum I y, N)`` of the border of ``Gb`` with outliers dropped.

    A plane is fitted to the border pixels, those more than 3 noise sigmas
    above it (or 5 below) are dropped, twice. ``(xa, ya)`` are the
    coordinates of ``Gb``'s first pixel. ``None`` if too few pixels remain.
    """
    n, m = Gb.shape
    ys, xs = np.mgrid[0:n, 0:m]
    ring = np.zeros((n, m), dtype=bool)
    ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
    v = Gb[ring].astype(np.float64)
    A = np.stack([np.ones(v.size), xs[ring] + float(xa), ys[ring] + float(ya)], axis=1)
    keep = v <= np.median(v) + 3.0 * noise
    for _ in range(2):
        if keep.sum() < 6:
            return None
        coef, *_ = np.linalg.lstsq(A[keep], v[keep], rcond=None)
        res = v - A @ coef
        keep = (res < 3.0 * noise) & (res > -5.0 * noise)
    if keep.sum() < 6:
        return None
    Ak, vk = A[keep], v[keep]
    Nk = (Ak.T @ Ak).tolist()
    r = Ak.T @ vk
    return float(r[0]), float(r[1]), float(r[2]), Nk


@functools.lru_cache(maxsize=512)
def _ring_cached(n: int, m: int):
    mask = np.zeros((n, m), dtype=bool)
    mask[0, :] = mask[-1, :] = mask[:, 0] = mask[:, -1] = True
    ys, xs = np.nonzero(mask)
    xs, ys = xs.astype(np.float64), ys.astype(np.float64)
    return mask, xs, ys


@functools.lru_cache(maxsize=1024)
def _ring(n: int, m: int, xa: int, ya: int):
    """Flat indices of the border of an ``(n, m)`` frame whose first pixel is at ``(xa, ya)`` (row-major
    order), the border pixels' coordinates (in that order), the normal matrix of a plane fit on them
    (nested lists) and its inverse (``None`` if singular)."""
    mask, xs0, ys0 = _ring_cached(n, m)
    xs, ys = xs0 + xa, ys0 + ya
    k = float(xs.size)
    sx, sy = float(xs.sum()), float(ys.sum())
    sxx, syy, sxy = float(xs @ xs), float(ys @ ys), float(xs @ ys)
    basis = np.stack([np.ones_like(xs), xs, ys], axis=1)  # ring @ basis = (sum I, sum I x, sum I y) in one call
    N = [[k, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]]
    index = np.flatnonzero(mask)  # the border pixels' flat indices, in mask order (take is cheaper than a mask)
    index.flags.writeable = False
    return index, basis, N, _inv3(N)


def fit_background(
    Gb: np.ndarray, xa: int, ya: int, noise: float, level: float, model: str
) -> tuple[tuple[float, float, float], list | None, float]:
    """The background under a window, fitted on the border of the frame ``Gb`` around it.

    Args:
        Gb: ``(n, m)`` float64 frame whose one-pixel border is the ring; its
            first pixel has coordinates ``(xa, ya)`` (relative to the
            window's centre pixel).
        xa, ya: coordinates of ``Gb``'s first pixel.
        noise: the pixels' noise sigma (image units).
        level: the image's background level (for the outlier test).
        model: ``constant``, ``plane``, or ``auto`` (the plane when its slope
            is significant at 3 sigma).

    Returns:
        ``(beta, Ninv, n_ring)``: the background ``b0 + bx x + by y`` as
        ``beta = (b0, bx, by)`` (``bx = by = 0`` for a constant), the inverse
        normal matrix of the plane fit (nested lists; ``None`` for a
        constant), and the number of ring pixels used.
    """
    # the background ring: the border of the frame Gb, with its (cached) coordinates
    ridx, basis, N, Ni = _ring(Gb.shape[0], Gb.shape[1], xa, ya)
    ring = Gb.take(ridx)
    r0, r1, r2 = np.dot(ring, basis).tolist()  # ring sums of I, I x, I y
    # outliers on the ring (a hot pixel, the edge of another light): the brightest ring pixel against the
    # ring mean; beyond 5 noise sigmas (plus what the largest plausible slope explains) clip them
    ring_max = float(_amax(ring))
    if ring_max - r0 / N[0][0] > 5.0 * noise + 0.25 * (ring_max - level):
        got = _robust_ring(Gb, xa, ya, noise)
        if got is not None:
            r0, r1, r2, N = got
            Ni = _inv3(N)
    beta = (r0 / N[0][0], 0.0, 0.0)
    Ninv = None
    if model != "constant":
        if Ni is not None:
            n0, n1, n2 = Ni
            sol = (
                n0[0] * r0 + n0[1] * r1 + n0[2] * r2,
                n1[0] * r0 + n1[1] * r1 + n1[2] * r2,
                n2[0] * r0 + n2[1] * r1 + n2[2] * r2,
            )
            use = model == "plane"
            if not use:  # chi-square of the slope against its noise: 9 = 3 sigma (2 dof: ~1 % false alarms)
                a11, a12, a22 = Ni[1][1], Ni[1][2], Ni[2][2]
                det = a11 * a22 - a12 * a12
                if det > 0:
                    chi2 = (a22 * sol[1] ** 2 - 2 * a12 * sol[1] * sol[2] + a11 * sol[2] ** 2) / det / noise**2
                    use = chi2 > 9.0
            if use:
                beta, Ninv = sol, Ni
    return beta, Ninv, N[0][0]
