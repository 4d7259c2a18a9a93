"""The detector's shortcuts give the general code's results bit for bit (issue 16).

Each shortcut (fewer calls for the common grey 8-bit frame, the chunked histogram scan, the
background ring by cached indices, the bright bands by one comparison) is checked against the
general path, or against the straightforward computation it replaces, on seeded random inputs,
with ``==`` (no tolerance): the centroid, clutter and real-LED studies of ``docs/detection.md``
were run before these shortcuts and their figures stay valid only while the outputs are the same.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from markercl.detect import DetectorConfig
from markercl.detect.background import _ring
from markercl.detect.stats import (
    NOISE_LAG_PX,
    _diff_noise,
    _grey_u8_levels,
    _hist_quantile,
    _median_level,
    image_statistics,
)
from markercl.detect.windows import _bright_bands


def _reference_quantile(hist, total, p, first_half_width=False):
    """The scan as it was before the chunked one: the whole histogram as a list, from the low end."""
    target = p * total
    acc = 0.0
    values = hist.tolist() if isinstance(hist, np.ndarray) else list(hist)
    for i, h in enumerate(values):
        if acc + h >= target and h > 0:
            if i == 0 and first_half_width:
                return 0.5 * (target - acc) / h
            return i - 0.5 + (target - acc) / h
        acc += h
    return float(len(values) - 1)


def _random_frame(rng, H, W):
    """A grey uint8 frame: a background level, Gaussian noise of random size, a few bright spots and
    clipped pixels, so that the medians fall in and beyond the first chunks of the histograms."""
    bg = rng.uniform(0, 200)
    sigma = rng.choice([0.0, 0.4, 1.5, 6.0, 40.0])
    img = bg + sigma * rng.standard_normal((H, W))
    for _ in range(rng.integers(0, 4)):
        y, x = rng.integers(0, H), rng.integers(0, W)
        img[max(y - 2, 0) : y + 3, max(x - 2, 0) : x + 3] += rng.uniform(50, 400)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", range(40))
def test_grey_u8_levels_equal_the_general_functions(seed):
    rng = np.random.default_rng(seed)
    H, W = int(rng.integers(3, 80)), int(rng.integers(3, 400))
    img = _random_frame(rng, H, W)
    step = max(1, H // max(1, min(H, int(math.ceil(10000.0 / W)))))
    rows = img[step // 2 :: step]
    lag = NOISE_LAG_PX if W > 2 * NOISE_LAG_PX else 1
    sub, nbr, far_a, far_b = rows[:, : W - 1], rows[:, 1:], rows[:, : W - lag], rows[:, lag:]
    general = (
        _median_level(sub, True),
        max(_diff_noise(sub, nbr, True), _diff_noise(far_a, far_b, True)),
    )
    assert _grey_u8_levels(sub, nbr, far_a, far_b) == general


@pytest.mark.parametrize("seed", range(20))
def test_grey_u8_statistics_equal_the_16_bit_path(seed):
    # the same 8-bit data in a 16-bit array take the general path (np.bincount, the generic medians)
    rng = np.random.default_rng(100 + seed)
    img = _random_frame(rng, int(rng.integers(20, 300)), int(rng.integers(20, 500)))
    cfg = DetectorConfig(bit_depth=8)
    a, b = image_statistics(img, cfg), image_statistics(img.astype(np.uint16), cfg)
    assert (a.background, a.noise, a.full_scale, a.saturation_level, a.threshold) == (
        b.background,
        b.noise,
        b.full_scale,
        b.saturation_level,
        b.threshold,
    )


@pytest.mark.parametrize("seed", range(30))
def test_chunked_hist_quantile_equals_the_full_scan(seed):
    rng = np.random.default_rng(200 + seed)
    n = int(rng.integers(1, 700))
    hist = rng.integers(0, 50, n) * (rng.random(n) < rng.uniform(0.05, 1.0))
    if seed % 3 == 0:
        hist = hist.astype(np.float32)  # as cv2.calcHist gives them
    total = float(hist.sum())
    for p in (0.5, rng.uniform(0.0, 1.0), 1.0):
        for half in (False, True):
            want = _reference_quantile(hist, total, p, half)
            assert _hist_quantile(hist, total, p, half) == want
            assert _hist_quantile(hist.tolist(), total, p, half) == want
    # nothing in it (a quantile past its end)
    assert _hist_quantile(np.zeros(70), 1.0, 0.5) == _reference_quantile(np.zeros(70), 1.0, 0.5) == 69.0


@pytest.mark.parametrize("n, m", [(3, 3), (5, 9), (15, 15), (21, 8), (40, 33)])
def test_ring_indices_are_the_border_in_mask_order(n, m):
    rng = np.random.default_rng(n * m)
    Gb = rng.standard_normal((n, m))
    border = np.zeros((n, m), dtype=bool)
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    index, basis, N, _ = _ring(n, m, -(m // 2), -(n // 2))
    assert np.array_equal(Gb.take(index), Gb[border])
    ys, xs = np.nonzero(border)
    assert np.array_equal(basis[:, 1], xs - m // 2) and np.array_equal(basis[:, 2], ys - n // 2)
    assert N[0][0] == border.sum()


def test_bright_bands_compare_float32_levels_in_float64():
    # a level that a float32 comparison would round onto the threshold is above it, as in Python
    img = np.zeros((64, 64), dtype=np.float32)
    img[37, 20] = 0.5
    cfg = DetectorConfig(threshold=0.5 - 1e-12)
    assert not np.float32(0.5) > np.float32(cfg.threshold)  # the trap this test is about
    _, bands, _ = _bright_bands(img, cfg)
    assert bands == [37 // cfg.block]
    # and a level at the threshold is not above it
    _, bands, _ = _bright_bands(img, DetectorConfig(threshold=0.5))
    assert bands == []


def test_config_limits_kept_per_configuration_object():
    from markercl.detect.blobs import _config_limits
    from markercl.detect.limits import config_limits

    a, b = DetectorConfig(), DetectorConfig(max_extent_px=17, max_area=90)
    for cfg in (a, b, a, a, b, DetectorConfig(max_extent_px=18)):
        assert _config_limits(cfg) == config_limits(cfg)
    assert _config_limits(b).max_extent_px == 17 and _config_limits(a).max_extent_px != 17
