"""Bright blobs of one image: candidates for the LEDs, with sub-pixel centroids.

The algorithm (``docs/detection.md``) does one pass of cheap whole-frame
operations and then works only in small windows:

1. **Coarse pass** (:func:`_bright_bands`). The maximum of each band of
   ``block`` rows (one read of the frame, no writes), and the background
   level and noise from the histogram of a sparse sub-sample of the frame.
2. **Threshold**: ``config.threshold`` (image units), or automatically
   ``background + max(k_sigma * noise, min_contrast * full_scale)``. The
   bands above it are read again: each run of consecutive bright bands is
   cut at its dark columns into windows (:func:`_band_windows`). Where many
   bands are bright, the frame's ``block x block`` blocks above it
   (:func:`bright_blocks`) are grouped (8-connected) into windows instead.
3. **Segmentation** in each window: ``cv2.connectedComponentsWithStats`` on
   the thresholded window; components are filtered on area and extent
   (hot pixels are single pixels).
4. **Centroid** of each component in a square window centred on it, of
   half-size ``window_sigmas`` times the spot's spread (estimated from its
   area and peak) and at least its half-extent: the local background is
   fitted on a one-pixel ring just outside the window (a constant, or a
   plane where the ring shows a significant slope; outliers on the ring
   clipped) and subtracted; the intensity-weighted
   centroid of the window (negative values kept, so that noise does not bias
   it) starts a Gaussian-windowed intensity-weighted centroid (the fixed
   point of SExtractor's ``XWIN`` iteration), which down-weights the noisy
   wings (and the blooming trail of a saturated spot). The window is
   re-centred when the centroid lands more than a pixel away. Saturated
   spots (a pixel at the saturation level) are kept (their clipped plateau
   is symmetric, so the centroid stays unbiased), flagged, and get an
   inflated covariance.
5. **Uncertainty**: each centroid's covariance, propagated from the noise
   model ``var(I_i) = noise^2 + gain * signal_i`` (read and background noise
   measured from the image, shot noise from ``full_well_e``) and from the
   error of the fitted background (:func:`_measure_one`, :func:`_windowed`).
6. **Shape filters** on the intensity second moments (spread, elongation).
   A component too large or too wide for an LED (a lamp, a wide reflection)
   is rejected, and sharp spots on it (an LED in front of a lamp) are
   searched for with a high-pass (:func:`_sharp_spots`).

Colour images (BGR) are segmented on the per-pixel maximum over channels;
each blob's colour (background-subtracted flux per channel) is measured and
its centroid taken on the channels weighted by that colour (the matched
combination for that LED, so a red LED keeps the red channel's SNR).

Pixel convention: raw pixels, OpenCV origin at the centre of the top-left
pixel (``docs/conventions.md``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from markercl.detect.roi import Roi

__all__ = [
    "DetectorConfig",
    "Blobs",
    "detect_blobs",
    "image_statistics",
    "block_max",
    "bright_blocks",
    "ImageStats",
    "CENTROID_METHODS",
    "BACKGROUND_MODELS",
    "REJECT_REASONS",
]

CENTROID_METHODS = ("windowed", "weighted", "binary", "contour")
BACKGROUND_MODELS = ("auto", "constant", "plane")
REJECT_REASONS = ("too_small", "too_sharp", "too_large", "too_wide", "elongated", "compound", "no_signal", "too_many")
IDENTIFY_RULES = ("upright", "temporal", "color")


@dataclass(frozen=True)
class DetectorConfig:
    """Every option of LED detection, selection and identification.

    Detection of blobs (:func:`detect_blobs`):

    Attributes:
        threshold: fixed threshold in the image's own units (grey levels:
            0-255 for 8 bit, 0-65535 for 16 bit, 0-1 for float images);
            ``None`` (default) sets it from the histogram as
            ``background + max(k_sigma * noise, min_contrast * full_scale)``.
        k_sigma: automatic threshold, multiple of the background noise.
        min_contrast: automatic threshold, least contrast above the
            background, as a fraction of full scale.
        bit_depth: significant bits of the pixels (e.g. 12 for a 12-bit
            sensor stored in 16-bit files); ``None`` infers it: 8 for
            ``uint8``, the smallest of 10, 12, 14, 16 bits that holds the
            image's maximum for ``uint16``, 1.0 full scale for float images.
        saturation_level: pixel value at or above which a pixel counts as
            saturated (image units); ``None``: the full scale.
        block: block size (pixels) of the coarse pass.
        min_area: least number of pixels above the threshold (1-pixel
            blobs are hot pixels or noise).
        max_area: most pixels above the threshold.
        max_extent_px: most pixels across (the larger bounding-box side).
        max_elongation: largest ratio of the major to the minor standard
            deviation of the intensity distribution (not applied to
            saturated spots, which bloom along the columns).
        max_spot_sigma_px: largest major standard deviation of an
            unsaturated spot, and twice the largest minor one of a saturated
            spot (a lamp or a wide reflection is wider; sharp spots on it are
            still searched for).
        hot_pixel_fraction: a blob whose two brightest pixels hold more
            than this fraction of the light of the 3 x 3 pixels around its
            peak is a hot pixel (or two): a spot of sigma 0.5 px has 0.62
            there, one of 1 px 0.35.
        min_snr: least signal-to-noise ratio of a blob's flux in its centroid
            window (``flux / (noise sqrt(pixels))``).
        min_window_px: smallest half-size of the (square) centroid window.
        window_sigmas: the centroid window's half-size is at least this many
            standard deviations of the spot (estimated from its area above
            the threshold and its peak) and at least the component's
            half-extent.
        centroid: ``weighted`` (default; background-subtracted intensity-
            weighted centroid), or for comparison ``binary`` (mean of the
            pixels above the threshold) or ``contour`` (moments of the
            component's outer contour polygon).
        background: local background model: ``auto`` (a plane where the
            window's border shows a significant gradient, else a
            constant), ``constant`` or ``plane``.
        full_well_e: electrons at full scale, for the shot-noise term of the
            per-blob covariance (``0`` or ``None``: no shot noise).
        min_sigma_px: floor of the per-blob centroid standard deviation
            (model error: pixel response, residual blur asymmetry).
        saturated_inflation: covariance factor for saturated spots.
        max_blobs: keep at most this many blobs (the largest flux first).

    Choice of the two LEDs (:func:`markercl.detect.choose_leds`):

    Attributes:
        distance_range_m: plausible camera-to-camera distances (metres),
            bounds the image separation of the two LEDs of a rig.
        flux_ratio_max: largest plausible flux ratio between the two LEDs of
            one rig (soft: a penalty beyond it).
        max_candidates: candidate blobs per image that enter the pairing
            (the most LED-like first).
        max_pairs: candidate pairs per image tried against the other image.
        consistency_sigma_px: accuracy (pixels) of the geometry itself in the
            consistency test: calibration, rig measurements, synchronisation;
            added in quadrature to the blobs' own sigmas.
        chi2_max: consistency test: largest chi-square of a geometrically
            consistent hypothesis (``4 (score f / sigma)^2``, the closed
            form's RMS ray residual ``score`` over the four rays in pixels
            and in units of the combined sigma; about 2 degrees of freedom).
        min_margin: smallest score margin (log-likelihood units) between the
            best and the second-best hypothesis for the choice to be
            ``ok``; below it the status is ``ambiguous``.

    Identification of L and R (:mod:`markercl.detect.identify`):

    Attributes:
        identify: ordered rules: ``upright`` (default: the two rigs' image
            ``y`` axes agree, ``R_ab[1, 1] > 0``), ``temporal`` (continuity
            with the previous frame's labels), ``color`` (LED hues; needs
            ``led_colors``).
        upright_margin: ``upright`` is decisive only when the two
            consistent labelings' ``R_ab[1, 1]`` differ by more than twice
            this (``sin(20 deg)`` by default: a relative roll of the rigs
            within about +-70 degrees).
        led_colors: expected BGR colour of each rig's LEDs,
            ``((A.L, A.R), (B.L, B.R))``, each a BGR triple (maximum 1), for
            the ``color`` rule; ``None``: not used.
        max_motion_fraction: ``temporal``: continuity decides when every
            LED moved by less than this fraction of the LEDs' image separation
            since the prior and the swapped labels would have moved one by
            more than ``1 - max_motion_fraction`` (the two cannot be confused
            below 0.5).
        use_roi: with a prior, look first in a region around the previous
            LEDs (:func:`markercl.detect.detect_pair`).
        roi_margin_px: margin of that region.
    """

    # detection
    threshold: float | None = None
    k_sigma: float = 6.0
    min_contrast: float = 0.03
    bit_depth: int | None = None
    saturation_level: float | None = None
    block: int = 8
    min_area: int = 2
    max_area: int = 4000
    max_extent_px: int = 120
    max_elongation: float = 4.0
    max_spot_sigma_px: float = 6.0
    hot_pixel_fraction: float = 0.8
    min_snr: float = 5.0
    min_window_px: int = 3
    window_sigmas: float = 3.0
    centroid: str = "windowed"
    background: str = "auto"
    full_well_e: float | None = 4000.0
    min_sigma_px: float = 0.01
    saturated_inflation: float = 4.0
    max_blobs: int = 32
    # selection
    distance_range_m: tuple = (0.3, 100.0)
    flux_ratio_max: float = 4.0
    max_candidates: int = 8
    max_pairs: int = 8
    consistency_sigma_px: float = 0.5
    chi2_max: float = 25.0
    min_margin: float = 6.0
    # identification
    identify: tuple = ("upright",)
    upright_margin: float = 0.34
    led_colors: tuple | None = None
    max_motion_fraction: float = 0.4
    use_roi: bool = False
    roi_margin_px: float = 40.0

    def __post_init__(self):
        def pos(name, allow_zero=False):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or (v < 0 if allow_zero else v <= 0)
            ):
                raise ValueError(
                    f"DetectorConfig.{name} must be a {'non-negative' if allow_zero else 'positive'} number, got {v!r}"
                )

        if self.threshold is not None:
            pos("threshold", allow_zero=True)
        for n in (
            "k_sigma",
            "window_sigmas",
            "hot_pixel_fraction",
            "min_snr",
            "max_elongation",
            "max_spot_sigma_px",
            "saturated_inflation",
            "flux_ratio_max",
            "chi2_max",
            "max_motion_fraction",
            "roi_margin_px",
            "consistency_sigma_px",
        ):
            pos(n)
        for n in ("min_contrast", "min_sigma_px", "min_margin", "upright_margin"):
            pos(n, allow_zero=True)
        if self.saturation_level is not None:
            pos("saturation_level")
        if self.full_well_e is not None:
            pos("full_well_e", allow_zero=True)
        for n in (
            "block",
            "min_window_px",
            "min_area",
            "max_area",
            "max_extent_px",
            "max_blobs",
            "max_candidates",
            "max_pairs",
        ):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"DetectorConfig.{n} must be a whole number >= 1, got {v!r}")
        if self.bit_depth is not None and self.bit_depth not in range(1, 33):
            raise ValueError(f"DetectorConfig.bit_depth must be 1..32 or None, got {self.bit_depth!r}")
        if self.centroid not in CENTROID_METHODS:
            raise ValueError(f"DetectorConfig.centroid must be one of {CENTROID_METHODS}, got {self.centroid!r}")
        if self.background not in BACKGROUND_MODELS:
            raise ValueError(f"DetectorConfig.background must be one of {BACKGROUND_MODELS}, got {self.background!r}")
        lo, hi = self.distance_range_m
        if not (0 < lo < hi):
            raise ValueError(
                f"DetectorConfig.distance_range_m must be (min, max) with 0 < min < max, got {self.distance_range_m!r}"
            )
        object.__setattr__(self, "distance_range_m", (float(lo), float(hi)))
        ident = (self.identify,) if isinstance(self.identify, str) else tuple(self.identify)
        for r in ident:
            if r not in IDENTIFY_RULES:
                raise ValueError(f"DetectorConfig.identify: unknown rule {r!r}; expected some of {IDENTIFY_RULES}")
        object.__setattr__(self, "identify", ident)
        if self.led_colors is not None:
            c = np.asarray(self.led_colors, dtype=np.float64)
            if c.shape != (2, 2, 3) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c.max(axis=2) <= 0):
                raise ValueError(
                    "DetectorConfig.led_colors must be ((A.L, A.R), (B.L, B.R)) BGR triples >= 0, "
                    f"got {self.led_colors!r}"
                )
            object.__setattr__(
                self,
                "led_colors",
                tuple(tuple(tuple(float(x) for x in led) for led in rig) for rig in c / c.max(axis=2, keepdims=True)),
            )
        if "color" in ident and self.led_colors is None:
            raise ValueError("DetectorConfig.identify has 'color' but led_colors is not given")

    def replace(self, **changes) -> DetectorConfig:
        return replace(self, **changes)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


# ------------------------------------------------------------------ results
@dataclass(frozen=True, eq=False)
class ImageStats:
    """Whole-image statistics of the coarse pass (image units).

    ``background`` and ``noise`` are the median and the robust standard
    deviation of the (grey, or per-pixel channel maximum) sub-sample;
    ``noise_channels`` the per-channel noise of colour images.
    """

    background: float
    noise: float
    full_scale: float
    saturation_level: float
    threshold: float
    noise_channels: tuple = ()


@dataclass(frozen=True, eq=False)
class Blobs:
    """All candidate blobs of one image (``M`` of them), accepted by the filters.

    Attributes:
        uv: ``(M, 2)`` centroids, raw pixels (OpenCV origin, full image even
            when detected in a region of interest).
        cov: ``(M, 2, 2)`` centroid covariance, px^2.
        flux: ``(M,)`` background-subtracted integrated signal, image units
            x pixels (for colour images: in units of the blob's strongest
            channel).
        peak: ``(M,)`` largest background-subtracted pixel value.
        area: ``(M,)`` pixels above the threshold.
        saturated: ``(M,)`` a pixel is at the saturation level.
        at_edge: ``(M,)`` the centroid window was cut by the image (or
            region of interest) border: the centroid may be biased.
        sigma_px: ``(M, 2)`` major and minor standard deviation of the
            intensity distribution, px.
        angle: ``(M,)`` direction of the major axis, radians from ``u``
            towards ``v``.
        background: ``(M,)`` local background level at the centroid.
        bbox: ``(M, 4)`` int ``x0, y0, x1, y1`` half-open bounds of the
            pixels above the threshold.
        color_bgr: ``(M, 3)`` relative colour (maximum 1) for colour images,
            else ``None``.
        stats: the :class:`ImageStats` of the image.
        image_size: ``(width, height)`` of the full image.
        roi: the region searched (``None``: the whole image).
        rejected_uv: ``(K, 2)`` rough positions of rejected candidates.
        rejected_reason: ``K`` reasons (``REJECT_REASONS``).
    """

    uv: np.ndarray
    cov: np.ndarray
    flux: np.ndarray
    peak: np.ndarray
    area: np.ndarray
    saturated: np.ndarray
    at_edge: np.ndarray
    sigma_px: np.ndarray
    angle: np.ndarray
    background: np.ndarray
    bbox: np.ndarray
    color_bgr: np.ndarray | None
    stats: ImageStats | None
    image_size: tuple
    roi: Roi | None = None
    rejected_uv: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    rejected_reason: tuple = ()

    def __len__(self) -> int:
        return int(self.uv.shape[0])

    @property
    def sigma(self) -> np.ndarray:
        """``(M,)`` isotropic centroid standard deviation ``sqrt(trace(cov) / 2)``, px."""
        return np.sqrt(0.5 * (self.cov[:, 0, 0] + self.cov[:, 1, 1]))

    @property
    def elongation(self) -> np.ndarray:
        """``(M,)`` ratio of major to minor intensity standard deviation (>= 1)."""
        return self.sigma_px[:, 0] / np.maximum(self.sigma_px[:, 1], 1e-12)

    @property
    def hue_deg(self) -> np.ndarray | None:
        """``(M,)`` hue in degrees (0 red, 120 green, 240 blue), or ``None`` for grey images."""
        if self.color_bgr is None:
            return None
        return hue_from_bgr(self.color_bgr)

    def subset(self, index) -> Blobs:
        """The blobs at ``index`` (integer array or boolean mask), same image."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        kw = {}
        for f in (
            "uv",
            "cov",
            "flux",
            "peak",
            "area",
            "saturated",
            "at_edge",
            "sigma_px",
            "angle",
            "background",
            "bbox",
        ):
            kw[f] = getattr(self, f)[idx]
        kw["color_bgr"] = None if self.color_bgr is None else self.color_bgr[idx]
        return replace(self, **kw)

    @classmethod
    def empty(cls, image_size, stats=None, roi=None, rejected_uv=None, rejected_reason=(), color=False) -> Blobs:
        return cls(
            uv=np.zeros((0, 2)),
            cov=np.zeros((0, 2, 2)),
            flux=np.zeros(0),
            peak=np.zeros(0),
            area=np.zeros(0, dtype=np.int64),
            saturated=np.zeros(0, dtype=bool),
            at_edge=np.zeros(0, dtype=bool),
            sigma_px=np.zeros((0, 2)),
            angle=np.zeros(0),
            background=np.zeros(0),
            bbox=np.zeros((0, 4), dtype=np.int64),
            color_bgr=np.zeros((0, 3)) if color else None,
            stats=stats,
            image_size=tuple(image_size),
            roi=roi,
            rejected_uv=np.zeros((0, 2)) if rejected_uv is None else rejected_uv,
            rejected_reason=tuple(rejected_reason),
        )


def hue_from_bgr(bgr) -> np.ndarray:
    """Hue in degrees ``[0, 360)`` of BGR colours ``(..., 3)`` (HSV hue; 0 for greys)."""
    c = np.asarray(bgr, dtype=np.float64)
    b, g, r = c[..., 0], c[..., 1], c[..., 2]
    mx = c.max(axis=-1)
    mn = c.min(axis=-1)
    d = np.where(mx - mn > 0, mx - mn, 1.0)
    h = np.where(mx == r, ((g - b) / d) % 6.0, np.where(mx == g, (b - r) / d + 2.0, (r - g) / d + 4.0))
    return np.where(mx - mn > 0, 60.0 * h, 0.0) % 360.0


# ------------------------------------------------------------------ coarse pass
def _row_block_max(image: np.ndarray, block: int) -> np.ndarray:
    """Maximum over groups of ``block`` rows, ``(ceil(H/b), W*C)`` (a colour image's channels side by side).

    ``block - 1`` ``cv2.max`` calls on strided row views of the image (no
    copies) into one small accumulator: one read of the frame and a write of
    ``1/block`` of it.
    """
    import cv2

    H = image.shape[0]
    img2 = image.reshape(H, -1)
    k = block
    Hf = (H // k) * k
    rows = []
    if Hf:
        m = cv2.max(img2[0:Hf:k], img2[1:Hf:k]) if k > 1 else img2[0:Hf].copy()
        for j in range(2, k):
            cv2.max(m, img2[j:Hf:k], dst=m)
        rows.append(m)
    if Hf < H:
        rows.append(img2[Hf:].max(axis=0, keepdims=True))
    return rows[0] if len(rows) == 1 else np.concatenate(rows, axis=0)


def block_max(image: np.ndarray, block: int) -> np.ndarray:
    """Maximum over ``block x block`` tiles of a 2-D image, ``(ceil(H/b), ceil(W/b))``.

    A colour image ``(H, W, 3)`` gives the maximum over the tile's pixels and
    channels. The row groups by :func:`_row_block_max`, then the same on the
    transposed result. (:func:`detect_blobs` does not need the maxima, only
    which blocks exceed its threshold: :func:`bright_blocks`, which is
    cheaper.)
    """
    import cv2

    C = image.shape[2] if image.ndim == 3 else 1
    W = image.shape[1]
    cb = block * C
    r = _row_block_max(image, block)  # (ceil(H/k), W*C)
    t = cv2.transpose(np.ascontiguousarray(r))  # (W*C, ceil(H/k))
    n = W * C
    nf = (n // cb) * cb
    cols = []
    if nf and cb > 1 and cb & (cb - 1) == 0:
        # a power of two (grey images): halve pairs of neighbouring rows log2(cb) times, each pass one
        # cv2.max over two halves of a reshaped, contiguous view (fewer, longer calls than cb - 1 strided ones)
        h = t.shape[1]
        m = t[0:nf]
        g = 1
        while g < cb:
            m = np.ascontiguousarray(m).reshape(-1, 2 * h)
            m = cv2.max(m[:, :h], m[:, h:])
            g *= 2
        cols.append(m)
    elif nf:
        m = cv2.max(t[0:nf:cb], t[1:nf:cb]) if cb > 1 else t[0:nf].copy()
        for j in range(2, cb):
            cv2.max(m, t[j:nf:cb], dst=m)
        cols.append(m)
    if nf < n:
        cols.append(t[nf:].max(axis=0, keepdims=True))
    c = cols[0] if len(cols) == 1 else np.concatenate(cols, axis=0)  # (ceil(W/k), ceil(H/k))
    return cv2.transpose(c)


def _block_any(mask: np.ndarray, rows: int, group: int) -> np.ndarray:
    """``(R, ceil(n/group))`` bool: whether any byte of each block of ``rows`` consecutive rows and
    ``group`` consecutive bytes of the ``(R * rows, n)`` uint8 ``mask`` is set (bytes read as words)."""
    Rk, n = mask.shape
    nbg = -(-n // group)
    if nbg * group != n or not mask.flags.c_contiguous:
        padded = np.zeros((Rk, nbg * group), dtype=np.uint8)
        padded[:, :n] = mask
        mask = padded
    if group == 8:  # grey images, 8 x 8 blocks: one 64-bit word per block row
        return mask.view(np.uint64).reshape(Rk // rows, rows, nbg).max(axis=1) != 0
    size = 8 if group % 8 == 0 else 4 if group % 4 == 0 else 2 if group % 2 == 0 else 1
    words = mask.view(f"u{size}").reshape(Rk // rows, rows, nbg, group // size)
    return words.max(axis=(1, 3)) != 0


# above this fraction of bright bands (a bright scene, big lights) the frame's bright blocks are found
# from the row-group maxima of the whole frame, and detection groups them into windows; below it only the
# bright bands are read again
_GATHER_BANDS_FRACTION = 0.25


def _bright_bands(image: np.ndarray, config: DetectorConfig) -> tuple[ImageStats, list[int], np.ndarray]:
    """The image statistics, the bands of ``config.block`` rows holding a pixel above the threshold
    (sorted indices), and the image as ``(H, W*C)`` rows: the maximum of each band by one numpy
    reduction along contiguous rows (one read of the frame, no writes)."""
    k = int(config.block)
    H = image.shape[0]
    flat = image.reshape(H, -1)  # (H, W*C): a view, also of a region of interest
    n = flat.shape[1]
    Hf = (H // k) * k
    if flat.flags.c_contiguous:  # bands as rows of a reshaped view: long contiguous reductions
        band_max = flat[:Hf].reshape(Hf // k, k * n).max(axis=1)
    else:
        band_max = flat[:Hf].max(axis=1).reshape(Hf // k, k).max(axis=1)
    if Hf < H:
        band_max = np.append(band_max, flat[Hf:].max())
    levels = band_max.tolist()
    stats = image_statistics(image, config, image_max=float(max(levels)))
    thr = stats.threshold
    return stats, [i for i, v in enumerate(levels) if v > thr], flat


def _many_bands(bands: list, image: np.ndarray, config: DetectorConfig) -> bool:
    """More than ``_GATHER_BANDS_FRACTION`` of the bands are bright (a bright scene, big lights)."""
    return len(bands) > _GATHER_BANDS_FRACTION * -(-image.shape[0] // int(config.block))


def bright_blocks(image: np.ndarray, config: DetectorConfig = DetectorConfig()) -> tuple[np.ndarray, ImageStats]:
    """The whole-frame pass of :func:`detect_blobs`: the image statistics and the blocks of
    ``config.block x config.block`` pixels (a colour image: over its channels too) holding a pixel above
    the threshold, ``(ceil(H/b), ceil(W/b))`` uint8 (1 where bright).

    Equal to ``block_max(image, b) > threshold``, computed with one read of the frame: the maximum of
    each band of ``b`` rows (:func:`_bright_bands`); only the bands above the threshold (a few, for
    LEDs on a dark background) are read again, gathered, thresholded, and their blocks tested for a
    set byte. Where many bands are bright the row-group maxima of the whole frame are thresholded
    instead (:func:`_row_block_max`). (:func:`detect_blobs` uses the blocks only in that case; with
    few bright bands it cuts them into windows directly.)
    """
    import cv2

    k = int(config.block)
    H = image.shape[0]
    C = image.shape[2] if image.ndim == 3 else 1
    stats, bands, flat = _bright_bands(image, config)
    thr = stats.threshold
    n, g = flat.shape[1], k * C
    if _many_bands(bands, image, config):
        return _frame_blocks(image, thr, k), stats
    cm = np.zeros((-(-H // k), -(-n // g)), dtype=np.uint8)
    if bands:
        # the bands' rows, a partial last band padded with copies of its last row (the maximum is the same)
        rows = flat[[min(b * k + j, H - 1) for b in bands for j in range(k)]]
        cm[bands] = _block_any(cv2.compare(rows, thr, cv2.CMP_GT), k, g)
    return cm, stats


def _frame_blocks(image: np.ndarray, thr: float, k: int) -> np.ndarray:
    """``(ceil(H/k), ceil(W/k))`` uint8: the ``k x k`` blocks of the whole frame with a pixel above ``thr``."""
    import cv2

    C = image.shape[2] if image.ndim == 3 else 1
    return _block_any(cv2.compare(_row_block_max(image, k), thr, cv2.CMP_GT), 1, k * C).view(np.uint8)


def _block_windows(image: np.ndarray, thr: float, k: int) -> list[tuple]:
    """Windows ``(y0, y1, x0, x1, extent, owner)`` of the 8-connected groups of the frame's bright
    blocks (:func:`_frame_blocks`): each group's block rectangle, the least extent of its bright
    pixels (px), and ``owner = (glab, g, gr0, gc0)`` for :func:`_segment_window` where windows of
    other groups may overlap it (``None`` for a single block or a full rectangle)."""
    import cv2

    H, W = image.shape[:2]
    cm = _frame_blocks(image, thr, k)
    gc0, gr0, gw, gh = cv2.boundingRect(cv2.findNonZero(cm))
    _, glab, gst, _ = cv2.connectedComponentsWithStats(cm[gr0 : gr0 + gh, gc0 : gc0 + gw], connectivity=8)
    out = []
    for g in range(1, gst.shape[0]):
        left_g, top_g, w_g, h_g, ncell = gst[g].tolist()
        c0, r0 = gc0 + left_g, gr0 + top_g
        c1, r1 = c0 + w_g - 1, r0 + h_g - 1
        extent = max((r1 - r0 - 1) * k + 2, (c1 - c0 - 1) * k + 2)
        owner = None if ncell == 1 or w_g * h_g == ncell else (glab, g, gr0, gc0)
        out.append((r0 * k, min((r1 + 1) * k, H), c0 * k, min((c1 + 1) * k, W), extent, owner))
    return out


def _band_windows(flat: np.ndarray, bands: list, thr: float, k: int, C: int) -> list[tuple]:
    """Windows ``(y0, y1, x0, x1, extent, None)`` holding every pixel above ``thr``, each connected
    component whole and in one window: for each run of consecutive bright bands, the runs of
    consecutive columns with a pixel above ``thr`` in those rows (``extent``: the least extent of
    their bright pixels, px). ``flat`` is the image as ``(H, W*C)`` rows."""
    H = flat.shape[0]
    runs, start = [], bands[0]
    for a, b in zip(bands, bands[1:] + [None]):
        if b != a + 1:
            runs.append((start, a))
            start = b
    out = []
    for b0, b1 in runs:
        y0, y1 = b0 * k, min((b1 + 1) * k, H)
        col = flat[y0:y1].max(axis=0)
        if C > 1:
            col = col.reshape(-1, C).max(axis=1)
        cols = np.flatnonzero(col > thr).tolist()
        if not cols:
            continue
        rows = (b1 - b0 - 1) * k + 2  # the bright pixels span at least this many rows of the bands
        x0 = prev = cols[0]
        for c in cols[1:] + [None]:
            if c != prev + 1:
                out.append((y0, y1, x0, prev + 1, max(rows, prev + 1 - x0), None))
                x0 = c
            prev = c
    return out


def _full_scale(image: np.ndarray, config: DetectorConfig, image_max: float) -> float:
    if config.bit_depth is not None:
        if image.dtype.kind == "f":
            return 1.0
        return float((1 << config.bit_depth) - 1)
    if image.dtype == np.uint8:
        return 255.0
    if image.dtype == np.uint16:
        for b in (10, 12, 14):
            if image_max <= (1 << b) - 1:
                return float((1 << b) - 1)
        return 65535.0
    return 1.0


def _hist_quantile(hist, total: float, p: float, first_half_width: bool = False) -> float:
    """The ``p`` quantile of integer data from their histogram (a list, bin ``i`` = value ``i``),
    each level spread uniformly over its width ``[i - 1/2, i + 1/2]`` so that quantiles are continuous
    (no half-level steps at 8 bits). ``first_half_width``: bin 0 covers ``[0, 1/2]`` (absolute values).

    Scans from the low end and stops at the quantile (backgrounds and noise are low values).
    """
    target = p * total
    acc = 0.0
    for i, h in enumerate(hist):
        if acc + h >= target and h > 0:
            if i == 0 and first_half_width:
                return 0.5 * (target - acc) / h
            return i - 0.5 + (target - acc) / h
        acc += h
    return float(len(hist) - 1)


def _median_level(values: np.ndarray, integer: bool) -> float:
    """Median of a sample of pixel values (continuous for integer data, :func:`_hist_quantile`)."""
    if values.size == 0:
        return 0.0
    if integer:
        if values.dtype == np.uint8:
            import cv2

            hist = cv2.calcHist([values], [0], None, [256], [0, 256]).reshape(-1).tolist()
        else:
            hist = np.bincount(values.reshape(-1).astype(np.int64, copy=False)).tolist()
        return _hist_quantile(hist, float(values.size), 0.5)
    return float(np.median(values.reshape(-1)))


def _diff_noise(a: np.ndarray, b: np.ndarray, integer: bool) -> float:
    """Noise sigma from differences of neighbouring pixels ``a - b``: ``median |a - b| / (0.6745 sqrt 2)``.

    Insensitive to smooth background gradients; the median ignores the few
    pairs on a light. Integer data: the median is interpolated in the
    histogram of ``|a - b|`` (each level spread over its width).
    """
    if integer:
        if a.dtype == np.uint8:
            import cv2

            hist = cv2.calcHist([cv2.absdiff(a, b)], [0], None, [256], [0, 256]).reshape(-1).tolist()
        else:
            hist = np.bincount(np.abs(a.astype(np.int32) - b.astype(np.int32)).reshape(-1)).tolist()
        med = _hist_quantile(hist, float(a.size), 0.5, first_half_width=True)
    else:
        med = float(np.median(np.abs(a.astype(np.float64) - b).reshape(-1)))
    return med / (0.674490 * math.sqrt(2.0))


def _value_grid(rows: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float] | None:
    """``(base, unit)`` when the sampled ``rows`` hold only values ``base + k unit`` (integer ``k``) with a
    unit coarser than one level of the data type: 16-bit files of 8-bit data (``x 257``, ``<< 8``) or of
    a 12-bit sensor written MSB-aligned (``<< 4``), float images of integer data (``/ 255``). ``None``
    otherwise.

    ``a``, ``b`` are neighbouring pixels of the sample; the unit is their smallest non-zero difference,
    accepted when the sampled values lie on the grid it defines (all but 0.5 %) and neighbours differ
    by exactly one unit often enough (at least 1 % of the pairs) for it to be the noise's
    quantisation, not the step between a few flat levels of a noise-free image.
    """
    d = np.abs(a.astype(np.float64) - b)
    pos = d[d > 0]
    if pos.size < 3:
        return None
    unit = float(pos.min())
    if rows.dtype.kind in "ui" and unit <= 1.0:
        return None
    if np.count_nonzero(np.abs(pos - unit) <= 1e-3 * unit) < max(3, 0.01 * d.size):
        return None
    v = rows.astype(np.float64)
    base = float(v.min())
    k = (v - base) / unit
    # all values on the grid, but for a few (0.5 %: a sensor that writes 65535 for saturated pixels
    # whatever its bit depth, a hot pixel): the statistics are medians
    if np.count_nonzero(np.abs(k - np.rint(k)) > 1e-3) > 0.005 * k.size:
        return None
    return base, unit


def image_statistics(
    image: np.ndarray, config: DetectorConfig = DetectorConfig(), image_max: float | None = None
) -> ImageStats:
    """Background, noise, full scale and threshold of one image (image units).

    Uses a sparse sub-sample (whole rows, evenly spaced, about 10 000
    pixels: every 171st row of a 1600x1200 frame): the background is its
    median (of the per-pixel channel maximum for colour images), the noise
    comes from the differences between each sampled pixel and its right-hand
    neighbour (:func:`_diff_noise`, per channel for colour images), known to
    about 2 %, and insensitive to smooth background gradients.

    16-bit and float images whose values lie on a coarser grid (8-bit data in
    16-bit files, a 12-bit sensor's MSB-aligned values, 8-bit data divided by
    255; :func:`_value_grid`) are measured in units of that grid, so that the
    statistics are those of the original integer data (without it the
    interpolated medians come out quantised: the noise 30 % off at 1.5
    levels).
    """
    H, W = image.shape[:2]
    # whole rows, evenly spaced (row-strided views: no copies), about 10 000 pixels
    step = max(1, H // max(1, min(H, int(math.ceil(10000.0 / W)))))
    sub = image[step // 2 :: step, : W - 1]
    nbr = image[step // 2 :: step, 1:]
    integer = image.dtype.kind in "ui"
    if image_max is None:
        image_max = float(image.max())
    fs = _full_scale(image, config, image_max)
    sat = float(config.saturation_level) if config.saturation_level is not None else fs
    base, unit = 0.0, 1.0
    if image.dtype != np.uint8:
        grid = _value_grid(image[step // 2 :: step], sub, nbr)
        if grid is not None:  # statistics of the levels of the grid, converted back below
            base, unit = grid
            lv = np.rint((image[step // 2 :: step].astype(np.float64) - base) / unit).astype(np.int64)
            sub, nbr, integer = lv[:, : W - 1], lv[:, 1:], True
    q = 0.5 if integer else 0.0  # floor of the noise: quantisation, half a level
    noise_ch = ()
    if image.ndim == 3:
        bg = _median_level(np.ascontiguousarray(sub.max(axis=2)), integer)
        noise_ch = tuple(max(_diff_noise(sub[:, :, c], nbr[:, :, c], integer), q) for c in range(image.shape[2]))
        noise = max(noise_ch)
    else:
        bg = _median_level(sub, integer)
        noise = _diff_noise(sub, nbr, integer)
    if unit != 1.0 or base != 0.0:
        bg, noise, q = base + unit * bg, unit * noise, unit * q
        noise_ch = tuple(unit * c for c in noise_ch)
    noise = max(noise, q, 1e-9 * fs)
    if config.threshold is not None:
        thr = float(config.threshold)
    else:
        thr = bg + max(config.k_sigma * noise, config.min_contrast * fs)
    return ImageStats(
        background=bg, noise=noise, full_scale=fs, saturation_level=sat, threshold=thr, noise_channels=noise_ch
    )


# ------------------------------------------------------------------ centroids
#
# One blob at a time: the sums over a window are moments computed by two
# small matrix products with cached coordinate powers, and closed-form sums
# over the window's rectangle, so that the Python overhead per blob is a few
# dozen operations whatever the window size. Coordinates are relative to the
# window's centre pixel.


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


def _moments(img: np.ndarray, xa: int, ya: int) -> tuple:
    """``sum I``, ``sum I x``, ``sum I y``, ``sum I x^2``, ``sum I x y``, ``sum I y^2`` of a float64 window
    whose first pixel has coordinates ``(xa, ya)``: two small matrix products ``[1 y y^2] I [1 x x^2]^T``."""
    n, m = img.shape
    M = np.dot(np.dot(_powers(ya, n), img), _powers(xa, m).T).tolist()  # M[q][p] = sum I x^p y^q
    return M[0][0], M[0][1], M[1][0], M[0][2], M[1][1], M[2][0]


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
    """Border mask of an ``(n, m)`` frame whose first pixel is at ``(xa, ya)``, the border pixels'
    coordinates (in mask order), the normal matrix of a plane fit on them (nested lists) and its
    inverse (``None`` if singular)."""
    mask, xs0, ys0 = _ring_cached(n, m)
    xs, ys = xs0 + xa, ys0 + ya
    k = float(xs.size)
    sx, sy = float(xs.sum()), float(ys.sum())
    sxx, syy, sxy = float(xs @ xs), float(ys @ ys), float(xs @ ys)
    basis = np.stack([np.ones_like(xs), xs, ys], axis=1)  # ring @ basis = (sum I, sum I x, sum I y) in one call
    N = [[k, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]]
    return mask, basis, N, _inv3(N)


BACKGROUND_GAP_PX = 2  # the background ring lies this many pixels outside the centroid window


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
    negative values kept so that noise does not bias it) with covariance::

        C = ( sum_i var_i d_i d_i^T  +  noise^2 Q^T N^-1 Q ) / F^2,   d_i = x_i - c,
        var_i = noise^2 + gain * s_i              (read/background + shot noise)

    the second term being the error of the fitted background (``N`` the
    normal matrix of the ring fit with basis ``1`` or ``(1, x, y)``,
    ``Q = sum_i basis(x_i) d_i^T``). ``windowed`` then refines it with
    :func:`_windowed`. Returns ``None`` when the window holds no signal
    (``F <= 0``).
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
    P = view[i0:i1, j0:j1]
    Pb = view[bi0:bi1, bj0:bj1]
    color = P.ndim == 3
    if color:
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
        raw_max = float(P.max())
        g_max = float(G.max())
    else:
        colour = None
        Gb = Pb.astype(np.float64)
        G = Gb[i0 - bi0 : i1 - bi0, j0 - bj0 : j1 - bj0]  # the window inside the background frame (a view)
        noise, shot = stats.noise, 1.0
        raw_max = g_max = float(P.max())
    saturated = raw_max >= stats.saturation_level
    M00, M10, M01, M20, M11, M02 = _moments(G, xa, ya)
    X0, X1, X2, X3 = _psum(xa, xb)  # geometric sums over the window: sum x^p y^q = X[p] Y[q]
    Y0, Y1, Y2, Y3 = _psum(ya, yb)
    G00, G10, G01, G20, G11, G02 = X0 * Y0, X1 * Y0, X0 * Y1, X2 * Y0, X1 * Y1, X0 * Y2
    G30, G21, G12, G03 = X3 * Y0, X2 * Y1, X1 * Y2, X0 * Y3
    # the background ring: the border of the frame Gb, with its (cached) coordinates
    rmask, basis, N, Ni = _ring(Gb.shape[0], Gb.shape[1], bxa, bya)
    ring = Gb[rmask]
    r0, r1, r2 = np.dot(ring, basis).tolist()  # ring sums of I, I x, I y
    # outliers on the ring (a hot pixel, the edge of another light): the brightest ring pixel against the
    # ring mean; beyond 5 noise sigmas (plus what the largest plausible slope explains) clip them
    ring_max = float(ring.max())
    if ring_max - r0 / N[0][0] > 5.0 * noise + 0.25 * (ring_max - stats.background):
        got = _robust_ring(Gb, bxa, bya, noise)
        if got is not None:
            r0, r1, r2, N = got
            Ni = _inv3(N)
    beta = (r0 / N[0][0], 0.0, 0.0)
    Ninv = None
    if background != "constant":
        if Ni is not None:
            sol = tuple(Ni[k][0] * r0 + Ni[k][1] * r1 + Ni[k][2] * r2 for k in range(3))
            use = background == "plane"
            if not use:  # chi-square of the slope against its noise: 9 = 3 sigma (2 dof: ~1 % false alarms)
                a11, a12, a22 = Ni[1][1], Ni[1][2], Ni[2][2]
                det = a11 * a22 - a12 * a12
                if det > 0:
                    chi2 = (a22 * sol[1] ** 2 - 2 * a12 * sol[1] * sol[2] + a11 * sol[2] ** 2) / det / noise**2
                    use = chi2 > 9.0
            if use:
                beta, Ninv = sol, Ni
    b0, bx, by = beta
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
    if centroid == "windowed":
        if Ninv is None:
            S = G - b0
        else:
            S = G - (b0 + bx * _powers(xa, m)[1][None, :] + by * _powers(ya, n)[1][:, None])
        got = _windowed(S, xa, ya, xc, yc, (mxx, myy, mxy), h, noise, gain * shot, N[0][0])
    if got is not None:
        xc, yc, cov = got
    else:  # the plain centroid's covariance (the windowed one has its own)
        n2 = noise * noise
        gsh = gain * shot * F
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
            cxx += n2 * q[0][0] ** 2 / N[0][0]
            cyy += n2 * q[0][1] ** 2 / N[0][0]
            cxy += n2 * q[0][0] * q[0][1] / N[0][0]
        else:
            q.append((G20 - xc * G10, G11 - yc * G10))
            q.append((G11 - xc * G01, G02 - yc * G01))
            for a in range(3):
                for b in range(3):
                    cxx += n2 * q[a][0] * Ninv[a][b] * q[b][0]
                    cyy += n2 * q[a][1] * Ninv[a][b] * q[b][1]
                    cxy += n2 * q[a][0] * Ninv[a][b] * q[b][1]
        inv_f2 = 1.0 / (F * F)
        cov = (cxx * inv_f2, cxy * inv_f2, cyy * inv_f2)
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
    )


WINDOWED_EVALUATIONS = 1
# s_w^2 / spread^2 of the Gaussian window: a little wider than the matched window (1), for 5 % more
# noise and four times less sampling (aliasing) bias on sharp spots (sigma 0.8 px: 0.002 px)
WINDOW_SPREAD = 1.5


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
    n_ring: float,
):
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
    Px, PyT = _powers(xa, m), _powers(ya, n).T
    for _ in range(WINDOWED_EVALUATIONS):
        # the window's exponent -e^T Sw^-1 e / 2 as a polynomial sum_{p,q} C[q][p] x^p y^q, evaluated on the
        # pixel grid by two small matrix products
        C = [
            [-0.5 * (A11 * cx * cx + 2.0 * A12 * cx * cy + A22 * cy * cy), A11 * cx + A12 * cy, -0.5 * A11],
            [A22 * cy + A12 * cx, -A12, 0.0],
            [-0.5 * A22, 0.0, 0.0],
        ]
        W = np.exp(np.dot(np.dot(PyT, C), Px))
        w00, w10, w01, w20, w11, w02 = _moments(S * W, xa, ya)
        if not w00 > 0:
            return None
        dx, dy = w10 / w00 - cx, w01 / w00 - cy
        cx += f * dx
        cy += f * dy
        if abs(cx - xc) > 1.0 or abs(cy - yc) > 1.0:
            return None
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


# ------------------------------------------------------------------ main entry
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


@dataclass
class _Ctx:
    """What the per-component steps of :func:`detect_blobs` share."""

    view: np.ndarray
    stats: ImageStats
    config: DetectorConfig
    thr: float
    gain: float
    found: list
    rejected: list
    sharp_found: bool = False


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
    sharp spots on it (:func:`_sharp_spots`).
    """
    import cv2

    config = ctx.config
    left, top, w, hgt, area = st[f].tolist()
    bu, bv = cen[f].tolist()
    bu, bv = x0 + bu, y0 + bv
    if area < config.min_area:
        ctx.rejected.append((bu, bv, "too_small"))
        return
    ext = max(w, hgt)
    if area > config.max_area or ext > config.max_extent_px:
        ctx.rejected.append((bu, bv, "too_large"))
        if sharp_search:
            _sharp_spots(ctx, y0 + top, y0 + top + hgt, x0 + left, x0 + left + w)
        return
    # spread of the spot from its area above the threshold and its peak (a Gaussian:
    # area = 2 pi s^2 ln(peak / threshold)), for the size of the centroid window,
    pk = float(seg[top : top + hgt, left : left + w].max()) - (0.0 if background else ctx.stats.background)
    # and of its major axis from its extent (an elongated spot needs the window along that axis)
    if pk > 1.5 * t_rel:
        lr = math.log(pk / t_rel)
        s_est = max(math.sqrt(area / (2.0 * math.pi * lr)), 0.5 * (ext - 1) / math.sqrt(2.0 * lr))
    else:
        s_est = 0.5 * ext
    half = max(int(config.min_window_px), (ext + 1) // 2, int(math.ceil(config.window_sigmas * s_est)))
    half = min(half, int(config.max_extent_px))
    ci, cj = int(round(bv)), int(round(bu))
    method = "windowed" if config.centroid == "windowed" else "weighted"
    bgm = background or config.background
    gap = 0 if background else BACKGROUND_GAP_PX
    r = _measure_one(ctx.view, ci, cj, half, ctx.stats, bgm, ctx.gain, method, gap)
    if r is not None:
        # re-centre when the centroid is more than a pixel from the window centre
        # (a window off by one pixel costs < 0.01 px of truncation bias at 3 sigma)
        ci2, cj2 = int(round(r["v"])), int(round(r["u"]))
        if 1 < max(abs(ci2 - ci), abs(cj2 - cj)) <= half:
            r2 = _measure_one(ctx.view, ci2, cj2, half, ctx.stats, bgm, ctx.gain, method, gap)
            r = r2 if r2 is not None else r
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
    why = None
    if r["peak"] > 0.25 * r["flux"] and _is_hot(ctx, r, config):
        why = "too_sharp"  # hot pixels (even two side by side, saturated): no optics spreads light so little
    elif not r["saturated"]:
        why = (
            "too_wide"
            if s_maj > config.max_spot_sigma_px
            else "elongated"
            if s_maj > config.max_elongation * max(s_min, 1e-6)
            else None
        )
    elif s_min > 0.5 * config.max_spot_sigma_px:
        # saturated and wide in every direction: a lamp, not an LED (a saturated LED's clipped plateau has
        # a spread of at most ~3 px even at 1000x full well; blooming widens it along the columns only)
        why = "too_wide"
    if why is not None:
        ctx.rejected.append((r["u"], r["v"], why))
        if why != "too_sharp" and sharp_search:
            _sharp_spots(ctx, y0 + top, y0 + top + hgt, x0 + left, x0 + left + w)
        return
    if (
        sharp_search
        and not r["saturated"]
        and r["peak"] * 2.0 * math.pi * s_maj * s_min > COMPOUND_PEAK_EXCESS * r["flux"]
    ):
        # a sharp core on a broader base (an LED touching a reflection or another light): its peak is
        # higher than a single spot of this flux and spread would have; look for the sharp spots in it
        n_before = len(ctx.found)
        _sharp_spots(ctx, y0 + top, y0 + top + hgt, x0 + left, x0 + left + w)
        if len(ctx.found) > n_before:
            ctx.rejected.append((r["u"], r["v"], "compound"))
            return
    cuv = (math.nan, math.nan)
    if config.centroid == "contour":
        comp = (lab[top : top + hgt, left : left + w] == f).astype(np.uint8)
        cs, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        mo = cv2.moments(max(cs, key=cv2.contourArea)) if cs else None
        if mo is not None and mo["m00"] > 0:
            cuv = (x0 + left + mo["m10"] / mo["m00"], y0 + top + mo["m01"] / mo["m00"])
        else:
            cuv = (bu, bv)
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


# peak * 2 pi s_major s_minor / flux: about 0.92 for one pixel-integrated Gaussian spot of sigma 1 px (1 at
# large sigma); above this a blob is a sharp core on a broader base and is searched for sharp spots
COMPOUND_PEAK_EXCESS = 1.4
SHARP_SIGMA_PX = 2.0  # high-pass of the sharp-spot search: image minus its Gaussian blur of this sigma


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


def detect_blobs(image: np.ndarray, config: DetectorConfig = DetectorConfig(), roi: Roi | None = None) -> Blobs:
    """All candidate LED blobs of one image (the module docstring gives the algorithm).

    Args:
        image: ``(H, W)`` grey or ``(H, W, 3)`` BGR, ``uint8``, ``uint16``
            or float (full scale 1.0). Non-finite float pixels count as 0.
        config: :class:`DetectorConfig`.
        roi: look only inside this rectangle (coordinates stay those of the
            full image).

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
    rejected: list = []  # (u, v, reason) in view coordinates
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
    )
    if _many_bands(bands, view, config):  # a bright scene, big lights: windows from groups of bright blocks
        windows = _block_windows(view, thr, k)
    else:  # LEDs on a dark background: windows cut from the few bright bands, disjoint
        windows = _band_windows(flat, bands, thr, k, view.shape[2] if color else 1)
    for y0, y1, x0, x1, extent, owner in windows:
        if extent > config.max_extent_px:
            # a lamp or a wide reflection: reject it, but look for sharp spots (an LED) on it
            rejected.append((0.5 * (x0 + x1 - 1), 0.5 * (y0 + y1 - 1), "too_large"))
            _sharp_spots(ctx, y0, y1, x0, x1)
            continue
        _segment_window(ctx, y0, y1, x0, x1, owner)
    found = ctx.found
    if len(found) > 1 and ctx.sharp_found:
        # the sharp-spot search of a lamp's rectangle may find a spot also found on its own: keep the first
        uniq = []
        for item in found:
            r = item[0]
            if all(abs(r["u"] - q[0]["u"]) > 1.5 or abs(r["v"] - q[0]["v"]) > 1.5 for q in uniq):
                uniq.append(item)
        found = uniq
    # order by flux, cap
    kept = [(item, item[5], item[6], item[7]) for item in found]
    kept.sort(key=lambda t: -t[0][0]["flux"])
    for t in kept[config.max_blobs :]:
        rejected.append((t[0][0]["u"], t[0][0]["v"], "too_many"))
    kept = kept[: config.max_blobs]
    rej_uv = np.array([(u + ox, v + oy) for u, v, _ in rejected], dtype=np.float64).reshape(-1, 2)
    rej_reason = tuple(x[2] for x in rejected)
    if not kept:
        return Blobs.empty((W, H), stats, roi, rej_uv, rej_reason, color=color)
    method = config.centroid
    # one table, one array: u v flux peak background s_maj s_min angle saturated edge area bbox (and the covariances)
    rows = []
    covs = []
    floor = config.min_sigma_px**2
    for item, s_maj, s_min, ang in kept:
        r = item[0]
        u, v = (r["u"], r["v"]) if method in ("weighted", "windowed") else (item[3] if method == "binary" else item[4])
        c = r["cov"]
        # saturated spots and spots cut by the image border: inflated; the floor for what the model does not know
        scale = (config.saturated_inflation if r["saturated"] else 1.0) * (100.0 if r["at_edge"] else 1.0)
        covs.append(((c[0] * scale + floor, c[1] * scale), (c[1] * scale, c[2] * scale + floor)))
        rows.append(
            (
                u + ox,
                v + oy,
                r["flux"],
                r["peak"],
                r["background"],
                s_maj,
                s_min,
                ang,
                r["saturated"],
                r["at_edge"],
                item[1],
                item[2][0] + ox,
                item[2][1] + oy,
                item[2][2] + ox,
                item[2][3] + oy,
            )
        )
    T = np.array(rows, dtype=np.float64)
    cov = np.array(covs, dtype=np.float64)
    sat, edge = T[:, 8] > 0, T[:, 9] > 0
    colour = np.array([t[0][0]["color"] for t in kept], dtype=np.float64) if color else None
    return Blobs(
        uv=T[:, 0:2],
        cov=cov,
        flux=T[:, 2],
        peak=T[:, 3],
        area=T[:, 10].astype(np.int64),
        saturated=sat,
        at_edge=edge,
        sigma_px=T[:, 5:7],
        angle=T[:, 7],
        background=T[:, 4],
        bbox=T[:, 11:15].astype(np.int64),
        color_bgr=colour,
        stats=stats,
        image_size=(W, H),
        roi=roi,
        rejected_uv=rej_uv,
        rejected_reason=rej_reason,
    )
