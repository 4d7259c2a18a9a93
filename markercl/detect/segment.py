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
   one or two pixels, :func:`_hot_fraction`), too wide, too elongated;
4. a component rejected as too large or too wide, or a compound one (a sharp
   core on a broader base), is searched for sharp spots (an LED in front of a
   lamp, an LED touching a reflection) with a high-pass
   (:func:`_sharp_spots`), whose components go through the same steps.

With numba installed (the ``fast`` extra), a window of a grey 8- or 16-bit frame first goes to the
compiled pass (:mod:`markercl.detect._window_numba`: steps 1 and 2 for a window with one component,
unclipped, with a clean background ring); every other window it hands back to the Python code
here, the reference. Step 3 on is Python for both (:func:`_finish`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from markercl.detect import _kernels
from markercl.detect import centroid as _centroid
from markercl.detect.background import BACKGROUND_GAP_PX
from markercl.detect.centroid import MIN_PLATEAU_PX, PLATEAU_BAND, _measure_one
from markercl.detect.config import DetectorConfig
from markercl.detect.limits import ImageLimits
from markercl.detect.stats import ImageStats

# peak * 2 pi s_major s_minor / flux: about 0.92 for one pixel-integrated Gaussian spot of sigma 1 px (1 at
# large sigma); above this a blob is a sharp core on a broader base and is searched for sharp spots
COMPOUND_PEAK_EXCESS = 1.4
SHARP_SIGMA_PX = 2.0  # high-pass of the sharp-spot search: image minus its Gaussian blur of this sigma
PLATEAU_FLANK_PX = 4  # the window of one of several touching plateaus reaches this far beyond it
SHARP_RECENTRE_PX = 2  # how far a sharp spot's centroid window may be moved onto its centroid
JPEG_BLOCK_PX = 8  # a JPEG's DCT block: compression rings within the blocks an edge crosses


@dataclass
class _Ctx:
    """What the per-component steps of :func:`markercl.detect.detect_blobs` share.

    ``found`` collects the accepted blobs (:func:`_component`'s tuples),
    ``rejected`` the ``(u, v, reason, detail)`` of the rejected ones (view
    pixels; ``detail`` says with the number that decided it); ``limits``
    the LED sizes allowed (:mod:`markercl.detect.limits`).
    """

    view: np.ndarray
    stats: ImageStats
    config: DetectorConfig
    thr: float
    gain: float
    found: list
    rejected: list
    limits: ImageLimits
    sharp_found: bool = False
    kernel: object | None = None  # the compiled window pass (_window_numba) when it applies, else None
    kparams: np.ndarray | None = None  # its parameters (_kernel_params)
    frame: np.ndarray | None = None  # for it: the whole image (C-contiguous) whose view ``view`` is
    origin: tuple = (0, 0)  # the view's first pixel in it (row, column)


def _window_kernel(image: np.ndarray, config: DetectorConfig):
    """The compiled window pass for ``image`` under ``config``, or None: a grey 8- or 16-bit image in
    one C-contiguous block (as decoders give), a centroid the pass computes (not ``contour``, which
    needs the labels), numba installed, and compiled kernels not switched off
    (:func:`markercl._compiled.set_compiled`)."""
    if (
        image.ndim != 2
        or image.dtype not in (np.uint8, np.uint16)
        or not image.flags.c_contiguous
        or config.centroid == "contour"
    ):
        return None
    return _kernels.active()


_MODEL_CODES = {"constant": 0, "plane": 1, "auto": 2}  # _window_numba.MODEL_*


def _kernel_params(ctx: _Ctx) -> np.ndarray:
    """The compiled window pass's parameters (``_window_numba.P_*``, in that order)."""
    c, st, lim = ctx.config, ctx.stats, ctx.limits
    return np.array(
        (
            st.background,
            st.noise,
            st.saturation_level,
            ctx.gain,
            c.min_area,
            lim.max_area,
            lim.max_extent_px,
            c.min_window_px,
            c.window_sigmas,
            1.0 if c.centroid == "windowed" else 0.0,
            _MODEL_CODES[c.background],
            BACKGROUND_GAP_PX,
            _centroid.ROBUST_MOMENTS_HALF_PX,
            _centroid.ROBUST_EVALUATIONS,
            _centroid.WINDOW_SPREAD,
            _centroid.WINDOWED_EVALUATIONS,
            _centroid.WINDOWED_TOLERANCE_PX,
        ),
        dtype=np.float64,
    )


def _from_kernel(ctx: _Ctx, o: list) -> None:
    """What :func:`_segment_window` does with a window the compiled pass did (``o``: its output as a
    list; ``_window_numba.segment_window``): the rejection of a too small component, or the
    measurement judged by :func:`_finish`."""
    code = o[0]
    if code == 0:  # EMPTY
        return
    bu, bv = o[1], o[2]
    left, top, w, hgt, area = int(o[3]), int(o[4]), int(o[5]), int(o[6]), int(o[7])
    if code == 1:  # TOO_SMALL
        ctx.rejected.append((bu, bv, "too_small", f"{area} px above the threshold < min_area {ctx.config.min_area}"))
        return
    r = dict(
        u=o[8],
        v=o[9],
        cov=(o[10], o[11], o[12]),
        flux=o[13],
        peak=o[14],
        mom=(o[15], o[16], o[17]),
        saturated=False,
        at_edge=o[18] > 0,
        background=o[19],
        color=None,
        snr=o[20],
        plateau=0,
    )
    _finish(ctx, r, None, (bu, bv), (top, top + hgt, left, left + w), area, sharp_search=True)


def _segment_window(ctx: _Ctx, y0: int, y1: int, x0: int, x1: int, owner: tuple | None = None) -> None:
    """Threshold the window ``[y0, y1) x [x0, x1)``, label it, and measure each component
    (:func:`_component`). ``owner = (glab, g, gr0, gc0)``: keep only the components whose first pixel
    lies in block group ``g`` of the block labels ``glab`` (whose origin is block ``(gr0, gc0)``)."""
    if ctx.kernel is not None and owner is None:
        Hv, Wv = ctx.view.shape
        oy, ox = ctx.origin
        o = ctx.kernel.segment_window(ctx.frame, oy, ox, Hv, Wv, y0, y1, x0, x1, ctx.thr, ctx.kparams).tolist()
        if o[0] != 3:  # not FALLBACK: done
            _from_kernel(ctx, o)
            return
    import cv2

    k = int(ctx.config.block)
    win = ctx.view[y0:y1, x0:x1]
    seg = win.max(axis=2) if win.ndim == 3 else win
    if seg.dtype == np.float64:
        seg = seg.astype(np.float32)
    ncomp, lab, st, cen = cv2.connectedComponentsWithStats(cv2.compare(seg, ctx.thr, cv2.CMP_GT), connectivity=8)
    st, cen = st.tolist(), cen.tolist()  # Python numbers for the per-component steps (two calls per window)
    t_rel = ctx.thr - ctx.stats.background
    for f in range(1, ncomp):
        if owner is not None:
            glab, g, gr0, gc0 = owner
            left, top, w = st[f][0], st[f][1], st[f][2]
            jj = int(np.argmax(lab[top, left : left + w] == f))
            if glab[(y0 + top) // k - gr0, (x0 + left + jj) // k - gc0] != g:
                continue
        _component(ctx, seg, lab, st, cen, f, y0, x0, t_rel, sharp_search=True)


def _component(
    ctx: _Ctx,
    seg: np.ndarray,
    lab: np.ndarray,
    st: list,
    cen: list,
    f: int,
    y0: int,
    x0: int,
    t_rel: float,
    sharp_search: bool,
    background: str | None = None,
    parent: dict | None = None,
    on_lamp: bool = False,
) -> None:
    """Filter and measure component ``f`` of a labelled window at ``(y0, x0)``; append to ``ctx``.

    ``seg`` is the window's (grey or channel-maximum, or high-passed) image
    the component was thresholded on, ``lab``, ``st``, ``cen`` its labels and
    the labelling's statistics and centroids (``cv2.connectedComponentsWithStats``'s,
    the last two as lists), ``t_rel`` that threshold above the background.
    A component too large or too wide to be an LED spot (beyond
    ``ctx.limits``) is rejected and, if ``sharp_search``, searched for
    sharp spots on it (:func:`_sharp_spots`); so is one wider than a compact
    spot (a lamp), which stays a candidate unless sharp spots are found on an
    unsaturated one (an LED's clipped plateau may be wide, a defocused LED
    smooth; the choice tells them from lamps).
    ``background`` (``plane`` for the sharp spots found on a light)
    overrides the configured model and puts the background ring at the
    window's border; ``parent`` is the measurement of the light a sharp spot
    was found on, ``on_lamp`` says that light was wide (a lamp: the spot is
    then not taken for a fragment of a compact blob for being faint).
    """
    config, lim = ctx.config, ctx.limits
    left, top, w, hgt, area = st[f]
    bu, bv = cen[f]
    bu, bv = x0 + bu, y0 + bv
    box = (y0 + top, y0 + top + hgt, x0 + left, x0 + left + w)
    comp = (lab, f, top, left, hgt, w, y0, x0)
    if area < config.min_area:
        ctx.rejected.append((bu, bv, "too_small", f"{area} px above the threshold < min_area {config.min_area}"))
        return
    ext = max(w, hgt)
    if area > lim.max_area or ext > lim.max_extent_px:
        ctx.rejected.append(
            (bu, bv, "too_large", f"{area} px, {ext} px across > {lim.max_area} px, {lim.max_extent_px} px")
        )
        if sharp_search:
            _sharp_spots(ctx, *box)
        return
    patch = seg[top : top + hgt, left : left + w]
    if background is None and len(st) == 2:
        # the window's only component: no other pixel of its box is above the threshold, its box's peak is its own
        mine, pk_raw = None, float(np.maximum.reduce(patch, None))
    else:  # its own peak: the box may hold another light's pixels
        mine = lab[top : top + hgt, left : left + w] == f
        pk_raw = float(patch[mine].max())
    pk = pk_raw - (0.0 if background else ctx.stats.background)
    half = _window_half(area, ext, pk, t_rel, config, lim)
    cu, cv = bu, bv
    if background is None and pk_raw >= ctx.stats.saturation_level:
        # a clipped plateau: centre the window on it, not on the component (which may hold a halo's or
        # JPEG's ringing fragments on one side); two plateaus in one component are two lights touching
        if mine is None:
            mine = lab[top : top + hgt, left : left + w] == f
        plateaus = _plateaus(ctx, patch, mine, x0 + left, y0 + top)
        if len(plateaus) > 1:
            ctx.rejected.append(
                (bu, bv, "compound", f"{len(plateaus)} clipped plateaus in one blob: lights touching, split")
            )
            for k, (pu, pv, p_box, p_area) in enumerate(plateaus):
                gap = min(math.hypot(pu - qu, pv - qv) for i, (qu, qv, _, _) in enumerate(plateaus) if i != k)
                # a window just around this plateau and its flank (the other light's slope is the plane background)
                ext_k = max(p_box[1] - p_box[0], p_box[3] - p_box[2])
                half_k = max(int(config.min_window_px), min(half, int(0.5 * gap), (ext_k + 1) // 2 + PLATEAU_FLANK_PX))
                r = _measure_centred(ctx, pu, pv, half_k, None)
                _finish(ctx, r, comp, (pu, pv), p_box, p_area, sharp_search=False, on_lamp=on_lamp)
            if sharp_search:
                # the component may also hold an unclipped LED joined to the lights by their glow
                _sharp_spots(ctx, *box, on_lamp=False)
            return
        cu, cv = plateaus[0][0], plateaus[0][1]
        if plateaus[0][2] is not None:
            # the window just around the plateau's footprint (a light joined to it by faint glow stays out)
            half = max(
                int(config.min_window_px),
                min(half, _footprint_half(ctx, patch, mine, plateaus[0], x0 + left, y0 + top)),
            )
    r = _measure_centred(ctx, cu, cv, half, background)
    _finish(ctx, r, comp, (bu, bv), box, area, sharp_search, background, parent, on_lamp)


def _finish(
    ctx: _Ctx,
    r: dict | None,
    comp: tuple | None,
    at: tuple[float, float],
    box: tuple,
    area: int,
    sharp_search: bool,
    background: str | None = None,
    parent: dict | None = None,
    on_lamp: bool = False,
) -> None:
    """Judge the measurement ``r`` of a component (or of one plateau of it) and keep it in ``ctx.found``
    or say why not in ``ctx.rejected``: the tail of :func:`_component`, whose arguments these are
    (``comp = (lab, f, top, left, hgt, w, y0, x0)`` the labelled component, ``at`` its centroid,
    ``box = (y0, y1, x0, x1)`` and ``area`` its pixels, or the plateau's)."""
    config = ctx.config
    bu, bv = at
    if r is None:
        ctx.rejected.append((bu, bv, "no_signal", "no light above the local background"))
        return
    y_0, y_1, x_0, x_1 = box
    if not (x_0 - 1.5 <= r["u"] <= x_1 + 0.5 and y_0 - 1.5 <= r["v"] <= y_1 + 0.5):
        # the light in its window centres outside it: a piece (a halo's, JPEG's ringing) of a brighter light
        ctx.rejected.append(
            (bu, bv, "fragment", f"the light around it centres at ({r['u']:.1f}, {r['v']:.1f}), outside it")
        )
        return
    mxx, myy, mxy = r["mom"]
    tr, dd = 0.5 * (mxx + myy), math.hypot(0.5 * (mxx - myy), mxy)
    s_maj, s_min = math.sqrt(max(tr + dd, 0.0)), math.sqrt(max(tr - dd, 0.0))
    if r["snr"] < config.min_snr or not s_maj > 0:
        # too little light in the window to be measured (e.g. a noise bump found on a lamp's slope)
        ctx.rejected.append((r["u"], r["v"], "no_signal", f"SNR {r['snr']:.3g} < min_snr {config.min_snr:g}"))
        return
    verdict = _shape_verdict(ctx, r, s_maj, s_min)
    if verdict is None and parent is not None:
        verdict = _fragment_of_plateau(ctx, r, parent)
    if verdict is not None:
        why, detail = verdict
        ctx.rejected.append((r["u"], r["v"], why, detail))
        if why in ("too_wide", "elongated") and sharp_search:
            _sharp_spots(ctx, *box)
        return
    if sharp_search and r["saturated"] and s_min > 0.5 * config.max_spot_sigma_px:
        # a wide clipped plateau: an LED near the camera, or a lamp; look for LEDs in front of it too
        _sharp_spots(ctx, *box, parent=r)
    excess = r["peak"] * 2.0 * math.pi * s_maj * s_min / r["flux"]
    if sharp_search and not r["saturated"] and (excess > COMPOUND_PEAK_EXCESS or s_maj > config.max_spot_sigma_px):
        # a sharp core on a broader base (an LED touching a reflection or another light): its peak is
        # higher than a single spot of this flux and spread would have; or wider than a compact spot (a
        # lamp, a defocused LED): look for the sharp spots in it
        n_before = len(ctx.found)
        _sharp_spots(ctx, *box, on_lamp=s_maj > config.max_spot_sigma_px)
        if len(ctx.found) > n_before:
            ctx.rejected.append(
                (
                    r["u"],
                    r["v"],
                    "compound",
                    f"split into {len(ctx.found) - n_before} sharp spot(s): peak {excess:.2f} x that of one "
                    f"spot of its flux and spread (> {COMPOUND_PEAK_EXCESS:g}), spread {s_maj:.2f} px",
                )
            )
            return
    r["sharp"] = background is not None  # found by the sharp-spot search (measured after the blobs' own)
    r["on_lamp"] = on_lamp  # found on a wide light: not a fragment of a compact blob for being faint
    cuv = (math.nan, math.nan)
    if config.centroid == "contour":
        cuv = _contour_centroid(*comp, (bu, bv))
    ctx.found.append(
        (
            r,
            area,
            (box[2], box[0], box[3], box[1]),
            (bu, bv),
            cuv,
            s_maj,
            s_min,
            0.5 * math.atan2(2 * mxy, mxx - myy),
        )
    )


def _plateaus(ctx: _Ctx, patch: np.ndarray, mine: np.ndarray, px0: int, py0: int) -> list[tuple]:
    """The clipped plateaus of a component: connected sets of its pixels at 90 % of the way from the
    background to the saturation level or above (JPEG's ringing leaves a plateau whole at that level), of at
    least ``MIN_PLATEAU_PX``; ``(u, v, box, area)`` each, the largest first (the component's clipped
    pixels' centre when none is that large). ``patch`` is the component's box, ``mine`` its pixels, ``(px0,
    py0)`` the box's first pixel; the component has clipped pixels of its own (its box may hold another
    light's too: a glow curving round a clipped spot)."""
    import cv2

    st = ctx.stats
    hi = st.background + PLATEAU_BAND[1] * (st.saturation_level - st.background)
    on = ((patch >= hi) & mine).astype(np.uint8)
    n, lab, sts, cen = cv2.connectedComponentsWithStats(on, connectivity=8)
    out = []
    for k in range(1, n):
        left, top, w, h, area = sts[k].tolist()
        if area >= MIN_PLATEAU_PX:
            out.append((px0 + cen[k][0], py0 + cen[k][1], (py0 + top, py0 + top + h, px0 + left, px0 + left + w), area))
    if not out:
        ys, xs = np.nonzero((patch >= st.saturation_level) & mine)
        return [(px0 + float(xs.mean()), py0 + float(ys.mean()), None, int(ys.size))]
    return sorted(out, key=lambda t: -t[3])


def _footprint_half(ctx: _Ctx, patch: np.ndarray, mine: np.ndarray, plateau: tuple, px0: int, py0: int) -> int:
    """Half-size of a window that holds a clipped plateau's footprint and no more: the farthest pixel,
    from the plateau's centre, of the connected set of the component's pixels at or above
    ``PLATEAU_BAND[0]`` of the way from the background to the saturation level (the pixels
    :func:`~markercl.detect.centroid._plateau_centroid` counts) that holds the plateau, plus one pixel.
    A light joined to the plateau by glow fainter than that (a distractor a dozen pixels away, in one
    component with it) is left out of the window, where its pixels above ``PLATEAU_BAND[0]`` would
    pull the footprint's centre towards it. ``plateau = (u, v, box, area)`` from :func:`_plateaus`
    (``box`` in image rows and columns), ``patch``, ``mine``, ``(px0, py0)`` as there."""
    import cv2

    st = ctx.stats
    lo = st.background + PLATEAU_BAND[0] * (st.saturation_level - st.background)
    n, lab, sts, _ = cv2.connectedComponentsWithStats(((patch >= lo) & mine).astype(np.uint8), connectivity=8)
    pu, pv, (r0, r1, c0, c1), _ = plateau
    inside = lab[r0 - py0 : r1 - py0, c0 - px0 : c1 - px0]
    k = int(np.argmax(np.bincount(inside.ravel(), minlength=n)[1:])) + 1
    left, top, w, h = (int(x) for x in sts[k, :4])
    reach = max(pu - (px0 + left), px0 + left + w - 1 - pu, pv - (py0 + top), py0 + top + h - 1 - pv)
    return int(math.ceil(reach)) + 1


def _window_half(area: int, ext: int, pk: float, t_rel: float, config: DetectorConfig, lim: ImageLimits) -> int:
    """Half-size of the centroid window of a component of ``area`` pixels above the threshold, ``ext``
    pixels across, with its peak ``pk`` and the threshold ``t_rel`` above the background.

    The spot's spread from its area and peak (a Gaussian:
    ``area = 2 pi s^2 ln(peak / threshold)``) and of its major axis from its
    extent (an elongated spot needs the window along that axis); the window
    reaches ``window_sigmas`` of it, at least the component's half-extent and
    ``min_window_px``, at most the largest LED extent ``lim.max_extent_px``.
    """
    if pk > 1.5 * t_rel:
        lr = math.log(pk / t_rel)
        s_est = max(math.sqrt(area / (2.0 * math.pi * lr)), 0.5 * (ext - 1) / math.sqrt(2.0 * lr))
    else:
        s_est = 0.5 * ext
    half = max(int(config.min_window_px), (ext + 1) // 2, int(math.ceil(config.window_sigmas * s_est)))
    return min(half, int(lim.max_extent_px))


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
        # a sharp spot's window is not moved by more than its own size (it would slide onto a brighter
        # light beside it, measured better on its own)
        reach = half if background is None else min(half, SHARP_RECENTRE_PX)
        if 1 < max(abs(ci2 - ci), abs(cj2 - cj)) <= reach:
            r2 = _measure_one(ctx.view, ci2, cj2, half, ctx.stats, bgm, ctx.gain, method, gap)
            r = r2 if r2 is not None else r
    return r


def _shape_verdict(ctx: _Ctx, r: dict, s_maj: float, s_min: float) -> tuple[str, str] | None:
    """Why a measured blob is not an LED spot, and the number that decided it, or ``None``.

    ``too_sharp`` (a hot pixel: no optics spreads light so little), ``too_wide`` (beyond what the rig
    allows, ``ctx.limits.max_sigma_px``: along the major axis, or the minor one for a saturated spot,
    whose blooming widens it along the columns), ``elongated`` (``max_elongation``, when set).
    ``s_maj``, ``s_min``: the standard deviations of its intensity along its major and minor axes (px).
    """
    config, lim = ctx.config, ctx.limits
    if r["peak"] > 0.25 * r["flux"]:
        hot = _hot_fraction(ctx, r)
        if hot > config.hot_pixel_fraction:
            return "too_sharp", f"{hot:.0%} of the light around its peak in 2 pixels > {config.hot_pixel_fraction:.0%}"
    spread = s_min if r["saturated"] else s_maj
    if spread > lim.max_sigma_px:
        axis = "minor" if r["saturated"] else "major"
        return "too_wide", f"spread ({axis} axis) {spread:.2f} px > {lim.max_sigma_px:.3g} px"
    if config.max_elongation is not None and not r["saturated"] and s_maj > config.max_elongation * max(s_min, 1e-6):
        return "elongated", f"elongation {s_maj / max(s_min, 1e-6):.2f} > max_elongation {config.max_elongation:g}"
    return None


def _hot_fraction(ctx: _Ctx, r: dict) -> float:
    """The part of the blob's light in one or two pixels: the two brightest (background-subtracted) pixels
    of the 3 x 3 around the brightest, over the sum of the 3 x 3 (0 if it holds no light); a hot pixel
    (or two) when above ``hot_pixel_fraction``."""
    view = ctx.view
    Hv, Wv = view.shape[:2]
    i, j = int(round(r["v"])), int(round(r["u"]))
    P = view[max(i - 2, 0) : min(i + 3, Hv), max(j - 2, 0) : min(j + 3, Wv)]
    if P.size == 0:
        return 0.0
    if P.ndim == 3:
        P = P.max(axis=2)
    a = np.asarray(P, dtype=np.float64) - r["background"]
    k = int(np.argmax(a))
    pi, pj = divmod(k, a.shape[1])
    box = a[max(pi - 1, 0) : pi + 2, max(pj - 1, 0) : pj + 2].reshape(-1)
    tot = float(box.sum())
    if not tot > 0 or box.size < 2:
        return 0.0
    return float(np.sum(np.partition(box, box.size - 2)[-2:])) / tot


def _fragment_of_plateau(ctx: _Ctx, r: dict, parent: dict) -> tuple[str, str] | None:
    """A sharp spot found on a clipped plateau is a piece of it, not an LED in front of it, when it touches
    the plateau (a pixel next to its peak belongs to the plateau's connected clipped pixels; an LED that is
    clipped itself, beside the plateau, does not) or lies within a JPEG block (``JPEG_BLOCK_PX``) of the
    plateau's edge, where the high-pass and the compression's ringing make rims and bumps of one light.
    Not on a wide light (its minor spread beyond ``max_spot_sigma_px``: a lamp), where a clipped LED may
    touch the lamp's own plateau."""
    if not parent["saturated"]:
        return None
    mxx, myy, mxy = parent["mom"]
    if 0.5 * (mxx + myy) - math.hypot(0.5 * (mxx - myy), mxy) > ctx.config.max_spot_sigma_px**2:
        return None
    i, j = int(round(r["v"])), int(round(r["u"]))
    dist = math.hypot(r["u"] - parent["u"], r["v"] - parent["v"])
    edge = dist - math.sqrt(max(parent.get("plateau", 0), 1) / math.pi)
    if "_plateau" in parent:
        sat_lab, big, ya, xa = parent["_plateau"]
        n, m = sat_lab.shape
        P = sat_lab[max(i - 1 - ya, 0) : max(min(i + 2 - ya, n), 0), max(j - 1 - xa, 0) : max(min(j + 2 - xa, m), 0)]
        if big and P.size and np.any(P == big):
            return "fragment", f"touches the clipped plateau of the light at ({parent['u']:.1f}, {parent['v']:.1f})"
    if edge < JPEG_BLOCK_PX:
        return "fragment", (
            f"{edge:.1f} px from the edge of the clipped plateau at ({parent['u']:.1f}, {parent['v']:.1f}) "
            f"< {JPEG_BLOCK_PX} px"
        )
    return None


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


def _sharp_spots(
    ctx: _Ctx, y0: int, y1: int, x0: int, x1: int, parent: dict | None = None, on_lamp: bool = True
) -> None:
    """Sharp spots (LEDs) on a broad light (a lamp, a wide reflection) in the rectangle ``[y0, y1) x [x0, x1)``.

    High-pass ``D = I - blur(I, SHARP_SIGMA_PX)`` keeps most of a compact
    spot (``4/5`` of the peak of a ``sigma = 1 px`` spot) and little of a
    smooth light (``3 %`` of the peak of a ``sigma = 12 px`` lamp);
    components of ``D`` above ``k_sigma`` times the local noise (read +
    shot noise of the light) are measured on the original image with a
    plane background (the light's local slope; its curvature is even about
    the spot and does not move the centroid to first order). ``parent``: the
    measurement of a clipped light searched this way, whose rims are not spots
    (:func:`_fragment_of_plateau`); ``on_lamp``: the rectangle is a wide light
    (a lamp; ``False`` for a compound compact blob).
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
    st, cen = st.tolist(), cen.tolist()
    t_rel = max(cfg.k_sigma * stats.noise, t_abs, 1e-12 * stats.full_scale)
    if parent is not None and parent["saturated"] and ncomp > 1:
        # the parent's plateau: the largest connected set of clipped pixels in the rectangle
        n_sat, sat_lab, sat_st, _ = cv2.connectedComponentsWithStats(
            (g >= stats.saturation_level).astype(np.uint8), connectivity=8
        )
        big = 1 + int(np.argmax(sat_st[1:, cv2.CC_STAT_AREA])) if n_sat > 1 else 0
        parent = {**parent, "_plateau": (sat_lab, big, ya, xa)}
    for f in range(1, ncomp):
        ctx.sharp_found = True
        _component(
            ctx,
            D,
            lab,
            st,
            cen,
            f,
            ya,
            xa,
            t_rel,
            sharp_search=False,
            background="plane",
            parent=parent,
            on_lamp=on_lamp,
        )
