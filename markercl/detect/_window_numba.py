"""Detection's compiled kernels (numba, optional): one window of a grey image segmented and measured in
one call, and the grey 8-bit image statistics.

:func:`segment_window` does for the common window what
:func:`markercl.detect.segment._segment_window` does in Python: the pixels above the threshold,
their 8-connected component (when they form exactly one), the filter on its area, its centroid
window's half-size (:func:`~markercl.detect.segment._window_half`), the background-subtracted
centroid and its covariance in that window (:func:`markercl.detect.centroid._measure_one`: the
ring background of :func:`markercl.detect.background.fit_background`, the plain moments, the
robust moments of a large window, the Gaussian-windowed centroid), measured again in a re-centred
window as :func:`~markercl.detect.segment._measure_centred` does. The caller judges the
measurement (:func:`~markercl.detect.segment._finish`, in Python: shape filters, sharp-spot
search, the result).

Every window it does not handle the same way is handed back (:data:`FALLBACK`) and measured by
the Python code, which stays the reference: more than one component, one too large, a clipped
(saturated) pixel in the component or in its centroid window, an outlier on the background ring
(the robust ring fit), a window with no light above its background. The decisions are the Python
code's; the numbers agree with it to rounding (the sums run in another order than numpy's BLAS
products, and ``exp`` is libm's, not numpy's): ``tests/test_detect_numba.py`` holds the two
together on seeded windows.

:func:`grey_u8_levels` is :func:`markercl.detect.stats._grey_u8_levels` (the background and noise
of the sampled rows of a grey 8-bit frame: three histograms and their median scans) in one pass:
the histograms are counts and the scans the same operations in the same order, so its results
are the Python code's bit for bit.

Importing this module needs numba (the ``fast`` extra); compiled code is cached on disk
(:mod:`markercl.detect._kernels` loads it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}

#: what :func:`segment_window` did with the window (``out[0]``)
EMPTY, TOO_SMALL, MEASURED, FALLBACK = 0, 1, 2, 3
#: length of :func:`segment_window`'s output
OUT = 21
#: the parameters array: its entries' positions
(
    P_BACKGROUND,
    P_NOISE,
    P_SATURATION,
    P_GAIN,
    P_MIN_AREA,
    P_MAX_AREA,
    P_MAX_EXTENT,
    P_MIN_WINDOW,
    P_WINDOW_SIGMAS,
    P_WINDOWED,
    P_MODEL,
    P_GAP,
    P_ROBUST_HALF,
    P_ROBUST_EVALS,
    P_WINDOW_SPREAD,
    P_WINDOWED_EVALS,
    P_WINDOWED_TOL,
) = range(17)
N_PARAMS = 17
#: background models (``P_MODEL``)
MODEL_CONSTANT, MODEL_PLANE, MODEL_AUTO = 0, 1, 2


@njit(**_JIT)
def _round(x):
    """Python's ``round`` of a float to an int: halves to even."""
    r = math.floor(x)
    d = x - r
    if d > 0.5 or (d == 0.5 and r % 2.0 == 1.0):
        r += 1.0
    return int(r)


@njit(**_JIT)
def _p(n):
    """``sum_{x=1}^{n} x^p``, ``p = 1..3`` (:func:`markercl.detect.moments._psum`'s ``P``)."""
    if n >= 0:
        s1 = n * (n + 1) / 2.0
        return s1, n * (n + 1) * (2 * n + 1) / 6.0, s1 * s1
    m = -n - 1
    s1 = m * (m + 1) / 2.0
    return s1, -(m * (m + 1) * (2 * m + 1) / 6.0), s1 * s1


@njit(**_JIT)
def _psum(a, b):
    """``sum_{x=a}^{b} x^p`` for ``p = 0..3`` (:func:`markercl.detect.moments._psum`)."""
    h0, h1, h2 = _p(b)
    l0, l1, l2 = _p(a - 1)
    return float(b - a + 1), h0 - l0, h1 - l1, h2 - l2


@njit(**_JIT)
def _inv3(a, b, c, d, e, f):
    """Inverse of the symmetric ``[[a, b, c], [b, d, e], [c, e, f]]`` (:func:`markercl.detect.moments._inv3`):
    its six entries and whether it is regular."""
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    if not abs(det) > 1e-12 * max(abs(a * d * f), 1e-300):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    D = a * f - c * c
    E = b * c - a * e
    F = a * d - b * b
    return True, A / det, B / det, C / det, D / det, E / det, F / det


@njit(**_JIT)
def _moments(S, xa, ya):
    """``sum S``, ``sum S x``, ``sum S y``, ``sum S x^2``, ``sum S x y``, ``sum S y^2`` of ``S``, whose first
    pixel is at ``(xa, ya)`` (:func:`markercl.detect.moments._moments`)."""
    n, m = S.shape
    m00 = m10 = m01 = m20 = m11 = m02 = 0.0
    for i in range(n):
        r0 = r1 = r2 = 0.0
        for j in range(m):
            x = float(xa + j)
            s = S[i, j]
            r0 += s
            r1 += s * x
            r2 += s * (x * x)
        y = float(ya + i)
        m00 += r0
        m10 += r1
        m20 += r2
        m01 += y * r0
        m11 += y * r1
        m02 += (y * y) * r0
    return m00, m10, m01, m20, m11, m02


@njit(**_JIT)
def _background(Gb, bxa, bya, noise, level, model):
    """The ring background of :func:`markercl.detect.background.fit_background`: ``ok`` (False where the
    ring has an outlier: the Python code's robust fit), ``(b0, bx, by)``, whether a plane was kept, its
    inverse normal matrix's six entries and the number of ring pixels."""
    n, m = Gb.shape
    r0 = r1 = r2 = 0.0
    sx = sy = sxx = syy = sxy = 0.0
    k = 0
    ring_max = -math.inf
    for i in range(n):
        y = float(bya + i)
        step = 1 if i == 0 or i == n - 1 else m - 1
        j = 0
        while j < m:
            x = float(bxa + j)
            g = Gb[i, j]
            r0 += g
            r1 += g * x
            r2 += g * y
            if g > ring_max:
                ring_max = g
            sx += x
            sy += y
            sxx += x * x
            syy += y * y
            sxy += x * y
            k += 1
            j += step
    nk = float(k)
    zero6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if ring_max - r0 / nk > 5.0 * noise + 0.25 * (ring_max - level):
        return False, (0.0, 0.0, 0.0), False, zero6, nk
    regular, i00, i01, i02, i11, i12, i22 = _inv3(nk, sx, sy, sxx, sxy, syy)
    if model != MODEL_CONSTANT and regular:
        s0 = i00 * r0 + i01 * r1 + i02 * r2
        s1 = i01 * r0 + i11 * r1 + i12 * r2
        s2 = i02 * r0 + i12 * r1 + i22 * r2
        use = model == MODEL_PLANE
        if not use:
            det = i11 * i22 - i12 * i12
            if det > 0:
                chi2 = (i22 * s1**2 - 2 * i12 * s1 * s2 + i11 * s2**2) / det / noise**2
                use = chi2 > 9.0
        if use:
            return True, (s0, s1, s2), True, (i00, i01, i02, i11, i12, i22), nk
    return True, (r0 / nk, 0.0, 0.0), False, zero6, nk


@njit(**_JIT)
def _windowed(S, xa, ya, xc, yc, mxx, myy, mxy, h, noise, gain_shot, evals, first, spread, tol):
    """:func:`markercl.detect.centroid._windowed` (``evals`` evaluations at most, stopping from evaluation
    ``first`` on when a step is below ``tol``): ``ok``, ``xc``, ``yc``, ``(cxx, cxy, cyy)``."""
    tr, dd = 0.5 * (mxx + myy), math.hypot(0.5 * (mxx - myy), mxy)
    lo, hi = 0.25, (h / 2.0) ** 2 / spread
    l1, l2 = min(max(tr + dd, lo), hi), min(max(tr - dd, lo), hi)
    th = 0.5 * math.atan2(2.0 * mxy, mxx - myy)
    ct, st = math.cos(th), math.sin(th)
    i1, i2 = 1.0 / (spread * l1), 1.0 / (spread * l2)
    A11, A22, A12 = i1 * ct * ct + i2 * st * st, i1 * st * st + i2 * ct * ct, (i1 - i2) * ct * st
    f = (1.0 + spread) / spread
    cx, cy = xc, yc
    n, m = S.shape
    SW = np.empty((n, m))  # the window-weighted signal S * W of each evaluation
    w00 = w10 = w01 = w20 = w11 = w02 = 0.0
    dx = dy = 0.0
    for it in range(evals):
        c00 = -0.5 * (A11 * cx * cx + 2.0 * A12 * cx * cy + A22 * cy * cy)
        c01 = A11 * cx + A12 * cy
        c02 = -0.5 * A11
        c10 = A22 * cy + A12 * cx
        c11 = -A12
        c20 = -0.5 * A22
        for i in range(n):  # the window's exponent -e^T Sw^-1 e / 2, a quadratic in x and y
            y = float(ya + i)
            e0 = c00 + c10 * y + c20 * (y * y)
            e1 = c01 + c11 * y
            for j in range(m):
                x = float(xa + j)
                SW[i, j] = S[i, j] * math.exp(e0 + e1 * x + c02 * (x * x))
        w00, w10, w01, w20, w11, w02 = _moments(SW, xa, ya)
        if not w00 > 0:
            return False, 0.0, 0.0, (0.0, 0.0, 0.0)
        dx, dy = w10 / w00 - cx, w01 / w00 - cy
        cx += f * dx
        cy += f * dy
        if abs(cx - xc) > 1.0 or abs(cy - yc) > 1.0:
            return False, 0.0, 0.0, (0.0, 0.0, 0.0)
        if it >= first and math.hypot(dx, dy) * f < tol:
            break
    px, py = cx - f * dx, cy - f * dy
    Mxx = w20 - 2 * px * w10 + px * px * w00
    Myy = w02 - 2 * py * w01 + py * py * w00
    Mxy = w11 - px * w01 - py * w10 + px * py * w00
    j11 = w00 - (Mxx * A11 + Mxy * A12)
    j12 = -(Mxx * A12 + Mxy * A22)
    j21 = -(Mxy * A11 + Myy * A12)
    j22 = w00 - (Mxy * A12 + Myy * A22)
    sw11 = spread * (l1 * ct * ct + l2 * st * st)
    sw22 = spread * (l1 * st * st + l2 * ct * ct)
    sw12 = spread * (l1 - l2) * ct * st
    det_w = sw11 * sw22 - sw12 * sw12
    c_read = noise * noise * math.pi * math.sqrt(max(det_w, 0.0)) / 2.0
    axx, ayy, axy = c_read * sw11, c_read * sw22, c_read * sw12
    if gain_shot > 0 and w00 > 0:
        fac = spread / (spread + 2.0)
        F_s = w00 * (1.0 + 1.0 / spread)
        c_shot = gain_shot * F_s * fac * fac
        axx += c_shot * sw11 / spread
        ayy += c_shot * sw22 / spread
        axy += c_shot * sw12 / spread
    det = j11 * j22 - j12 * j21
    if not det > 0:
        return False, 0.0, 0.0, (0.0, 0.0, 0.0)
    k11, k12, k21, k22 = j22 / det, -j12 / det, -j21 / det, j11 / det
    t11 = k11 * axx + k12 * axy
    t12 = k11 * axy + k12 * ayy
    t21 = k21 * axx + k22 * axy
    t22 = k21 * axy + k22 * ayy
    return True, cx, cy, (t11 * k11 + t12 * k12, t11 * k21 + t12 * k22, t21 * k21 + t22 * k22)


@njit(**_JIT)
def _measure(image, oy, ox, Hv, Wv, ci, cj, h, p, out):
    """:func:`markercl.detect.centroid._measure_one` in the ``(Hv, Wv)`` view at ``(oy, ox)`` of a grey
    image, into ``out[8:21]``: 1 measured, 0 no signal (the Python code's ``None``), -1 not handled here
    (a clipped pixel, a ring outlier)."""
    i0, i1 = max(ci - h, 0), min(ci + h + 1, Hv)
    j0, j1 = max(cj - h, 0), min(cj + h + 1, Wv)
    n, m = i1 - i0, j1 - j0
    if n < 3 or m < 3:
        return 0
    hb = h + int(p[P_GAP])
    bi0, bi1 = max(ci - hb, 0), min(ci + hb + 1, Hv)
    bj0, bj1 = max(cj - hb, 0), min(cj + hb + 1, Wv)
    at_edge = n != 2 * h + 1 or m != 2 * h + 1
    xa, xb, ya, yb = j0 - cj, j1 - 1 - cj, i0 - ci, i1 - 1 - ci
    Gb = image[oy + bi0 : oy + bi1, ox + bj0 : ox + bj1].astype(np.float64)
    G = Gb[i0 - bi0 : i1 - bi0, j0 - bj0 : j1 - bj0]
    g_max = -math.inf
    for i in range(n):
        for j in range(m):
            if G[i, j] > g_max:
                g_max = G[i, j]
    if g_max >= p[P_SATURATION]:
        return -1
    noise = p[P_NOISE]
    M00, M10, M01, M20, M11, M02 = _moments(G, xa, ya)
    X0, X1, X2, X3 = _psum(xa, xb)
    Y0, Y1, Y2, Y3 = _psum(ya, yb)
    G00, G10, G01, G20, G11, G02 = X0 * Y0, X1 * Y0, X0 * Y1, X2 * Y0, X1 * Y1, X0 * Y2
    G30, G21, G12, G03 = X3 * Y0, X2 * Y1, X1 * Y2, X0 * Y3
    ok, beta, plane, Ni, n_ring = _background(Gb, bj0 - cj, bi0 - ci, noise, p[P_BACKGROUND], int(p[P_MODEL]))
    if not ok:
        return -1
    b0, bx, by = beta
    F = M00 - (b0 * G00 + bx * G10 + by * G01)
    if not F > 0:
        return 0
    Sx = M10 - (b0 * G10 + bx * G20 + by * G11)
    Sy = M01 - (b0 * G01 + bx * G11 + by * G02)
    Sxx = M20 - (b0 * G20 + bx * G30 + by * G21)
    Syy = M02 - (b0 * G02 + bx * G12 + by * G03)
    Sxy = M11 - (b0 * G11 + bx * G21 + by * G12)
    xc, yc = Sx / F, Sy / F
    mxx, myy, mxy = Sxx / F - xc * xc, Syy / F - yc * yc, Sxy / F - xc * yc
    peak = g_max - (b0 + bx * xc + by * yc)
    tr, dd = 0.5 * (mxx + myy), math.hypot(0.5 * (mxx - myy), mxy)
    robust = h > p[P_ROBUST_HALF] or tr - dd < 0.1
    windowed = p[P_WINDOWED] > 0
    gain_shot = p[P_GAIN]
    got = False
    cov = (0.0, 0.0, 0.0)
    if windowed or robust:
        S = np.empty((n, m))
        for i in range(n):
            y = float(ya + i)
            for j in range(m):
                S[i, j] = G[i, j] - ((b0 + bx * float(xa + j)) + by * y)
        if robust:
            level = max(3.0 * noise, 0.1 * peak)
            Sm = np.where(S > level, S, 0.0)
            r00, r10, r01, r20, r11, r02 = _moments(Sm, xa, ya)
            if r00 > 0:
                xs, ys = r10 / r00, r01 / r00
                mxx, myy, mxy = r20 / r00 - xs * xs, r02 / r00 - ys * ys, r11 / r00 - xs * ys
                if windowed:
                    xc, yc = xs, ys
        if windowed:
            first = int(p[P_WINDOWED_EVALS])
            evals = first + (int(p[P_ROBUST_EVALS]) if robust else 0)
            got, wx, wy, wcov = _windowed(
                S,
                xa,
                ya,
                xc,
                yc,
                mxx,
                myy,
                mxy,
                h,
                noise,
                gain_shot,
                evals,
                first - 1,
                p[P_WINDOW_SPREAD],
                p[P_WINDOWED_TOL],
            )
            if got:
                xc, yc, cov = wx, wy, wcov
    if not got:
        n2 = noise * noise
        gsh = gain_shot * F
        dxx = G20 - 2 * xc * G10 + xc * xc * G00
        dyy = G02 - 2 * yc * G01 + yc * yc * G00
        dxy = G11 - xc * G01 - yc * G10 + xc * yc * G00
        cxx = n2 * dxx + gsh * mxx
        cyy = n2 * dyy + gsh * myy
        cxy = n2 * dxy + gsh * mxy
        q0x, q0y = G10 - xc * G00, G01 - yc * G00
        if not plane:
            cxx += n2 * q0x**2 / n_ring
            cyy += n2 * q0y**2 / n_ring
            cxy += n2 * q0x * q0y / n_ring
        else:
            qx = (q0x, G20 - xc * G10, G11 - xc * G01)
            qy = (q0y, G11 - yc * G10, G02 - yc * G01)
            i00, i01, i02, i11, i12, i22 = Ni
            N = ((i00, i01, i02), (i01, i11, i12), (i02, i12, i22))
            for a in range(3):
                for b in range(3):
                    cxx += n2 * qx[a] * N[a][b] * qx[b]
                    cyy += n2 * qy[a] * N[a][b] * qy[b]
                    cxy += n2 * qx[a] * N[a][b] * qy[b]
        inv_f2 = 1.0 / (F * F)
        cov = (cxx * inv_f2, cxy * inv_f2, cyy * inv_f2)
    out[8] = cj + xc
    out[9] = ci + yc
    out[10], out[11], out[12] = cov
    out[13] = F
    out[14] = peak
    out[15], out[16], out[17] = mxx, myy, mxy
    out[18] = 1.0 if at_edge else 0.0
    out[19] = b0 + bx * xc + by * yc
    out[20] = F / (noise * math.sqrt(n * m)) if noise > 0 else math.inf
    return 1


@njit(**_JIT)
def segment_window(
    image: np.ndarray, oy: int, ox: int, Hv: int, Wv: int, y0: int, y1: int, x0: int, x1: int, thr: float, p: np.ndarray
) -> np.ndarray:
    """The window ``[y0, y1) x [x0, x1)`` of the view ``image[oy : oy + Hv, ox : ox + Wv]`` of a grey
    image (module docstring; the whole image, C-contiguous, and the view's origin are passed, so that
    a region of interest needs no other compiled version): ``(OUT,)`` float64, in view pixels.

    ``out[0]``: :data:`EMPTY` (no pixel above ``thr``), :data:`TOO_SMALL` (one component of fewer than
    ``min_area`` pixels), :data:`MEASURED`, or :data:`FALLBACK` (the Python code must do the window).
    ``out[1:8]``: the component's centroid ``(u, v)``, its box ``(left, top, w, h)`` (view pixels)
    and area; ``out[8:21]`` the measurement: ``u, v, cxx, cxy, cyy, flux, peak, mxx, myy, mxy,
    at_edge, background, snr``. ``p``: the parameters (``P_*``)."""
    out = np.zeros(OUT)
    n, m = y1 - y0, x1 - x0
    mask = np.zeros((n, m), dtype=np.uint8)
    nfg = 0
    fi = fj = -1
    for i in range(n):
        for j in range(m):
            if image[oy + y0 + i, ox + x0 + j] > thr:
                mask[i, j] = 1
                nfg += 1
                if fi < 0:
                    fi, fj = i, j
    if nfg == 0:
        return out  # EMPTY
    # the 8-connected component of the first pixel above the threshold (cv2's label 1): all of them?
    stack = np.empty(nfg, dtype=np.int64)
    stack[0] = fi * m + fj
    mask[fi, fj] = 2
    top, left, bottom, right = fi, fj, fi, fj
    sx = sy = 0
    pk = -math.inf
    ns, seen = 1, 0
    while ns > 0:
        ns -= 1
        q = stack[ns]
        i, j = q // m, q % m
        seen += 1
        sx += j
        sy += i
        v = float(image[oy + y0 + i, ox + x0 + j])
        if v > pk:
            pk = v
        top, bottom, left, right = min(top, i), max(bottom, i), min(left, j), max(right, j)
        for di in range(-1, 2):
            ii = i + di
            if ii < 0 or ii >= n:
                continue
            for dj in range(-1, 2):
                jj = j + dj
                if jj < 0 or jj >= m or mask[ii, jj] != 1:
                    continue
                mask[ii, jj] = 2
                stack[ns] = ii * m + jj
                ns += 1
    if seen != nfg:
        out[0] = FALLBACK  # several components: the Python code labels them
        return out
    area = nfg
    w, hgt = right - left + 1, bottom - top + 1
    bu, bv = x0 + sx / float(area), y0 + sy / float(area)
    out[1], out[2] = bu, bv
    out[3], out[4], out[5], out[6], out[7] = x0 + left, y0 + top, w, hgt, area
    if area < p[P_MIN_AREA]:
        out[0] = TOO_SMALL
        return out
    ext = max(w, hgt)
    if area > p[P_MAX_AREA] or ext > p[P_MAX_EXTENT] or pk >= p[P_SATURATION]:
        out[0] = FALLBACK  # a lamp (the sharp-spot search), or a clipped plateau
        return out
    # the centroid window's half-size (segment._window_half)
    t_rel = thr - p[P_BACKGROUND]
    if not (t_rel > 0 and p[P_NOISE] > 0):
        out[0] = FALLBACK  # a threshold at the background, or no noise: the Python code's divisions say what
        return out
    pk = pk - p[P_BACKGROUND]
    if pk > 1.5 * t_rel:
        lr = math.log(pk / t_rel)
        s_est = max(math.sqrt(area / (2.0 * math.pi * lr)), 0.5 * (ext - 1) / math.sqrt(2.0 * lr))
    else:
        s_est = 0.5 * ext
    half = max(int(p[P_MIN_WINDOW]), (ext + 1) // 2, int(math.ceil(p[P_WINDOW_SIGMAS] * s_est)))
    half = min(half, int(p[P_MAX_EXTENT]))
    # segment._measure_centred
    ci, cj = _round(bv), _round(bu)
    got = _measure(image, oy, ox, Hv, Wv, ci, cj, half, p, out)
    if got <= 0:
        out[0] = FALLBACK
        return out
    ci2, cj2 = _round(out[9]), _round(out[8])
    if 1 < max(abs(ci2 - ci), abs(cj2 - cj)) <= half:
        keep = out[8:21].copy()
        got = _measure(image, oy, ox, Hv, Wv, ci2, cj2, half, p, out)
        if got < 0:
            out[0] = FALLBACK
            return out
        if got == 0:
            out[8:21] = keep
    out[0] = MEASURED
    return out


@njit(**_JIT)
def _quantile(hist, total, p, first_half_width):
    """:func:`markercl.detect.stats._hist_quantile` (the same operations in the same order)."""
    target = p * total
    acc = 0.0
    n = hist.size
    for i in range(n):
        h = hist[i]
        if acc + h >= target and h > 0:
            if i == 0 and first_half_width:
                return 0.5 * (target - acc) / h
            return i - 0.5 + (target - acc) / h
        acc += h
    return float(n - 1)


@njit(**_JIT)
def grey_u8_levels(rows: np.ndarray, lag: int) -> tuple[float, float]:
    """``(background, noise)`` of the sampled ``rows`` (a row-strided view of a grey ``uint8`` frame):
    :func:`markercl.detect.stats._grey_u8_levels` of ``sub = rows[:, :-1]``, ``nbr = rows[:, 1:]``,
    ``far_a = rows[:, :W - lag]``, ``far_b = rows[:, lag:]``, bit for bit."""
    n, W = rows.shape
    h_sub = np.zeros(256, dtype=np.int64)
    h_near = np.zeros(256, dtype=np.int64)
    h_far = np.zeros(256, dtype=np.int64)
    for i in range(n):  # (signed: numba's int() of an unsigned value stays unsigned, and a - b would wrap)
        row = rows[i]
        for j in range(W - 1):
            a = np.int64(row[j])
            h_sub[a] += 1
            h_near[abs(a - np.int64(row[j + 1]))] += 1
        for j in range(W - lag):
            h_far[abs(np.int64(row[j]) - np.int64(row[j + lag]))] += 1
    n_sub = float(n * (W - 1))
    sigma = 0.674490 * math.sqrt(2.0)
    # (counts as float64: exact, as cv2.calcHist's float32 counts are in the Python scan)
    bg = _quantile(h_sub.astype(np.float64), n_sub, 0.5, False) if n_sub else 0.0
    near = _quantile(h_near.astype(np.float64), n_sub, 0.5, True) / sigma
    far = _quantile(h_far.astype(np.float64), float(n * (W - lag)), 0.5, True) / sigma
    return bg, max(near, far)
