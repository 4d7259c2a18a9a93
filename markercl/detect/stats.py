"""Whole-image statistics: background, noise, full scale, saturation level and threshold.

The first stage of :func:`markercl.detect.detect_blobs`: from a sparse
sub-sample of the frame (whole rows, evenly spaced, about 10 000 pixels), the
background level (median), the noise (from differences of neighbouring
pixels, insensitive to smooth gradients), the full scale of the data (8 bit,
a 10-16-bit sensor in 16-bit files, float) and the detection threshold.
16-bit and float images whose values lie on a coarser grid are measured in
units of that grid (:func:`_value_grid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from markercl.detect import _kernels
from markercl.detect.config import DetectorConfig

__all__ = ["ImageStats", "image_statistics"]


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


HIST_CHUNK = 32  # bins converted to Python numbers at a time by the quantile scan


def _hist_quantile(hist, total: float, p: float, first_half_width: bool = False) -> float:
    """The ``p`` quantile of integer data from their histogram (a 1-D array or a list, bin ``i`` = value
    ``i``), each level spread uniformly over its width ``[i - 1/2, i + 1/2]`` so that quantiles are
    continuous (no half-level steps at 8 bits). ``first_half_width``: bin 0 covers ``[0, 1/2]`` (absolute
    values).

    Scans from the low end and stops at the quantile (backgrounds and noise are low values), converting
    ``HIST_CHUNK`` bins to Python numbers at a time (most of a 256-bin histogram is never read).
    """
    target = p * total
    acc = 0.0
    n = len(hist)
    for c0 in range(0, n, HIST_CHUNK):
        chunk = hist[c0 : c0 + HIST_CHUNK]
        for i, h in enumerate(chunk.tolist() if isinstance(chunk, np.ndarray) else chunk, c0):
            if acc + h >= target and h > 0:
                if i == 0 and first_half_width:
                    return 0.5 * (target - acc) / h
                return i - 0.5 + (target - acc) / h
            acc += h
    return float(n - 1)


def _median_level(values: np.ndarray, integer: bool) -> float:
    """Median of a sample of pixel values (continuous for integer data, :func:`_hist_quantile`)."""
    if values.size == 0:
        return 0.0
    if integer:
        if values.dtype == np.uint8:
            import cv2

            hist = cv2.calcHist([values], [0], None, [256], [0, 256]).reshape(-1)
        else:
            hist = np.bincount(values.reshape(-1).astype(np.int64, copy=False))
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

            hist = cv2.calcHist([cv2.absdiff(a, b)], [0], None, [256], [0, 256]).reshape(-1)
        else:
            hist = np.bincount(np.abs(a.astype(np.int32) - b.astype(np.int32)).reshape(-1))
        med = _hist_quantile(hist, float(a.size), 0.5, first_half_width=True)
    else:
        med = float(np.median(np.abs(a.astype(np.float64) - b).reshape(-1)))
    return med / (0.674490 * math.sqrt(2.0))


def _grey_u8_levels(sub: np.ndarray, nbr: np.ndarray, far_a: np.ndarray, far_b: np.ndarray) -> tuple[float, float]:
    """``(background, noise)`` of a grey ``uint8`` sample: ``_median_level(sub)`` and the larger
    :func:`_diff_noise` of the neighbours ``(sub, nbr)`` and of the pixels ``(far_a, far_b)`` apart, the
    same operations in the same order without their checks and calls (the statistics of every frame;
    ``tests/test_detect_blobs.py`` holds them equal bit for bit)."""
    import cv2

    sigma = 0.674490 * math.sqrt(2.0)
    hist = cv2.calcHist([sub], [0], None, [256], [0, 256]).reshape(-1)
    bg = _hist_quantile(hist, float(sub.size), 0.5) if sub.size else 0.0
    hist = cv2.calcHist([cv2.absdiff(sub, nbr)], [0], None, [256], [0, 256]).reshape(-1)
    near = _hist_quantile(hist, float(sub.size), 0.5, first_half_width=True) / sigma
    hist = cv2.calcHist([cv2.absdiff(far_a, far_b)], [0], None, [256], [0, 256]).reshape(-1)
    far = _hist_quantile(hist, float(far_a.size), 0.5, first_half_width=True) / sigma
    return bg, max(near, far)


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


NOISE_LAG_PX = 4  # the noise is also measured on pixels this far apart (the larger of the two is used)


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

    Args:
        image: ``(H, W)`` grey or ``(H, W, 3)`` BGR, ``uint8``, ``uint16`` or
            float.
        config: the detection options (``threshold``, ``k_sigma``,
            ``min_contrast``, ``bit_depth``, ``saturation_level``).
        image_max: the image's maximum if already known (it sets the full
            scale of 16-bit data); ``None`` computes it.

    Returns:
        :class:`ImageStats`, in image units.
    """
    H, W = image.shape[:2]
    # whole rows, evenly spaced (row-strided views: no copies), about 10 000 pixels
    step = max(1, H // max(1, min(H, int(math.ceil(10000.0 / W)))))
    rows = image[step // 2 :: step]
    sub = rows[:, : W - 1]
    nbr = rows[:, 1:]
    lag = NOISE_LAG_PX if W > 2 * NOISE_LAG_PX else 1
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
            rows, sub, nbr, integer = lv, lv[:, : W - 1], lv[:, 1:], True
    q = 0.5 if integer else 0.0  # floor of the noise: quantisation, half a level
    noise_ch = ()
    # pixels `lag` apart (the same rows): noise correlated over a few pixels (JPEG, demosaicing, denoising)
    # shows in their differences, not in neighbours'
    far_a, far_b = rows[:, : W - lag], rows[:, lag:]
    if image.ndim == 3:
        bg = _median_level(np.ascontiguousarray(sub.max(axis=2)), integer)
        noise_ch = tuple(
            max(
                _diff_noise(sub[:, :, c], nbr[:, :, c], integer),
                _diff_noise(far_a[:, :, c], far_b[:, :, c], integer),
                q,
            )
            for c in range(image.shape[2])
        )
        noise = max(noise_ch)
    elif image.dtype == np.uint8:  # the common frame: the same as below, in fewer calls (or compiled)
        k = _kernels.active()
        if k is not None and W > 1:
            bg, noise = k.grey_u8_levels(rows, lag)
        else:
            bg, noise = _grey_u8_levels(sub, nbr, far_a, far_b)
    else:
        bg = _median_level(sub, integer)
        noise = max(_diff_noise(sub, nbr, integer), _diff_noise(far_a, far_b, integer))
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
