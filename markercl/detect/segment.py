"""Segmentation of the windows into components, and the filters that tell an LED from the rest.

The third and sixth stages of :func:`markercl.detect.detect_blobs`. Each
window (:mod:`markercl.detect.windows`) is thresholded and labelled
(:func:`_segment_window`); each component (:func:`_component`) is

1. filtered on its size (fewer than ``min_area`` pixels: noise or a hot
   pixel; beyond ``max_area`` / ``max_extent_px``: a lamp);
2. measured in a square window sized from its spread
   (:func:`_window_half`, :func:`_measure_centred`,
   :func:`markercl.detect.centroid._measure_one`);
3. judged by its shape (:func:`_shape_verdict`): a hot pixel (the light in
   one or two pixels, :func:`_is_hot`), too wide, too elongated;
4. a component rejected as too large or too wide, or a compound one (a sharp
   core on a broader base), is searched for sharp spots (an LED in front of a
   lamp, an LED touching a reflection) with a high-pass
   (:func:`_sharp_spots`), whose components go through the same steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from markercl.detect.background import BACKGROUND_GAP_PX
from markercl.detect.centroid import _measure_one
from markercl.detect.config import DetectorConfig
from markercl.detect.stats import ImageStats

# peak * 2 pi s_major s_minor / flux: about 0.92 for one pixel-integrated Gaussian spot of sigma 1 px (1 at
# large sigma); above this a blob is a sharp core on a broader base and is searched for sharp spots
COMPOUND_PEAK_EXCESS = 1.4
SHARP_SIGMA_PX = 2.0  # high-pass of the sharp-spot search: image minus its Gaussian blur of this sigma


@dataclass
class _Ctx:
    """What the per-component steps of :func:`markercl.detect.detect_blobs` share.

    ``found`` collects the accepted blobs (:func:`_component`'s tuples),
    ``rejected`` the ``(u, v, reason)`` of the rejected ones (view pixels).
    """

    view: np.ndarray
    stats: ImageStats
    config: DetectorConfig
    thr: float
    gain: float
    found: list
    rejected: list
    sharp_found: bool = False


def _segment_window(ctx: _Ctx, y0: int, y1: int, x0: int, x1: int, owner: tuple | None = None) -> None:
    """Threshold the window ``[y0, y1) x [x0, x1)``, label it, and measure each component
    (:func:`_component`). ``owner = (glab, g, gr0, gc0)``: keep only the components whose first pixel
    lies in block group ``g`` of the block labels ``glab`` (whose origin is block ``(gr0, gc0)``)."""
    import cv2

    k = int(ctx.config.block)
    win = ctx.view[y0:y1, x0:x1]
    seg = win.max(axis=2) if win.ndim == 3 else win
    if seg.dtype == np.float64:
        seg = seg.astype(np.float32)
    ncomp, lab, st, cen = cv2.connectedComponentsWithStats(cv2.compare(seg, ctx.thr, cv2.CMP_GT), connectivity=8)
    t_rel = ctx.thr - ctx.stats.background
    for f in range(1, ncomp):
        if owner is not None:
            glab, g, gr0, gc0 = owner
            left, top, w = int(st[f, 0]), int(st[f, 1]), int(st[f, 2])
            jj = int(np.argmax(lab[top, left : left + w] == f))
            if glab[(y0 + top) // k - gr0, (x0 + left + jj) // k - gc0] != g:
                continue
        _component(ctx, seg, lab, st, cen, f, y0, x0, t_rel, sharp_search=True)


def _component(
    ctx: _Ctx,
    seg: np.ndarray,
    lab: np.ndarray,
    st: np.ndarray,
    cen: np.ndarray,
    f: int,
    y0: int,
    x0: int,
    t_rel: float,
    sharp_search: bool,
    background: str | None = None,
) -> None:
    """Filter and measure component ``f`` of a labelled window at ``(y0, x0)``; append to ``ctx``.

    ``seg`` is the window's (grey or channel-maximum, or high-passed) image
    the component was thresholded on, ``t_rel`` that threshold above the
    background. A component too wide to be an LED spot (area, extent, or a
    spread beyond ``max_spot_sigma_px`` or ``max_elongation`` for an
    unsaturated spot) is rejected and, if ``sharp_search``, searched for
    sharp spots on it (:func:`_sharp_spots`). ``background`` (``plane`` for
    the sharp spots found on a light) overrides the configured model and puts
    the background ring at the window's border.
    """
    config = ctx.config
    left, top, w, hgt, area = st[f].tolist()
    bu, bv = cen[f].tolist()
    bu, bv = x0 + bu, y0 + bv
    box = (y0 + top, y0 + top + hgt, x0 + left, x0 + left + w)
    if area < config.min_area:
        ctx.rejected.append((bu, bv, "too_small"))
        return
    ext = max(w, hgt)
    if area > config.max_area or ext > config.max_extent_px:
        ctx.rejected.append((bu, bv, "too_large"))
        if sharp_search:
            _sharp_spots(ctx, *box)
        return
    pk = float(seg[top : top + hgt, left : left + w].max()) - (0.0 if background else ctx.stats.background)
    half = _window_half(area, ext, pk, t_rel, config)
    r = _measure_centred(ctx, bu, bv, half, background)
    if r is None:
        ctx.rejected.append((bu, bv, "no_signal"))
        return
    mxx, myy, mxy = r["mom"]
    tr, dd = 0.5 * (mxx + myy), math.hypot(0.5 * (mxx - myy), mxy)
    s_maj, s_min = math.sqrt(max(tr + dd, 0.0)), math.sqrt(max(tr - dd, 0.0))
    if r["snr"] < config.min_snr or not s_maj > 0:
        # too little light in the window to be measured (e.g. a noise bump found on a lamp's slope)
        ctx.rejected.append((r["u"], r["v"], "no_signal"))
        return
    why = _shape_verdict(ctx, r, s_maj, s_min)
    if why is not None:
        ctx.rejected.append((r["u"], r["v"], why))
        if why != "too_sharp" and sharp_search:
            _sharp_spots(ctx, *box)
        return
    if (
        sharp_search
        and not r["saturated"]
        and r["peak"] * 2.0 * math.pi * s_maj * s_min > COMPOUND_PEAK_EXCESS * r["flux"]
    ):
        # a sharp core on a broader base (an LED touching a reflection or another light): its peak is
        # higher than a single spot of this flux and spread would have; look for the sharp spots in it
        n_before = len(ctx.found)
        _sharp_spots(ctx, *box)
        if len(ctx.found) > n_before:
            ctx.rejected.append((r["u"], r["v"], "compound"))
            return
    cuv = (math.nan, math.nan)
    if config.centroid == "contour":
        cuv = _contour_centroid(lab, f, top, left, hgt, w, y0, x0, (bu, bv))
    ctx.found.append(
        (
            r,
            area,
            (x0 + left, y0 + top, x0 + left + w, y0 + top + hgt),
            (bu, bv),
            cuv,
            s_maj,
            s_min,
            0.5 * math.atan2(2 * mxy, mxx - myy),
        )
    )


def _window_half(area: int, ext: int, pk: float, t_rel: float, config: DetectorConfig) -> int:
    """Half-size of the centroid window of a component of ``area`` pixels above the threshold, ``ext``
    pixels across, with its peak ``pk`` and the threshold ``t_rel`` above the background.

    The spot's spread from its area and peak (a Gaussian:
    ``area = 2 pi s^2 ln(peak / threshold)``) and of its major axis from its
    extent (an elongated spot needs the window along that axis); the window
    reaches ``window_sigmas`` of it, at least the component's half-extent and
    ``min_window_px``, at most ``max_extent_px``.
    """
    if pk > 1.5 * t_rel:
        lr = math.log(pk / t_rel)
        s_est = max(math.sqrt(area / (2.0 * math.pi * lr)), 0.5 * (ext - 1) / math.sqrt(2.0 * lr))
    else:
        s_est = 0.5 * ext
    half = max(int(config.min_window_px), (ext + 1) // 2, int(math.ceil(config.window_sigmas * s_est)))
    return min(half, int(config.max_extent_px))


def _measure_centred(ctx: _Ctx, bu: float, bv: float, half: int, background: str | None) -> dict | None:
    """The centroid (:func:`~markercl.detect.centroid._measure_one`) in the window of half-size ``half``
    at the pixel nearest ``(bu, bv)``, measured again in a re-centred window when it lands more than a
    pixel from the window's centre (a window off by one pixel costs < 0.01 px of truncation bias at 3
    sigma). ``None`` if the window holds no signal."""
    config = ctx.config
    ci, cj = int(round(bv)), int(round(bu))
    method = "windowed" if config.centroid == "windowed" else "weighted"
    bgm = background or config.background
    gap = 0 if background else BACKGROUND_GAP_PX
    r = _measure_one(ctx.view, ci, cj, half, ctx.stats, bgm, ctx.gain, method, gap)
    if r is not None:
        ci2, cj2 = int(round(r["v"])), int(round(r["u"]))
        if 1 < max(abs(ci2 - ci), abs(cj2 - cj)) <= half:
            r2 = _measure_one(ctx.view, ci2, cj2, half, ctx.stats, bgm, ctx.gain, method, gap)
            r = r2 if r2 is not None else r
    return r


def _shape_verdict(ctx: _Ctx, r: dict, s_maj: float, s_min: float) -> str | None:
    """Why a measured blob is not an LED spot (``too_sharp``, ``too_wide``, ``elongated``), or ``None``.

    ``s_maj``, ``s_min``: the standard deviations of its intensity along its
    major and minor axes (px).
    """
    config = ctx.config
    if r["peak"] > 0.25 * r["flux"] and _is_hot(ctx, r, config):
        return "too_sharp"  # hot pixels (even two side by side, saturated): no optics spreads light so little
    if not r["saturated"]:
        if s_maj > config.max_spot_sigma_px:
            return "too_wide"
        if s_maj > config.max_elongation * max(s_min, 1e-6):
            return "elongated"
        return None
    if s_min > 0.5 * config.max_spot_sigma_px:
        # saturated and wide in every direction: a lamp, not an LED (a saturated LED's clipped plateau has
        # a spread of at most ~3 px even at 1000x full well; blooming widens it along the columns only)
        return "too_wide"
    return None


def _is_hot(ctx: _Ctx, r: dict, config: DetectorConfig) -> bool:
    """The blob's light is in one or two pixels: the two brightest (background-subtracted) pixels of
    the 3 x 3 around the brightest hold more than ``hot_pixel_fraction`` of it."""
    view = ctx.view
    Hv, Wv = view.shape[:2]
    i, j = int(round(r["v"])), int(round(r["u"]))
    P = view[max(i - 2, 0) : min(i + 3, Hv), max(j - 2, 0) : min(j + 3, Wv)]
    if P.size == 0:
        return False
    if P.ndim == 3:
        P = P.max(axis=2)
    a = np.asarray(P, dtype=np.float64) - r["background"]
    k = int(np.argmax(a))
    pi, pj = divmod(k, a.shape[1])
    box = a[max(pi - 1, 0) : pi + 2, max(pj - 1, 0) : pj + 2].reshape(-1)
    tot = float(box.sum())
    if not tot > 0 or box.size < 2:
        return False
    top2 = float(np.sum(np.partition(box, box.size - 2)[-2:]))
    return top2 > config.hot_pixel_fraction * tot


def _contour_centroid(
    lab: np.ndarray, f: int, top: int, left: int, hgt: int, w: int, y0: int, x0: int, fallback: tuple
) -> tuple[float, float]:
    """Centroid of component ``f``'s outer contour polygon (``centroid="contour"``, for comparison)."""
    import cv2

    comp = (lab[top : top + hgt, left : left + w] == f).astype(np.uint8)
    cs, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    mo = cv2.moments(max(cs, key=cv2.contourArea)) if cs else None
    if mo is not None and mo["m00"] > 0:
        return (x0 + left + mo["m10"] / mo["m00"], y0 + top + mo["m01"] / mo["m00"])
    return fallback


def _sharp_spots(ctx: _Ctx, y0: int, y1: int, x0: int, x1: int) -> None:
    """Sharp spots (LEDs) on a broad light (a lamp, a wide reflection) in the rectangle ``[y0, y1) x [x0, x1)``.

    High-pass ``D = I - blur(I, SHARP_SIGMA_PX)`` keeps most of a compact
    spot (``4/5`` of the peak of a ``sigma = 1 px`` spot) and little of a
    smooth light (``3 %`` of the peak of a ``sigma = 12 px`` lamp);
    components of ``D`` above ``k_sigma`` times the local noise (read +
    shot noise of the light) are measured on the original image with a
    plane background (the light's local slope; its curvature is even about
    the spot and does not move the centroid to first order).
    """
    import cv2

    cfg, stats = ctx.config, ctx.stats
    view = ctx.view
    Hv, Wv = view.shape[:2]
    m = int(math.ceil(3 * SHARP_SIGMA_PX)) + 2
    ya, yb, xa, xb = max(y0 - m, 0), min(y1 + m, Hv), max(x0 - m, 0), min(x1 + m, Wv)
    win = view[ya:yb, xa:xb]
    g = (win.max(axis=2) if win.ndim == 3 else win).astype(np.float32)
    blur = cv2.GaussianBlur(g, (0, 0), SHARP_SIGMA_PX)
    D = g - blur
    local = np.sqrt(stats.noise**2 + ctx.gain * np.maximum(blur - stats.background, 0.0))
    t_abs = max(cfg.min_contrast * stats.full_scale, 0.0)
    mask = ((D > cfg.k_sigma * local) & (D > t_abs)).astype(np.uint8)
    mask[: m - 1, :] = 0  # the frame's margin only carries the blur's edge effects
    ncomp, lab, st, cen = cv2.connectedComponentsWithStats(mask, connectivity=8)
    t_rel = max(cfg.k_sigma * stats.noise, t_abs, 1e-12 * stats.full_scale)
    for f in range(1, ncomp):
        ctx.sharp_found = True
        _component(ctx, D, lab, st, cen, f, ya, xa, t_rel, sharp_search=False, background="plane")
