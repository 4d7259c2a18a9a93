"""The compiled window pass (``markercl.detect._window_numba``) against the Python detection (issue 16).

The Python pass stays the reference: the compiled one must decide every window the same way
(the same blobs, the same rejections with the same reasons and details) and give the same numbers
to rounding (its sums run in another order than numpy's matrix products). Checked on seeded
frames of every kind a window meets: sharp and wide spots, elongated ones, faint ones, spots at
the image's edge, on a sloping background, clipped ones and hot pixels (handed back to Python),
two lights in one window, 8- and 16-bit, whole frames and regions of interest, every centroid and
background option.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from markercl.detect import DetectorConfig, Roi, _kernels, detect_blobs
from markercl.detect import segment as seg
from markercl.sim.render import Spots, render_signal
from markercl.solver import _scalar

pytest.importorskip("numba")

K = _kernels.load()


def _frame(rng, H=150, W=200, bits=8):
    """A grey frame: a background (level, slope), a few spots of random size, shape and brightness
    (some clipped, some faint, some at the border, sometimes two close together), hot pixels, noise."""
    n = int(rng.integers(1, 6))
    uv = np.column_stack([rng.uniform(-2, W + 1, n), rng.uniform(-2, H + 1, n)])
    if n > 1 and rng.random() < 0.3:  # two lights a few pixels apart: one window, two components
        uv[1] = uv[0] + rng.uniform(-7, 7, 2)
    s_major = rng.choice([0.6, 0.9, 1.3, 2.0, 3.5], n) * rng.uniform(0.9, 1.1, n)
    sigma = np.column_stack([s_major, s_major / rng.choice([1.0, 1.0, 1.6, 3.0], n)])
    peak = rng.choice([0.04, 0.15, 0.5, 0.9, 1.6], n)
    spots = Spots.make(uv, sigma, peak=peak, angle=rng.uniform(0, np.pi, n))
    yy, xx = np.mgrid[0:H, 0:W]
    bg = rng.uniform(0.0, 0.12) + rng.choice([0.0, 0.0, 4e-4]) * (xx - W / 2) + rng.choice([0.0, 3e-4]) * yy
    img = render_signal(W, H, spots, background=bg)
    for _ in range(int(rng.integers(0, 4))):
        img[rng.integers(0, H), rng.integers(0, W)] += rng.uniform(0.2, 1.0)
    full = (1 << bits) - 1
    img = img * full + rng.choice([0.5, 2.0, 5.0]) * rng.standard_normal((H, W))
    return np.clip(np.rint(img), 0, full).astype(np.uint8 if bits == 8 else np.uint16)


def _both(image, config, roi=None, limits=None):
    """The detection with the Python pass and with the compiled one."""
    before = _scalar.set_compiled(False)
    try:
        ref = detect_blobs(image, config, roi=roi, limits=limits)
    finally:
        _scalar.set_compiled(before)
    return ref, detect_blobs(image, config, roi=roi, limits=limits)


def _assert_same(ref, got):
    assert len(got) == len(ref)
    assert got.rejected_reason == ref.rejected_reason
    assert got.rejected_detail == ref.rejected_detail
    np.testing.assert_allclose(got.rejected_uv, ref.rejected_uv, rtol=0, atol=1e-9)
    if len(ref) == 0:
        return
    np.testing.assert_allclose(got.uv, ref.uv, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.cov, ref.cov, rtol=1e-9, atol=1e-15)
    for name in ("flux", "peak", "background", "sigma_px", "angle"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-10, atol=1e-10, err_msg=name)
    for name in ("area", "saturated", "at_edge", "bbox"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)


CONFIGS = [
    DetectorConfig(),
    DetectorConfig(centroid="weighted"),
    DetectorConfig(centroid="binary", background="plane"),
    DetectorConfig(background="constant", min_area=1),
    DetectorConfig(background="plane", window_sigmas=4.0, min_window_px=4),
]


@pytest.mark.parametrize("seed", range(60))
def test_frames_detected_the_same(seed):
    rng = np.random.default_rng(seed)
    bits = 8 if seed % 3 else 16
    img = _frame(rng, bits=bits)
    cfg = CONFIGS[seed % len(CONFIGS)]
    if bits == 16:
        cfg = dataclasses.replace(cfg, bit_depth=16)
    _assert_same(*_both(img, cfg))


@pytest.mark.parametrize("seed", range(15))
def test_regions_of_interest_detected_the_same(seed):
    # a region of interest is a strided view of the frame (another compiled specialisation)
    rng = np.random.default_rng(1000 + seed)
    img = _frame(rng, H=160, W=220)
    roi = Roi(
        int(rng.integers(0, 60)), int(rng.integers(0, 50)), int(rng.integers(120, 220)), int(rng.integers(100, 160))
    )
    _assert_same(*_both(img, DetectorConfig(), roi=roi))


def _windows(rng, n_frames):
    """``(view, window, thr, params)`` of the windows the detection of seeded frames cuts."""
    from markercl.detect.limits import config_limits
    from markercl.detect.windows import _band_windows, _bright_bands

    out = []
    for _ in range(n_frames):
        img = _frame(rng)
        cfg = DetectorConfig()
        stats, bands, flat = _bright_bands(img, cfg)
        if not bands:
            continue
        ctx = seg._Ctx(
            view=img,
            stats=stats,
            config=cfg,
            thr=stats.threshold,
            gain=0.0,
            found=[],
            rejected=[],
            limits=config_limits(cfg),
        )
        for y0, y1, x0, x1, _, _ in _band_windows(flat, bands, stats.threshold, int(cfg.block), 1):
            out.append((img, (y0, y1, x0, x1), stats.threshold, ctx))
    return out


def test_each_outcome_of_the_compiled_pass_occurs_and_agrees_with_python():
    """Window by window: what the compiled pass measured is what the Python pass finds in that window,
    and each of its outcomes (measured, too small, handed back) occurs on these frames."""
    rng = np.random.default_rng(7)
    codes = {K.EMPTY: 0, K.TOO_SMALL: 0, K.MEASURED: 0, K.FALLBACK: 0}
    for img, (y0, y1, x0, x1), thr, ctx in _windows(rng, 40):
        o = K.segment_window(img, 0, 0, *img.shape, y0, y1, x0, x1, thr, seg._kernel_params(ctx))
        codes[int(o[0])] += 1
        py = seg._Ctx(**{**ctx.__dict__, "found": [], "rejected": []})
        seg._segment_window(py, y0, y1, x0, x1)
        if o[0] == K.MEASURED:
            mine = seg._Ctx(**{**ctx.__dict__, "found": [], "rejected": []})
            seg._from_kernel(mine, o.tolist())
            assert len(mine.found) == len(py.found) and [r[2] for r in mine.rejected] == [r[2] for r in py.rejected]
            if py.found:
                (r, area, box, at, *_), (q, area_q, box_q, at_q, *_) = mine.found[0], py.found[0]
                assert (area, box) == (area_q, box_q)
                assert at == pytest.approx(at_q, abs=1e-12)
                assert (r["u"], r["v"]) == pytest.approx((q["u"], q["v"]), abs=1e-9)
                assert r["cov"] == pytest.approx(q["cov"], rel=1e-9)
                assert r["flux"] == pytest.approx(q["flux"], rel=1e-12)
                assert (r["at_edge"], r["saturated"]) == (q["at_edge"], q["saturated"])
        elif o[0] == K.TOO_SMALL:
            assert [r[2] for r in py.rejected] == ["too_small"] and not py.found
    assert codes[K.MEASURED] >= 20 and codes[K.FALLBACK] >= 3 and codes[K.TOO_SMALL] >= 1, codes


def test_clipped_spot_and_two_lights_are_handed_back():
    img = np.full((60, 80), 10, dtype=np.uint8)
    img[20:25, 20:25] = 255  # a clipped plateau
    img[40:43, 50:53] = 120  # two lights in one window (three columns apart)
    img[40:43, 57:60] = 120
    cfg = DetectorConfig()
    from markercl.detect.limits import config_limits
    from markercl.detect.stats import ImageStats

    stats = ImageStats(background=10.0, noise=1.0, full_scale=255.0, saturation_level=255.0, threshold=30.0)
    ctx = seg._Ctx(
        view=img, stats=stats, config=cfg, thr=30.0, gain=0.0, found=[], rejected=[], limits=config_limits(cfg)
    )
    p = seg._kernel_params(ctx)

    def code(*window):
        return K.segment_window(img, 0, 0, 60, 80, *window, 30.0, p)[0]

    assert code(15, 30, 15, 30) == K.FALLBACK
    assert code(35, 48, 45, 65) == K.FALLBACK
    assert code(35, 48, 45, 55) == K.MEASURED
    assert code(0, 10, 0, 10) == K.EMPTY
    # the same light seen through a view (a region of interest): the same numbers, in view pixels
    o = K.segment_window(img, 0, 0, 60, 80, 35, 48, 45, 55, 30.0, p)
    ov = K.segment_window(img, 30, 40, 30, 40, 5, 18, 5, 15, 30.0, p)
    assert ov[0] == K.MEASURED
    np.testing.assert_allclose(ov[[1, 2, 8, 9]], o[[1, 2, 8, 9]] - [40, 30, 40, 30], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ov[10:], o[10:])


def test_threshold_comparison_as_cv2_compare():
    # the compiled pass compares the raw values with the threshold as cv2.compare(CMP_GT) does
    import cv2

    rng = np.random.default_rng(3)
    for dtype, top in ((np.uint8, 255), (np.uint16, 4095)):
        img = rng.integers(0, top + 1, (30, 30)).astype(dtype)
        for thr in (0.0, 17.0, 17.5, 17.999, 100.25, float(top) - 0.5):
            mask = cv2.compare(img, thr, cv2.CMP_GT) > 0
            assert np.array_equal(mask, img > thr)


def test_switched_off_with_the_closed_form():
    before = _scalar.set_compiled(False)
    try:
        assert seg._window_kernel(np.zeros((4, 4), np.uint8), DetectorConfig()) is None
    finally:
        _scalar.set_compiled(before)
    assert seg._window_kernel(np.zeros((4, 4), np.uint8), DetectorConfig()) is K
    assert seg._window_kernel(np.zeros((4, 4, 3), np.uint8), DetectorConfig()) is None  # colour: Python
    assert seg._window_kernel(np.zeros((4, 4), np.float32), DetectorConfig()) is None
    assert seg._window_kernel(np.zeros((4, 4), np.uint8), DetectorConfig(centroid="contour")) is None
    assert seg._window_kernel(np.zeros((4, 8), np.uint8)[:, ::2], DetectorConfig()) is None  # strided: Python


@pytest.mark.parametrize("seed", range(30))
def test_compiled_grey_statistics_are_the_python_ones_bit_for_bit(seed):
    """The background and noise of a grey 8-bit frame's sampled rows: counts and scans, no rounding to differ."""
    from markercl.detect.stats import NOISE_LAG_PX, _grey_u8_levels

    rng = np.random.default_rng(500 + seed)
    H, W = int(rng.integers(3, 200)), int(rng.integers(2, 500))
    img = np.clip(
        rng.uniform(0, 220) + rng.choice([0.0, 0.4, 2.0, 9.0, 60.0]) * rng.standard_normal((H, W)), 0, 255
    ).astype(np.uint8)
    if seed % 4 == 0:
        img[:, : W // 3] = 255  # a clipped band: medians in the histogram's last chunk
    step = int(rng.integers(1, 5))
    rows = img[step // 2 :: step]
    lag = NOISE_LAG_PX if W > 2 * NOISE_LAG_PX else 1
    ref = _grey_u8_levels(rows[:, : W - 1], rows[:, 1:], rows[:, : W - lag], rows[:, lag:])
    assert K.grey_u8_levels(rows, lag) == ref
