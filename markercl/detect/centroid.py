"""The centroid of one blob and its covariance: plain and Gaussian-windowed intensity-weighted.

The fourth and fifth stages of :func:`markercl.detect.detect_blobs`, one blob
at a time, in a square window centred on its component
(:func:`_measure_one`):

1. the window's signal: the grey values, or for colour images the channels
   mixed by the blob's own colour (:func:`_window_signal`);
2. the local background, fitted on a ring just outside the window and
   subtracted (:func:`markercl.detect.background.fit_background`);
3. the plain intensity-weighted centroid and second moments from the
   window's moments (:mod:`markercl.detect.moments`), negative values kept
   so that noise does not bias it, with its covariance
   (:func:`_plain_covariance`);
4. the Gaussian-windowed centroid that refines it (:func:`_windowed`),
   with its own covariance.
"""

from __future__ import annotations

import math

import numpy as np

from markercl.detect.background import BACKGROUND_GAP_PX, fit_background
from markercl.detect.moments import _moments, _powers, _powers_t, _psum
from markercl.detect.stats import ImageStats

_amax = np.maximum.reduce  # ndarray.max without its Python wrapper (the same reduction)

WINDOWED_EVALUATIONS = 1
# s_w^2 / spread^2 of the Gaussian window: a little wider than the matched window (1), for 5 % more
# noise and four times less sampling (aliasing) bias on sharp spots (sigma 0.8 px: 0.002 px)
WINDOW_SPREAD = 1.5


def _window_signal(
    view: np.ndarray, i0: int, i1: int, j0: int, j1: int, bi0: int, bi1: int, bj0: int, bj1: int, stats: ImageStats
):
    """The signal to centroid in the window ``P = view[i0:i1, j0:j1]`` and in the background frame
    ``Pb = view[bi0:bi1, bj0:bj1]`` around it (``Pb`` holds ``P``).

    Grey: the values as float64 (``G`` a view into ``Gb``; the window's largest raw value is ``G``'s,
    converted exactly). Colour: each channel's background-subtracted
    flux in the window gives the blob's colour, and the channels are mixed
    with the weights ``w = colour / |colour|^2`` (``w . colour = 1``: the
    matched combination for that LED, in units of its strongest channel).

    Returns:
        ``(G, Gb, noise, shot, colour, raw_max, g_max)``: the window's and the
        frame's float64 signal, its noise sigma, its shot-noise factor
        ``sum w^2 colour``, the colour (``None`` for grey), the largest raw
        value in the window (for saturation) and the largest of ``G``.
    """
    if view.ndim == 3:
        P, Pb = view[i0:i1, j0:j1], view[bi0:bi1, bj0:bj1]
        n, m = P.shape[:2]
        Pbf = Pb.astype(np.float64)
        ring_c = Pbf.sum(axis=(0, 1)) - Pbf[1:-1, 1:-1].sum(axis=(0, 1))
        nr = Pbf.shape[0] * Pbf.shape[1] - (Pbf.shape[0] - 2) * (Pbf.shape[1] - 2)
        Pf = P.astype(np.float64)
        fc = np.maximum(Pf.sum(axis=(0, 1)) - ring_c / nr * (n * m), 0.0)
        cmax = float(fc.max())
        colour = fc / cmax if cmax > 0 else np.ones(3)
        w = colour / max(float(colour @ colour), 1e-12)  # w . colour = 1: the matched channel mix
        G = Pf @ w
        Gb = Pbf @ w
        nch = np.asarray(stats.noise_channels if stats.noise_channels else (stats.noise,) * 3)
        noise = float(np.sqrt((w * w * nch * nch).sum()))
        shot = float((w * w * colour).sum())
        return G, Gb, noise, shot, colour, float(P.max()), float(G.max())
    Gb = view[bi0:bi1, bj0:bj1].astype(np.float64)
    G = Gb[i0 - bi0 : i1 - bi0, j0 - bj0 : j1 - bj0]  # the window inside the background frame (a view)
    raw_max = float(_amax(G, None))
    return G, Gb, stats.noise, 1.0, None, raw_max, raw_max


def _measure_one(
    view: np.ndarray,
    ci: int,
    cj: int,
    h: int,
    stats: ImageStats,
    background: str,
    gain: float,
    centroid: str,
    gap: int = BACKGROUND_GAP_PX,
) -> dict | None:
    """Background-subtracted centroid of the window of half-size ``h`` at pixel ``(ci, cj)``.

    Coordinates are relative to ``(cj, ci)``. The window is cut to the view
    (``at_edge``). Background: fitted on the one-pixel border of the square of
    half-size ``h + gap`` (by default outside the window, where the spot's
    wings are negligible; ``gap = 0`` for spots on a curved light, where the
    nearest ring matters more), a constant or a plane (``background``; ``auto``
    keeps the plane when its slope is significant at 3 sigma).
    ``centroid`` = ``weighted`` gives the plain intensity-weighted centroid
    ``c = sum_i s_i x_i / F`` (``s_i = I_i - b(x_i)``, ``F = sum_i s_i``,
    negative values kept so that noise does not bias it), with the
    covariance of :func:`_plain_covariance`; ``windowed`` then refines it
    with :func:`_windowed`.

    Returns:
        ``None`` when the window holds no signal (``F <= 0``), else a dict:
        ``u, v`` (pixels of the view), ``cov`` ``(cxx, cxy, cyy)``, ``flux``,
        ``peak``, ``mom`` (second moments ``(mxx, myy, mxy)``), ``saturated``,
        ``at_edge``, ``background`` (at the centroid), ``color`` and ``snr``.
    """
    Hv, Wv = view.shape[:2]
    i0, i1 = max(ci - h, 0), min(ci + h + 1, Hv)
    j0, j1 = max(cj - h, 0), min(cj + h + 1, Wv)
    n, m = i1 - i0, j1 - j0
    if n < 3 or m < 3:
        return None
    hb = h + gap
    bi0, bi1 = max(ci - hb, 0), min(ci + hb + 1, Hv)
    bj0, bj1 = max(cj - hb, 0), min(cj + hb + 1, Wv)
    at_edge = n != 2 * h + 1 or m != 2 * h + 1
    xa, xb, ya, yb = j0 - cj, j1 - 1 - cj, i0 - ci, i1 - 1 - ci  # window, centre coordinates
    bxa, bya = bj0 - cj, bi0 - ci  # background frame
    G, Gb, noise, shot, colour, raw_max, g_max = _window_signal(view, i0, i1, j0, j1, bi0, bi1, bj0, bj1, stats)
    saturated = raw_max >= stats.saturation_level
    M00, M10, M01, M20, M11, M02 = _moments(G, xa, ya)
    X0, X1, X2, X3 = _psum(xa, xb)  # geometric sums over the window: sum x^p y^q = X[p] Y[q]
    Y0, Y1, Y2, Y3 = _psum(ya, yb)
    G00, G10, G01, G20, G11, G02 = X0 * Y0, X1 * Y0, X0 * Y1, X2 * Y0, X1 * Y1, X0 * Y2
    G30, G21, G12, G03 = X3 * Y0, X2 * Y1, X1 * Y2, X0 * Y3
    (b0, bx, by), Ninv, n_ring = fit_background(Gb, bxa, bya, noise, stats.background, background)
    # the background-subtracted moments: sum (I - b0 - bx x - by y) x^p y^q
    F = M00 - (b0 * G00 + bx * G10 + by * G01)
    if not F > 0:
        return None
    Sx = M10 - (b0 * G10 + bx * G20 + by * G11)
    Sy = M01 - (b0 * G01 + bx * G11 + by * G02)
    Sxx = M20 - (b0 * G20 + bx * G30 + by * G21)
    Syy = M02 - (b0 * G02 + bx * G12 + by * G03)
    Sxy = M11 - (b0 * G11 + bx * G21 + by * G12)
    xc, yc = Sx / F, Sy / F
    mxx, myy, mxy = Sxx / F - xc * xc, Syy / F - yc * yc, Sxy / F - xc * yc
    peak = g_max - (b0 + bx * xc + by * yc)
    got = None
    plateau = 0
    tr, dd = 0.5 * (mxx + myy), math.hypot(0.5 * (mxx - myy), mxy)
    robust = h > ROBUST_MOMENTS_HALF_PX or tr - dd < 0.1
    if centroid == "windowed" or saturated or robust:
        if Ninv is None:
            S = G - b0
        else:
            S = G - (b0 + bx * _powers(xa, m)[1][None, :] + by * _powers(ya, n)[1][:, None])
        if robust:
            got = _robust_moments(S, xa, ya, max(3.0 * noise, 0.1 * peak))
            if got is not None:  # the shape, and a start for the windowed centroid, from what stands out
                xs, ys, mxx, myy, mxy = got
                if centroid == "windowed":
                    xc, yc = xs, ys
            got = None
        if saturated:
            got, plateau = _plateau_centroid(S, xa, ya, noise, gain * shot)
        if got is None and centroid == "windowed":
            got = _windowed(
                S, xa, ya, xc, yc, (mxx, myy, mxy), h, noise, gain * shot, ROBUST_EVALUATIONS if robust else 0
            )
    if got is not None:
        xc, yc, cov = got
    else:  # the plain centroid's covariance (the windowed one has its own)
        cov = _plain_covariance(
            (G00, G10, G01, G20, G11, G02), xc, yc, (mxx, myy, mxy), F, noise, gain * shot, Ninv, n_ring
        )
    return dict(
        u=cj + xc,
        v=ci + yc,
        cov=cov,
        flux=F,
        peak=peak,
        mom=(mxx, myy, mxy),
        saturated=saturated,
        at_edge=at_edge,
        background=b0 + bx * xc + by * yc,
        color=colour,
        snr=F / (noise * math.sqrt(n * m)) if noise > 0 else math.inf,
        plateau=plateau,
    )


# above this window half-size the second moments are taken over the pixels that stand out of the noise
# (in a large window a background error of a tenth of a grey level moves them by pixels^2)
ROBUST_MOMENTS_HALF_PX = 6
# windowed-centroid evaluations beyond the first for such spots (streaks, plateaus, defocus: not Gaussian, so
# that one step does not land on the centre), until a step is below WINDOWED_TOLERANCE_PX
ROBUST_EVALUATIONS = 6
WINDOWED_TOLERANCE_PX = 0.002


def _robust_moments(S: np.ndarray, xa: int, ya: int, level: float) -> tuple[float, float, float, float, float] | None:
    """Centroid and second moments ``(x, y, mxx, myy, mxy)`` of the pixels of the background-subtracted
    window ``S`` above ``level`` (3 noise sigmas, a tenth of the peak): the spot's shape, for its window,
    its spread and its elongation, and a start for the windowed centroid (which then takes every pixel,
    weighted). ``None`` if nothing stands out."""
    Sm = np.where(S > level, S, 0.0)
    M00, M10, M01, M20, M11, M02 = _moments(Sm, xa, ya)
    if not M00 > 0:
        return None
    x, y = M10 / M00, M01 / M00
    return x, y, M20 / M00 - x * x, M02 / M00 - y * y, M11 / M00 - x * y


# the flank of a clipped spot, as fractions of its plateau above the background: below PLATEAU_BAND[0] the
# wings and any halo are left out, above PLATEAU_BAND[1] a pixel is on the plateau (whatever JPEG's ringing)
PLATEAU_BAND = (0.1, 0.9)
MIN_PLATEAU_PX = 3  # a spot with fewer clipped pixels is measured as an unclipped one
# what the footprint's pixels do not say about its edge: a flank steeper than a pixel is placed to about this
# (noise-free renders of clipped discs blurred by sigma 0.7-1.6 px: errors up to 0.04 px, RMS about 0.01 per axis,
# of which the saturated spots' inflation, saturated_inflation, already covers part)
PLATEAU_FLOOR_PX = 0.006


def _plateau_centroid(
    S: np.ndarray, xa: int, ya: int, noise: float, gain_shot: float
) -> tuple[tuple[float, float, tuple[float, float, float]] | None, int]:
    """Centroid of a clipped spot from its plateau and the plateau's edge: the centre of its footprint.

    Each pixel's membership of the plateau, ``g(s) = clip((s - lo) / (hi - lo), 0, 1)`` of its
    background-subtracted value ``s`` (``lo``, ``hi``: ``PLATEAU_BAND`` of the plateau level ``max(S)``), is
    1 on the plateau, 0 in the wings, and in between on the unclipped flank, where it places the
    plateau's edge to a fraction of a pixel; ``c = sum g x / sum g``. The clipped values are not taken as
    light (a plateau pixel counts as inside, however far above the full well its light was; JPEG's
    ringing on the plateau is ignored), nor is a faint halo. Any point-symmetric spot (a clipped disc, a
    streak, with a halo, a symmetric blooming streak) has a footprint centred on its centre. Covariance,
    by linearising ``c`` in the pixel values (``dc = sum (x - c) g'(s) ds / sum g``; only the flank
    pixels carry noise into it), plus ``PLATEAU_FLOOR_PX`` squared for the placing of a flank steeper
    than a pixel::

        C = sum_i (x_i - c)(x_i - c)^T g'(s_i)^2 var_i / (sum g)^2 + floor^2 I,   var_i = noise^2 + gain * s_i

    Args:
        S: ``(n, m)`` background-subtracted window, pixel coordinates ``xa ..`` (columns), ``ya ..`` (rows).
        xa, ya: coordinates of ``S``'s first pixel.
        noise: the pixels' read/background noise sigma.
        gain_shot: shot-noise variance per unit of signal.

    Returns:
        ``((xc, yc, (cxx, cxy, cyy)), n_plateau)``, or ``(None, n_plateau)`` when fewer than
        ``MIN_PLATEAU_PX`` pixels are on the plateau (the spot is then measured as an unclipped one).
        ``n_plateau``: pixels at or above ``hi``.
    """
    top = float(S.max())
    lo, hi = PLATEAU_BAND[0] * top, PLATEAU_BAND[1] * top
    n_plateau = int(np.count_nonzero(S >= hi))
    if n_plateau < MIN_PLATEAU_PX or not top > 0:
        return None, n_plateau
    t = (S - lo) / (hi - lo)
    g = np.clip(t, 0.0, 1.0)
    G = float(g.sum())
    n, m = S.shape
    x = _powers(xa, m)[1]
    y = _powers(ya, n)[1]
    xc = float(g.sum(axis=0) @ x) / G
    yc = float(g.sum(axis=1) @ y) / G
    # g'(s)^2 var(s) on the flank
    dg2 = np.where((t > 0.0) & (t < 1.0), 1.0 / (hi - lo) ** 2, 0.0) * (noise * noise + gain_shot * np.maximum(S, 0.0))
    ex, ey = x - xc, y - yc
    G2 = G * G
    f2 = PLATEAU_FLOOR_PX**2
    cov = (
        float(dg2.sum(axis=0) @ (ex * ex)) / G2 + f2,
        float(ey @ dg2 @ ex) / G2,
        float(dg2.sum(axis=1) @ (ey * ey)) / G2 + f2,
    )
    on = S >= hi
    cols = np.flatnonzero(on.any(axis=0))
    rows = np.flatnonzero(on.any(axis=1))
    if rows.size >= cols.size + BLOOM_EXCESS_ROWS:
        # a plateau taller than wide: charge may have bloomed along the columns, unevenly up and down; the
        # columns beside it did not bloom (they were not full), and their light is the spot's own
        got = _clean_column_row(S, y, on.any(axis=0), noise, gain_shot)
        if got is not None:
            # the two rows, of the whole footprint (shifted by uneven blooming) and of the columns beside it
            # (its faint wings: noisy, and rung by JPEG along the streak), bound the row: half their
            # difference is added to the uncertainty
            y_clean, var_clean = got
            cov = (cov[0], 0.0, var_clean + 0.25 * (yc - y_clean) ** 2)
            yc = y_clean
    return (xc, yc, cov), n_plateau


BLOOM_EXCESS_ROWS = 3  # a plateau this many rows taller than it is wide is taken as bloomed


def _clean_column_row(
    S: np.ndarray, y: np.ndarray, bloomed: np.ndarray, noise: float, gain_shot: float
) -> tuple[float, float] | None:
    """The row of a spot from the columns that did not bloom, and its variance.

    The intensity-weighted row ``sum y s / sum s`` of the pixels of the columns without a plateau pixel
    (``~bloomed``) that stand out of the noise (``s > 2 noise``): the wings of the spot beside its
    plateau, symmetric about its centre whatever the blooming did in the clipped columns. ``None`` if
    they hold too little light (a spot with no wings beside its plateau).
    """
    Sc = S[:, ~bloomed]
    Sc = np.where(Sc > 2.0 * noise, Sc, 0.0)
    row = Sc.sum(axis=1)
    F = float(row.sum())
    if not F > 10.0 * noise:
        return None
    yc = float(row @ y) / F
    var = (noise * noise * np.count_nonzero(Sc, axis=1) + gain_shot * row) @ ((y - yc) ** 2)
    return yc, float(var) / (F * F)


def _plain_covariance(
    geo: tuple, xc: float, yc: float, mom: tuple, F: float, noise: float, gain_shot: float, Ninv, n_ring: float
) -> tuple[float, float, float]:
    """Covariance ``(cxx, cxy, cyy)`` of the plain intensity-weighted centroid ``(xc, yc)``::

        C = ( sum_i var_i d_i d_i^T  +  noise^2 Q^T N^-1 Q ) / F^2,   d_i = x_i - c,
        var_i = noise^2 + gain * s_i              (read/background + shot noise)

    the second term being the error of the fitted background (``N`` the
    normal matrix of the ring fit with basis ``1`` or ``(1, x, y)``: ``Ninv``
    its inverse, or ``None`` for a constant fitted on ``n_ring`` pixels;
    ``Q = sum_i basis(x_i) d_i^T``). ``geo`` are the window's geometric sums
    ``sum x^p y^q`` for ``(p, q)`` = 00, 10, 01, 20, 11, 02; ``mom`` the
    spot's second moments ``(mxx, myy, mxy)``; ``gain_shot F`` the shot noise
    of the whole spot.
    """
    G00, G10, G01, G20, G11, G02 = geo
    mxx, myy, mxy = mom
    n2 = noise * noise
    gsh = gain_shot * F
    # sum over the window of d d^T, d = x - c
    dxx = G20 - 2 * xc * G10 + xc * xc * G00
    dyy = G02 - 2 * yc * G01 + yc * yc * G00
    dxy = G11 - xc * G01 - yc * G10 + xc * yc * G00
    cxx = n2 * dxx + gsh * mxx
    cyy = n2 * dyy + gsh * myy
    cxy = n2 * dxy + gsh * mxy
    # background fit error: noise^2 Q^T N^-1 Q
    q = [(G10 - xc * G00, G01 - yc * G00)]
    if Ninv is None:
        cxx += n2 * q[0][0] ** 2 / n_ring
        cyy += n2 * q[0][1] ** 2 / n_ring
        cxy += n2 * q[0][0] * q[0][1] / n_ring
    else:
        q.append((G20 - xc * G10, G11 - yc * G10))
        q.append((G11 - xc * G01, G02 - yc * G01))
        for a in range(3):
            for b in range(3):
                cxx += n2 * q[a][0] * Ninv[a][b] * q[b][0]
                cyy += n2 * q[a][1] * Ninv[a][b] * q[b][1]
                cxy += n2 * q[a][0] * Ninv[a][b] * q[b][1]
    inv_f2 = 1.0 / (F * F)
    return (cxx * inv_f2, cxy * inv_f2, cyy * inv_f2)


def _windowed(
    S: np.ndarray,
    xa: int,
    ya: int,
    xc: float,
    yc: float,
    mom: tuple,
    h: int,
    noise: float,
    gain_shot: float,
    extra: int = 0,
) -> tuple[float, float, tuple[float, float, float]] | None:
    """Gaussian-windowed intensity-weighted centroid of a background-subtracted window ``S (n, m)``.

    The fixed point of ``c <- c + f (m_w(c) - c)``, ``m_w(c) = sum_i w_i s_i x_i / sum_i w_i s_i``, with
    the Gaussian window ``w_i = exp(-e_i^T Sw^-1 e_i / 2)``, ``e_i = x_i - c``,
    ``Sw = WINDOW_SPREAD * Ss`` and ``Ss`` the spot's second-moment matrix
    (from the plain centroid): SExtractor's windowed positions (``XWIN``),
    with a window shaped like the spot. At the fixed point
    ``sum_i w_i s_i e_i = 0``, which the centre of any point-symmetric spot
    satisfies whatever the window; the window only down-weights the noisy
    wings, bringing the variance near the Cramer-Rao bound of a Gaussian spot
    (``8 pi s^4 noise^2 / F^2`` with read noise) instead of
    ``noise^2 sum_window d^2 / F^2``. For a Gaussian spot
    ``m_w - c = -Sw (Ss + Sw)^-1 (c - centre)``, so the step factor
    ``f = (1 + WINDOW_SPREAD) / WINDOW_SPREAD`` lands on the centre in one
    step (``WINDOWED_EVALUATIONS``), whatever the starting error.

    Covariance by linearising the fixed-point condition ``sum w s e = 0``:
    ``J = sum w s (I - e e^T Sw^-1)`` (from the measured moments),
    ``C = J^-1 (sum w^2 var e e^T) J^-T`` with ``var = noise^2 + gain * s``,
    the sums evaluated in closed form for the Gaussian window and a Gaussian
    spot (see the code); a constant background error does not move the
    fixed point (``sum w e = 0``); for a Gaussian spot ``J^-1 = f / sum w s``.

    ``S (n, m)`` has pixel coordinates ``xa .. xa + m - 1`` (columns) and ``ya .. ya + n - 1`` (rows);
    ``mom = (sxx, syy, sxy)``. Returns ``(xc, yc, (cxx, cxy, cyy))`` or
    ``None`` if it fails (no signal under the window, a step of more than a
    pixel).
    """
    mxx, myy, mxy = mom
    # the spot's second-moment matrix, eigenvalues clipped (noise can make it odd), times WINDOW_SPREAD
    tr, dd = 0.5 * (mxx + myy), math.hypot(0.5 * (mxx - myy), mxy)
    lo, hi = 0.25, (h / 2.0) ** 2 / WINDOW_SPREAD
    l1, l2 = min(max(tr + dd, lo), hi), min(max(tr - dd, lo), hi)
    th = 0.5 * math.atan2(2.0 * mxy, mxx - myy)
    ct, st = math.cos(th), math.sin(th)
    i1, i2 = 1.0 / (WINDOW_SPREAD * l1), 1.0 / (WINDOW_SPREAD * l2)
    A11, A22, A12 = i1 * ct * ct + i2 * st * st, i1 * st * st + i2 * ct * ct, (i1 - i2) * ct * st  # Sw^-1
    f = (1.0 + WINDOW_SPREAD) / WINDOW_SPREAD
    cx, cy = xc, yc
    n, m = S.shape
    Px, PyT = _powers(xa, m), _powers_t(ya, n)
    for it in range(WINDOWED_EVALUATIONS + extra):
        # the window's exponent -e^T Sw^-1 e / 2 as a polynomial sum_{p,q} C[q][p] x^p y^q, evaluated on the
        # pixel grid by two small matrix products
        C = np.array(
            (
                (-0.5 * (A11 * cx * cx + 2.0 * A12 * cx * cy + A22 * cy * cy), A11 * cx + A12 * cy, -0.5 * A11),
                (A22 * cy + A12 * cx, -A12, 0.0),
                (-0.5 * A22, 0.0, 0.0),
            )
        )
        W = np.exp(np.dot(np.dot(PyT, C), Px))
        w00, w10, w01, w20, w11, w02 = _moments(S * W, xa, ya)
        if not w00 > 0:
            return None
        dx, dy = w10 / w00 - cx, w01 / w00 - cy
        cx += f * dx
        cy += f * dy
        if abs(cx - xc) > 1.0 or abs(cy - yc) > 1.0:
            return None
        if it >= WINDOWED_EVALUATIONS - 1 and math.hypot(dx, dy) * f < WINDOWED_TOLERANCE_PX:
            break
    # linearisation at the last evaluation point p
    px, py = cx - f * dx, cy - f * dy
    Mxx = w20 - 2 * px * w10 + px * px * w00
    Myy = w02 - 2 * py * w01 + py * py * w00
    Mxy = w11 - px * w01 - py * w10 + px * py * w00
    # J = w00 I - M2 Sw^-1 (not symmetric in general)
    j11 = w00 - (Mxx * A11 + Mxy * A12)
    j12 = -(Mxx * A12 + Mxy * A22)
    j21 = -(Mxy * A11 + Myy * A12)
    j22 = w00 - (Mxy * A12 + Myy * A22)
    # noise of f = sum w s e at the evaluation point, from the Gaussian forms of the window and the spot
    # (pixel sums of Gaussians of sigma >= 0.7 px equal their integrals to < 1e-4):
    #   read:  noise^2 sum w^2 e e^T       = noise^2 pi sqrt|Sw| Sw / 2
    #   shot:  gain sum w^2 s e e^T         = gain F sqrt(|P| / |Ss|) P,  P = (2 Sw^-1 + Ss^-1)^-1
    #   background: sum w e ~ 0 about the centre (a constant background error does not move it)
    sw11, sw22, sw12 = (
        WINDOW_SPREAD * (l1 * ct * ct + l2 * st * st),
        WINDOW_SPREAD * (l1 * st * st + l2 * ct * ct),
        WINDOW_SPREAD * (l1 - l2) * ct * st,
    )  # Sw
    det_w = sw11 * sw22 - sw12 * sw12
    c_read = noise * noise * math.pi * math.sqrt(max(det_w, 0.0)) / 2.0
    axx, ayy, axy = c_read * sw11, c_read * sw22, c_read * sw12
    if gain_shot > 0 and w00 > 0:
        # P = Ss * WINDOW_SPREAD / (WINDOW_SPREAD + 2) for Sw = WINDOW_SPREAD Ss; sqrt(|P|/|Ss|) = that factor
        fac = WINDOW_SPREAD / (WINDOW_SPREAD + 2.0)
        F_s = w00 * (1.0 + 1.0 / WINDOW_SPREAD)  # the spot's flux from the windowed one (Gaussian spot)
        c_shot = gain_shot * F_s * fac * fac
        axx += c_shot * sw11 / WINDOW_SPREAD
        ayy += c_shot * sw22 / WINDOW_SPREAD
        axy += c_shot * sw12 / WINDOW_SPREAD
    det = j11 * j22 - j12 * j21
    if not det > 0:
        return None
    k11, k12, k21, k22 = j22 / det, -j12 / det, -j21 / det, j11 / det  # J^-1
    # C = K A K^T
    t11 = k11 * axx + k12 * axy
    t12 = k11 * axy + k12 * ayy
    t21 = k21 * axx + k22 * axy
    t22 = k21 * axy + k22 * ayy
    cov = (t11 * k11 + t12 * k12, t11 * k21 + t12 * k22, t21 * k21 + t22 * k22)
    return cx, cy, cov
