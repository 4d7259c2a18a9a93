"""Bright blobs of one image: candidates for the LEDs, with sub-pixel centroids.

:func:`detect_blobs` runs the stages in order, each in its own module
(``docs/detection.md`` gives the algorithm and its measurements):

1. **Statistics** (:mod:`~markercl.detect.stats`): background, noise, full
   scale and threshold ``background + max(k_sigma * noise,
   min_contrast * full_scale)`` (or ``config.threshold``), from a sparse
   sub-sample of the frame.
2. **Windows** (:mod:`~markercl.detect.windows`): the maximum of each band
   of ``block`` rows (one read of the frame, no writes); the bright bands are
   cut at their dark columns into windows, or, where many bands are bright,
   the frame's bright ``block x block`` blocks are grouped into windows.
3. **Segmentation** (:mod:`~markercl.detect.segment`) of each window:
   threshold, connected components, filtered on area and extent against
   what an LED can be (:mod:`~markercl.detect.limits`: from the rigs when
   :func:`~markercl.detect.detect_pair` passes them, else the
   configuration's); a clipped plateau is measured where it is, two
   plateaus in one component are two lights.
4. **Centroid** (:mod:`~markercl.detect.centroid`) of each component in a
   square window centred on it, the local background fitted on a ring just
   outside it (:mod:`~markercl.detect.background`) and subtracted: the
   plain intensity-weighted centroid starts a Gaussian-windowed one (the
   fixed point of SExtractor's ``XWIN`` iteration), from the window's
   moments (:mod:`~markercl.detect.moments`); a clipped spot's centroid is
   the centre of its footprint (plateau and unclipped flank), its row from
   the columns that did not bloom when it is a blooming streak.
5. **Uncertainty**: each centroid's covariance, propagated from the noise
   model ``var(I_i) = noise^2 + gain * signal_i`` and the error of the
   fitted background.
6. **Shape filters** (:mod:`~markercl.detect.segment`) on the intensity
   second moments: hot pixels, too wide, too elongated; sharp spots (an LED
   in front of a lamp) are searched for on what is rejected as too large or
   too wide.

Then the fragments of one light (a bloomed or JPEG-ringed LED's pieces, its
broken halo) are merged into it (:func:`_merge_fragments`), and the accepted
blobs are ordered by flux and gathered into one
:class:`~markercl.detect.results.Blobs` (:func:`_assemble`); every rejection
keeps the number that decided it.

Colour images (BGR) are segmented on the per-pixel maximum over channels;
each blob's colour (background-subtracted flux per channel) is measured and
its centroid taken on the channels weighted by that colour (the matched
combination for that LED, so a red LED keeps the red channel's SNR).

With numba installed (the ``fast`` extra), a grey 8- or 16-bit frame's statistics and its common
windows (one unclipped component, a clean background ring) run compiled
(:mod:`markercl.detect._window_numba`): the same decisions, the numbers bit for bit or to
rounding (``docs/solve.md``, "The compiled kernels").

Pixel convention: raw pixels, OpenCV origin at the centre of the top-left
pixel (``docs/conventions.md``).

The names of the stages' modules that tests and scripts use are importable
from here too (``block_max``, ``bright_blocks``, ``image_statistics``,
``hue_from_bgr``, ``_bright_bands``, ``_many_bands``).
"""

from __future__ import annotations

import math

import numpy as np

from markercl.detect import windows as _windows
from markercl.detect.config import BACKGROUND_MODELS, CENTROID_METHODS, IDENTIFY_RULES, DetectorConfig
from markercl.detect.limits import ImageLimits, config_limits
from markercl.detect.results import REJECT_REASONS, Blobs, hue_from_bgr
from markercl.detect.roi import Roi
from markercl.detect.segment import _Ctx, _kernel_params, _segment_window, _sharp_spots, _window_kernel
from markercl.detect.stats import ImageStats, image_statistics
from markercl.detect.windows import _band_windows, _block_windows, _bright_bands, block_max, bright_blocks

__all__ = [
    "DetectorConfig",
    "Blobs",
    "detect_blobs",
    "image_statistics",
    "block_max",
    "bright_blocks",
    "hue_from_bgr",
    "ImageStats",
    "CENTROID_METHODS",
    "BACKGROUND_MODELS",
    "IDENTIFY_RULES",
    "REJECT_REASONS",
]

JPEG_MCU_PX = 16  # a JPEG's minimum coded unit with 4:2:0 chroma: how far from an edge compression rings

# above this fraction of bright bands (a bright scene, big lights) the windows are groups of bright blocks
# of the whole frame, below it cut from the few bright bands (the orchestration's choice; tests set it to 0
# to take the block path everywhere)
_GATHER_BANDS_FRACTION = _windows.GATHER_BANDS_FRACTION


_LAST_LIMITS: tuple = (None, None)  # (configuration, its limits): the last configuration detect_blobs saw


def _config_limits(config: DetectorConfig) -> ImageLimits:
    """:func:`~markercl.detect.limits.config_limits` of ``config``, kept for the last configuration object
    (a frozen one: its limits cannot change; checked by identity, not by hashing its forty fields; one
    tuple, rebound whole, so that threads detecting with different configurations never mix them up)."""
    global _LAST_LIMITS
    last = _LAST_LIMITS
    if last[0] is not config:
        last = _LAST_LIMITS = (config, config_limits(config))
    return last[1]


def _many_bands(bands: list, image: np.ndarray, config: DetectorConfig) -> bool:
    """More than ``_GATHER_BANDS_FRACTION`` of the bands are bright (a bright scene, big lights)."""
    return _windows._many_bands(bands, image, config, _GATHER_BANDS_FRACTION)


def detect_blobs(
    image: np.ndarray,
    config: DetectorConfig = DetectorConfig(),
    roi: Roi | None = None,
    limits: ImageLimits | None = None,
) -> Blobs:
    """All candidate LED blobs of one image (the module docstring gives the algorithm).

    Args:
        image: ``(H, W)`` grey or ``(H, W, 3)`` BGR, ``uint8``, ``uint16``
            or float (full scale 1.0). Non-finite float pixels count as 0.
        config: :class:`DetectorConfig`.
        roi: look only inside this rectangle (coordinates stay those of the
            full image).
        limits: the sizes an LED's image can have
            (:func:`markercl.detect.limits.image_limits`, from the rigs, as
            :func:`~markercl.detect.detect_pair` passes them); ``None``: the
            configuration's (``max_spot_sigma_px``, ``max_extent_px``,
            ``max_area``).

    Returns:
        :class:`Blobs`, brightest (largest flux) first, at most
        ``config.max_blobs``.
    """

    image = _check_image(image)
    H, W = image.shape[:2]
    if image.dtype.kind == "f" and not np.isfinite(image).all():
        image = np.nan_to_num(image, nan=0.0, posinf=0.0, neginf=0.0)
    if roi is not None:
        roi = roi.clip(W, H)
    if roi is None:
        view, ox, oy = image, 0, 0
    else:
        view, ox, oy = image[roi.y0 : roi.y1, roi.x0 : roi.x1], roi.x0, roi.y0
    color = view.ndim == 3
    k = int(config.block)
    stats, bands, flat = _bright_bands(view, config)
    thr = stats.threshold
    rejected: list = []  # (u, v, reason, detail) in view coordinates
    if not bands:
        return Blobs.empty((W, H), stats, roi, color=color)
    ctx = _Ctx(
        view=view,
        stats=stats,
        config=config,
        thr=thr,
        gain=0.0 if not config.full_well_e else stats.full_scale / float(config.full_well_e),
        found=[],
        rejected=rejected,
        limits=limits if limits is not None else _config_limits(config),
    )
    kernel = _window_kernel(image, config)
    if kernel is not None:  # the common window in one compiled call (segment._segment_window)
        ctx.kernel, ctx.kparams, ctx.frame, ctx.origin = kernel, _kernel_params(ctx), image, (oy, ox)
    if _many_bands(bands, view, config):  # a bright scene, big lights: windows from groups of bright blocks
        windows = _block_windows(view, thr, k)
    else:  # LEDs on a dark background: windows cut from the few bright bands, disjoint
        windows = _band_windows(flat, bands, thr, k, view.shape[2] if color else 1)
    for y0, y1, x0, x1, extent, owner in windows:
        if extent > ctx.limits.max_extent_px:
            # a lamp or a wide reflection: reject it, but look for sharp spots (an LED) on it
            rejected.append(
                (
                    0.5 * (x0 + x1 - 1),
                    0.5 * (y0 + y1 - 1),
                    "too_large",
                    f"{extent} px across > {ctx.limits.max_extent_px} px",
                )
            )
            _sharp_spots(ctx, y0, y1, x0, x1)
            continue
        _segment_window(ctx, y0, y1, x0, x1, owner)
    found = ctx.found
    if len(found) > 1 and ctx.sharp_found:
        found = _unique(found)
    if len(found) > 1:
        found = _merge_fragments(found, rejected, config)
    return _assemble(found, rejected, config, stats, (W, H), roi, ox, oy, color)


def _merge_fragments(found: list, rejected: list, config: DetectorConfig) -> list:
    """The pieces of one light are one blob: drop each blob that is a fragment of a brighter one.

    A blob is a fragment of a brighter blob when their spots overlap (centres closer than the sum of
    their spreads: two LED images are disjoint), when both are clipped and it lies inside the other's
    box (a piece of a blooming streak or of a plateau that JPEG broke up), or when it is much fainter (less than
    ``1 / flux_ratio_max^2`` of the flux: the two LEDs of a rig are alike) and lies within the brighter
    blob's reach: half its extent plus a JPEG MCU (``JPEG_MCU_PX``), where a bloomed or compressed LED
    rings and its halo breaks up. Sharp spots found on a light are not dropped for being faint (an LED
    in front of a lamp is much fainter than the lamp); they were checked against the light's plateau
    when found. Nothing is a fragment of a wide blob (spread beyond ``max_spot_sigma_px``: a lamp), in
    whose light an LED may stand.
    """
    # blobs measured on their own components first (brightest first), then the sharp spots found on lights
    order = sorted(range(len(found)), key=lambda i: (bool(found[i][0].get("sharp")), -found[i][0]["flux"]))
    kept: list = []
    faint = 1.0 / config.flux_ratio_max**2
    for i in order:
        r, s_maj = found[i][0], found[i][5]
        why = None
        for j in kept:
            q = found[j][0]
            if (found[j][6] if q["saturated"] else found[j][5]) > config.max_spot_sigma_px:
                continue  # a lamp (or an LED very near): what lies in its light may be an LED in front of it
            d = math.hypot(r["u"] - q["u"], r["v"] - q["v"])
            if d < s_maj + found[j][5]:
                why = (
                    f"{d:.1f} px from the blob at ({q['u']:.1f}, {q['v']:.1f}) "
                    f"< their spreads {s_maj + found[j][5]:.1f} px"
                )
                break
            x0, y0, x1, y1 = found[j][2]
            if r["saturated"] and q["saturated"] and x0 - 1 <= r["u"] <= x1 and y0 - 1 <= r["v"] <= y1:
                why = (
                    f"a clipped piece inside the clipped blob at ({q['u']:.1f}, {q['v']:.1f}) "
                    f"(its box {x0}-{x1 - 1} x {y0}-{y1 - 1}): a blooming streak or a plateau broken by JPEG"
                )
                break
            reach = 0.5 * max(x1 - x0, y1 - y0) + JPEG_MCU_PX
            if not r.get("on_lamp") and r["flux"] < faint * q["flux"] and d < reach:
                why = (
                    f"{r['flux'] / q['flux']:.3f} of the light of the blob at ({q['u']:.1f}, {q['v']:.1f}) "
                    f"(< {faint:.3g}), {d:.1f} px away (< {reach:.1f} px)"
                )
                break
        if why is None:
            kept.append(i)
        else:
            rejected.append((r["u"], r["v"], "fragment", why))
    return [found[i] for i in sorted(kept)]


def _unique(found: list) -> list:
    """The sharp-spot search of a lamp's rectangle may find a spot also found on its own: keep the spot's
    own measurement (of its component), else the first."""
    uniq = []
    for item in sorted(found, key=lambda it: bool(it[0].get("sharp"))):
        r = item[0]
        if all(abs(r["u"] - q[0]["u"]) > 1.5 or abs(r["v"] - q[0]["v"]) > 1.5 for q in uniq):
            uniq.append(item)
    return uniq


def _assemble(
    found: list,
    rejected: list,
    config: DetectorConfig,
    stats: ImageStats,
    image_size: tuple[int, int],
    roi: Roi | None,
    ox: int,
    oy: int,
    color: bool,
) -> Blobs:
    """The :class:`Blobs` of the accepted components ``found`` (brightest first, at most ``max_blobs``;
    the rest rejected as ``too_many``), in full-image pixels (``(ox, oy)`` the view's origin), with the
    covariances inflated for saturated spots and spots cut by the border, and floored."""
    W, H = image_size
    # order by flux (a stable sort: equal fluxes keep their order), cap
    kept = sorted(found, key=lambda item: -item[0]["flux"])
    for item in kept[config.max_blobs :]:
        rejected.append(
            (item[0]["u"], item[0]["v"], "too_many", f"beyond the {config.max_blobs} brightest (max_blobs)")
        )
    kept = kept[: config.max_blobs]
    rej_uv = np.array([(x[0] + ox, x[1] + oy) for x in rejected], dtype=np.float64).reshape(-1, 2)
    rej_reason = tuple(x[2] for x in rejected)
    rej_detail = tuple(x[3] for x in rejected)
    if not kept:
        return Blobs.empty((W, H), stats, roi, rej_uv, rej_reason, color=color, rejected_detail=rej_detail)
    method = config.centroid
    own_uv = method in ("weighted", "windowed")
    # one table of floats (u v flux peak background s_maj s_min angle area, the covariances' 4 entries),
    # one of integers (saturated at_edge bbox): two arrays, the fields their columns
    rows = []
    ints = []
    floor = config.min_sigma_px**2
    sat_scale = config.saturated_inflation
    for item in kept:
        r = item[0]
        u, v = (r["u"], r["v"]) if own_uv else (item[3] if method == "binary" else item[4])
        c0, c1, c2 = r["cov"]
        saturated, at_edge = r["saturated"], r["at_edge"]
        # saturated spots and spots cut by the image border: inflated; the floor for what the model does not know
        scale = (sat_scale if saturated else 1.0) * (100.0 if at_edge else 1.0)
        rows.append(
            (
                u + ox,
                v + oy,
                r["flux"],
                r["peak"],
                r["background"],
                item[5],
                item[6],
                item[7],
                c0 * scale + floor,
                c1 * scale,
                c1 * scale,
                c2 * scale + floor,
            )
        )
        x0, y0, x1, y1 = item[2]
        ints.append((saturated, at_edge, item[1], x0 + ox, y0 + oy, x1 + ox, y1 + oy))
    T = np.array(rows, dtype=np.float64)
    I = np.array(ints, dtype=np.int64)
    colour = np.array([item[0]["color"] for item in kept], dtype=np.float64) if color else None
    return Blobs(
        uv=T[:, 0:2],
        cov=T[:, 8:12].reshape(-1, 2, 2),
        flux=T[:, 2],
        peak=T[:, 3],
        area=I[:, 2],
        saturated=I[:, 0] > 0,
        at_edge=I[:, 1] > 0,
        sigma_px=T[:, 5:7],
        angle=T[:, 7],
        background=T[:, 4],
        bbox=I[:, 3:7],
        color_bgr=colour,
        stats=stats,
        image_size=(W, H),
        roi=roi,
        rejected_uv=rej_uv,
        rejected_reason=rej_reason,
        rejected_detail=rej_detail,
    )


def _check_image(image) -> np.ndarray:
    if (
        type(image) is np.ndarray
        and image.ndim == 2
        and image.dtype.char in "BHfd"
        and image.dtype.isnative
        and image.shape[0] >= 3
        and image.shape[1] >= 3
    ):
        return image  # the common case: a grey image as it comes from a decoder
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a numpy array, got {type(image).__name__}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ValueError(f"image must be (H, W) grey or (H, W, 3) BGR, got shape {image.shape}")
    if image.dtype.char not in "BHfd" or not image.dtype.isnative:  # uint8, uint16, float32, float64
        raise ValueError(f"image must be uint8, uint16, float32 or float64, got {image.dtype}")
    if image.shape[0] < 3 or image.shape[1] < 3:
        raise ValueError(f"image too small: {image.shape}")
    return image
