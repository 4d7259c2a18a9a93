"""LED blob detection: centroids, uncertainty, filters, thresholds (markercl.detect.blobs)."""

from __future__ import annotations

import numpy as np
import pytest

from markercl.detect import DetectorConfig, Roi, detect_blobs
from markercl.detect.blobs import block_max, bright_blocks, hue_from_bgr, image_statistics
from markercl.sim.render import HotPixels, SensorNoise, Spots, render_image
from tests.tolerances import (
    CENTROID_CHI2_MEAN,
    CENTROID_MEAN_PX,
    CENTROID_P95_PX,
    NOISEFREE_CENTROID_PX,
    SINGLE_SPOT_PX,
    SLOPE_BIAS_PX,
    TOPHAT_TRUNCATION_PX,
)

# Paper-like LED spots (Dugas et al. Section 4, the simulator's defaults): blur sigma ~1 px
# (optics 1.0 px and a 3 mm emitter at 5 m), peak 0.8 of full scale at 5 m falling as 1/d^2 over
# 3.5-6.5 m (0.47 .. 1.6, the nearest saturated), ambient 1 %, 1.5 grey levels of read noise,
# 2 of black level, 4000 e- full well, 8 bit.
PAPER_NOISE = SensorNoise(full_well_e=4000.0, read_noise=1.5 / 255, black_level=2 / 255)


def paper_spots(rng, n, width, height, spacing=40):
    gx, gy = np.meshgrid(
        np.arange(spacing // 2 + 8, width - spacing // 2, spacing),
        np.arange(spacing // 2 + 8, height - spacing // 2, spacing),
    )
    grid = np.column_stack([gx.ravel(), gy.ravel()]).astype(float)[:n]
    uv = grid + rng.uniform(-4, 4, grid.shape)
    d = rng.uniform(3.5, 6.5, len(uv))
    sigma = np.sqrt(1.0 + (0.5 * 0.003 * 1300 / d / 2) ** 2)
    return Spots.make(uv, sigma, peak=0.8 * (5.0 / d) ** 2)


def match(blobs, uv_true, tol=2.0):
    """Index of the blob nearest each true centre (-1 if none within tol)."""
    if len(blobs) == 0:
        return np.full(len(uv_true), -1)
    d = np.linalg.norm(blobs.uv[:, None, :] - uv_true[None, :, :], axis=2)
    j = d.argmin(axis=0)
    return np.where(d[j, np.arange(len(uv_true))] < tol, j, -1)


def centroid_errors(method, seed=4, frames=40, **cfg):
    rng = np.random.default_rng(seed)
    errs, chi2 = [], []
    config = DetectorConfig(centroid=method, **cfg)
    for _ in range(frames):
        sp = paper_spots(rng, 20, 240, 180)
        img = render_image(240, 180, sp, background=0.01, noise=PAPER_NOISE, rng=rng)
        b = detect_blobs(img, config)
        j = match(b, sp.uv_px)
        assert np.all(j >= 0), "every LED spot is detected"
        e = b.uv[j] - sp.uv_px
        errs.append(np.linalg.norm(e, axis=1))
        chi2.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(b.cov[j]), e)[~b.saturated[j]])
    return np.concatenate(errs), np.concatenate(chi2)


def test_paper_like_centroid_error_meets_the_issue_targets():
    e, _ = centroid_errors("windowed")
    assert e.size >= 700
    assert e.mean() < CENTROID_MEAN_PX, e.mean()
    assert np.percentile(e, 95) < CENTROID_P95_PX, np.percentile(e, 95)


def test_plain_weighted_centroid_also_meets_them_and_binary_is_clearly_worse():
    e_w, _ = centroid_errors("weighted")
    e_b, _ = centroid_errors("binary")
    assert e_w.mean() < CENTROID_MEAN_PX and np.percentile(e_w, 95) < CENTROID_P95_PX
    # the binary centroid of the same components is at least twice as far off (issue: "about three times")
    assert e_b.mean() > 2.0 * e_w.mean(), (e_b.mean(), e_w.mean())


def test_covariance_predicts_the_scatter():
    _, chi2 = centroid_errors("windowed", seed=5, min_sigma_px=0.0)
    assert chi2.size > 400
    lo, hi = CENTROID_CHI2_MEAN
    assert lo < chi2.mean() < hi, chi2.mean()


@pytest.mark.parametrize("method", ["windowed", "weighted"])
@pytest.mark.parametrize("sigma", [0.8, 1.2, 2.5])
def test_noise_free_isolated_spot_is_exact(method, sigma):
    rng = np.random.default_rng(6)
    for _ in range(10):
        uv = rng.uniform(30, 50, size=2)
        img = render_image(80, 80, Spots.make(uv, sigma, peak=0.6), bit_depth=None)
        b = detect_blobs(img, DetectorConfig(centroid=method, threshold=0.02))
        assert len(b) == 1
        tol = NOISEFREE_CENTROID_PX if method == "windowed" else TOPHAT_TRUNCATION_PX
        assert np.max(np.abs(b.uv[0] - uv)) < tol


def test_elongated_rotated_spot():
    rng = np.random.default_rng(7)
    for _ in range(10):
        uv = rng.uniform(30, 50, size=2)
        sp = Spots.make(uv, np.array([[2.0, 1.0]]), peak=0.6, angle=rng.uniform(0, np.pi))
        b = detect_blobs(render_image(80, 80, sp, bit_depth=None), DetectorConfig(threshold=0.02))
        assert len(b) == 1 and np.max(np.abs(b.uv[0] - uv)) < NOISEFREE_CENTROID_PX
        assert b.elongation[0] == pytest.approx(2.0, rel=0.15)


def test_saturated_and_bloomed_spots_are_kept_flagged_and_accurate():
    rng = np.random.default_rng(8)
    errs = []
    for _ in range(20):
        sp = Spots.make(rng.uniform(30, 50, size=(1, 2)), 1.0, peak=rng.uniform(3.0, 8.0))
        img = render_image(80, 80, sp, background=0.01, noise=PAPER_NOISE, rng=rng, bloom=0.3)
        b = detect_blobs(img)
        assert len(b) == 1 and b.saturated[0]
        errs.append(np.linalg.norm(b.uv[0] - sp.uv_px[0]))
        infl = detect_blobs(img, DetectorConfig(min_sigma_px=0.0)).cov[0]
        plain = detect_blobs(img, DetectorConfig(min_sigma_px=0.0, saturated_inflation=1.0)).cov[0]
        np.testing.assert_allclose(infl, DetectorConfig().saturated_inflation * plain)  # inflated uncertainty
    assert np.mean(errs) < CENTROID_MEAN_PX


def test_hot_pixels_and_lamps_are_rejected_leds_found():
    rng = np.random.default_rng(9)
    leds = Spots.make([[100.3, 80.6], [160.2, 82.1]], 1.0, peak=0.7)
    lamp = Spots.make([[60.0, 150.0]], np.array([[20.0, 16.0]]), peak=0.9)
    hot = HotPixels.random(240, 200, 30, rng)
    img = render_image(240, 200, Spots.concat(leds, lamp), background=0.01, noise=PAPER_NOISE, rng=rng, hot_pixels=hot)
    b = detect_blobs(img)
    assert np.all(match(b, leds.uv_px, tol=0.3) >= 0)
    assert len(b) == 2, b.uv
    assert "too_small" in b.rejected_reason
    assert {"too_large", "too_wide"} & set(b.rejected_reason)


def test_led_in_front_of_a_lamp_is_found_by_the_sharp_spot_search():
    rng = np.random.default_rng(10)
    errs = []
    for _ in range(15):
        led = Spots.make(rng.uniform(55, 65, size=(1, 2)), 1.0, peak=0.6)
        lamp = Spots.make([[60.0 + rng.uniform(10, 25), 60.0]], 12.0, peak=0.5)
        img = render_image(120, 120, Spots.concat(led, lamp), background=0.01, noise=PAPER_NOISE, rng=rng)
        b = detect_blobs(img)
        j = match(b, led.uv_px, tol=1.0)
        assert j[0] >= 0
        errs.append(np.linalg.norm(b.uv[j[0]] - led.uv_px[0]))
    assert np.mean(errs) < CENTROID_MEAN_PX


def test_background_slope_is_removed():
    """A spot on a linear ramp: with a constant background the plain centroid is pulled up the slope
    (by slope x sum_window x^2 / flux, ~0.07 px here); the plane fitted when the slope is significant
    removes it."""
    rng = np.random.default_rng(11)
    ramp = (np.arange(60)[None, :] * (0.3 / 255)).repeat(60, axis=0)  # 0.3 grey levels per pixel
    e_auto, e_const = [], []
    for _ in range(30):
        uv = rng.uniform(27, 33, size=(1, 2))
        img = render_image(60, 60, Spots.make(uv, 1.0, peak=0.5), background=0.01 + ramp, noise=PAPER_NOISE, rng=rng)
        for bg, acc in (("auto", e_auto), ("constant", e_const)):
            b = detect_blobs(img, DetectorConfig(centroid="weighted", background=bg))
            j = match(b, uv, tol=1.0)
            assert j[0] >= 0
            acc.append(b.uv[j[0], 0] - uv[0, 0])
    assert abs(np.mean(e_auto)) < SLOPE_BIAS_PX, np.mean(e_auto)
    assert np.mean(e_const) > 0.5 * 0.3 * 196 / (0.5 * 2 * np.pi * 255), np.mean(e_const)  # half the predicted bias


def test_roi_gives_full_image_coordinates_and_the_same_centroids():
    rng = np.random.default_rng(12)
    sp = Spots.make([[50.2, 40.7], [150.6, 120.3], [200.1, 30.4]], 1.1, peak=0.7)
    img = render_image(240, 180, sp, background=0.01, noise=PAPER_NOISE, rng=rng)
    full = detect_blobs(img)
    part = detect_blobs(img, roi=Roi(120, 90, 240, 180))
    assert len(full) == 3 and len(part) == 1
    assert part.roi == Roi(120, 90, 240, 180)
    j = match(full, part.uv)
    np.testing.assert_allclose(part.uv[0], full.uv[j[0]], atol=0.05)


def test_spot_at_the_border_is_flagged():
    img = render_image(100, 80, Spots.make([[1.2, 40.0], [50.0, 40.0]], 1.0, peak=0.8), bit_depth=8)
    b = detect_blobs(img, DetectorConfig(threshold=20))
    edge = b.at_edge[match(b, np.array([[1.2, 40.0]]), tol=1.5)[0]]
    assert edge and not b.at_edge[match(b, np.array([[50.0, 40.0]]))[0]]


def test_blank_and_nan_images():
    assert len(detect_blobs(np.zeros((60, 80), np.uint8))) == 0
    f = np.zeros((60, 80))
    f[10, 10] = np.nan
    f += render_image(80, 60, Spots.make([[40.0, 30.0]], 1.0, peak=0.5), bit_depth=None)
    b = detect_blobs(f)
    assert len(b) == 1 and np.all(np.isfinite(b.uv)) and np.all(np.isfinite(b.cov))


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="shape"):
        detect_blobs(np.zeros((10, 10, 2), np.uint8))
    with pytest.raises(ValueError, match="int32"):
        detect_blobs(np.zeros((10, 10), np.int32))
    with pytest.raises(ValueError, match="centroid"):
        DetectorConfig(centroid="median")


def test_automatic_threshold_8_bit_16_bit_and_12_bit_in_16():
    rng = np.random.default_rng(13)
    sp = Spots.make([[60.0, 50.0]], 1.0, peak=0.6)
    img8 = render_image(120, 100, sp, background=0.02, noise=PAPER_NOISE, rng=rng)
    st8 = image_statistics(img8)
    assert st8.full_scale == 255
    assert st8.background == pytest.approx(0.02 * 255 + 2, abs=0.5)
    assert st8.noise == pytest.approx(np.hypot(1.5, np.sqrt(0.02 * 4000) / 4000 * 255), rel=0.15)
    img16 = render_image(120, 100, sp, background=0.02, noise=PAPER_NOISE, rng=rng, bit_depth=16)
    img12 = (img16 >> 4).astype(np.uint16)  # a 12-bit sensor in a 16-bit file
    for img, fs in ((img16, 65535), (img12, 4095)):
        st = image_statistics(img)
        assert st.full_scale == fs
        b = detect_blobs(img)
        assert len(b) == 1 and np.linalg.norm(b.uv[0] - sp.uv_px[0]) < SINGLE_SPOT_PX
    assert len(detect_blobs(img8, DetectorConfig(threshold=250))) == 0  # a fixed threshold above the spot


@pytest.mark.parametrize("read_noise", [0.6, 1.5, 3.0])
def test_the_same_data_in_coarser_grids_gives_the_same_statistics_and_centroids(read_noise, rng):
    """8-bit data stored as 16 bit (x 257, << 8), as a 12-bit sensor's MSB-aligned values (x 16) and as
    float / 255: the statistics are those of the 8-bit data scaled, the centroids the same. (Measured on
    the raw levels the noise came out 30 % high at 1.5 levels.)"""
    sp = Spots.make([[60.3, 50.6], [150.7, 90.2], [240.1, 40.8]], [1.0, 1.3, 0.9], peak=[0.6, 0.3, 0.9])
    noise = SensorNoise(full_well_e=4000.0, read_noise=read_noise / 255, black_level=2 / 255)
    img8 = render_image(320, 200, sp, background=0.02, noise=noise, rng=rng)
    st8, b8 = image_statistics(img8), detect_blobs(img8)
    assert len(b8) == 3
    msb = img8.astype(np.uint16) << 8
    msb[:, 5] = 65535  # a sensor writing 65535 for saturated pixels (a bad column, in every sampled row): off the grid
    for img, unit in (
        (img8.astype(np.uint16) * 257, 257.0),
        (img8.astype(np.uint16) << 8, 256.0),
        (img8.astype(np.uint16) * 16, 16.0),
        (img8.astype(np.float32) / 255, 1 / 255),
        (msb, 256.0),
    ):
        cfg = DetectorConfig()
        st = image_statistics(img, cfg)
        exact = img is not msb  # the bad column adds one bright pixel and two large differences per sampled row
        assert st.background / unit == pytest.approx(st8.background, rel=1e-6 if exact else 2e-3)
        assert st.noise / unit == pytest.approx(st8.noise, rel=1e-6 if exact else 2e-2)
        b = detect_blobs(img, cfg)
        np.testing.assert_allclose(b.uv, b8.uv, atol=1e-6 if exact else 2e-3)
        # the shot-noise gain is full scale / full well: 65535 and 4095 (x 16 fits 12 bits) are 257 and
        # 16.06, not 256 and 16, times 255 (0.4 % apart)
        np.testing.assert_allclose(b.sigma, b8.sigma, rtol=1e-6 if exact and unit in (257.0, 1 / 255) else 2e-2)


def test_a_noise_free_image_with_flat_levels_is_not_taken_for_coarse_data():
    """A synthetic 16-bit image: flat background, no noise, LED plateaus in the sampled rows. Its few
    level steps are not a quantisation grid: the noise stays at its floor and the LEDs are found."""
    img = np.full((200, 320), 1000, np.uint16)
    img[98:103, 100:105] = 40000  # row 100 is sampled (every 14th row from 7 on this image)
    img[98:103, 200:206] = 30000
    st = image_statistics(img)
    assert st.noise == pytest.approx(0.5)
    b = detect_blobs(img)
    assert len(b) == 2
    np.testing.assert_allclose(np.sort(b.uv[:, 0]), [102.0, 202.5], atol=1e-9)


def test_colour_image_blob_colour_and_centroid():
    rng = np.random.default_rng(14)
    red, green = (0.04, 0.12, 1.0), (0.15, 1.0, 0.12)
    sp = Spots.make([[40.3, 40.6], [90.2, 41.1]], 1.0, peak=0.7, color_bgr=np.array([red, green]))
    img = render_image(140, 80, sp, background=0.01, noise=PAPER_NOISE, rng=rng, color=True)
    b = detect_blobs(img)
    assert len(b) == 2 and b.color_bgr.shape == (2, 3)
    j = match(b, sp.uv_px)
    assert np.max(np.linalg.norm(b.uv[j] - sp.uv_px, axis=1)) < SINGLE_SPOT_PX
    hues = b.hue_deg[j]
    assert abs((hues[0] + 180) % 360 - 180) < 15  # red
    assert abs(hues[1] - 120) < 15  # green
    np.testing.assert_allclose(hue_from_bgr([[1, 0, 0], [0, 1, 0], [0, 0, 1]]), [240, 120, 0])


@pytest.mark.parametrize("color", [False, True])
def test_windows_cut_from_bright_bands_find_what_block_groups_find(color, rng, monkeypatch):
    """With few bright bands, detection cuts its windows from runs of bright bands and columns; with
    many, from 8-connected groups of bright blocks. Both give the same blobs, bit for bit, on frames
    with LEDs, a lamp, a reflection, small lights and hot pixels (the lamp's neighbourhood may add
    rejected noise pixels, which is why only accepted blobs are compared)."""
    import markercl.detect.blobs as blobs_mod

    for _ in range(6):
        n = int(rng.integers(2, 6))
        uv = np.column_stack([rng.uniform(20, 460, n), rng.uniform(20, 300, n)])
        spots = Spots.concat(
            Spots.make(uv, rng.uniform(0.8, 1.6, n), peak=rng.uniform(0.2, 1.4, n), angle=rng.uniform(0, 3, n)),
            Spots.make([rng.uniform(60, 420, 2)], np.array([[14.0, 10.0]]), peak=0.8),  # a lamp
            Spots.make([uv[0] + [3.0, 30.0]], np.array([[3.0, 1.2]]), flux=0.05 * 2 * np.pi * 1.6, angle=1.5),
        )
        img = render_image(
            480,
            800,
            spots,
            background=0.02,
            noise=PAPER_NOISE,
            rng=rng,
            color=color,
            hot_pixels=HotPixels.random(480, 800, 6, rng),
        )
        _, bright, _ = blobs_mod._bright_bands(img, DetectorConfig())
        assert 0 < len(bright) and not blobs_mod._many_bands(bright, img, DetectorConfig())  # the band path
        bands = detect_blobs(img)
        monkeypatch.setattr(blobs_mod, "_GATHER_BANDS_FRACTION", 0.0)  # every frame takes the block path
        groups = detect_blobs(img)
        monkeypatch.undo()
        assert len(bands) == len(groups) >= 2
        for f in ("uv", "cov", "flux", "peak", "sigma_px", "area", "bbox", "saturated", "at_edge"):
            np.testing.assert_array_equal(getattr(bands, f), getattr(groups, f), err_msg=f)


@pytest.mark.parametrize("block", [8, 4, 6, 16])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize(
    "shape,n_bright",
    [((37, 53), 3), ((40, 64, 3), 2), ((9, 17), 1), ((120, 96), 0), ((120, 96), 40), ((61, 70, 3), 30)],
)
def test_bright_blocks_equal_thresholded_block_max(shape, n_bright, dtype, block, rng):
    """The gathered-bands pass gives the blocks whose maximum exceeds the threshold, for few bright
    pixels (gathered bands, a partial last band) and many (the whole-frame path), grey and colour,
    whole images and region-of-interest views."""
    scale = {np.uint8: 1, np.uint16: 16, np.float32: 1 / 255}[dtype]
    img = (rng.integers(0, 12, size=shape) * scale).astype(dtype)
    flat = img.reshape(shape[0], -1)
    for k in rng.choice(flat.size, n_bright, replace=False):
        flat.flat[k] = np.asarray(200 * scale, dtype=dtype)
    cfg = DetectorConfig(block=block, threshold=100 * scale)
    for view in (img, img[3:, 2:]):
        got, stats = bright_blocks(view, cfg)
        assert stats.threshold == pytest.approx(100 * scale)
        np.testing.assert_array_equal(got, (block_max(view, block) > stats.threshold).astype(np.uint8))
        assert got.sum() > 0 or n_bright == 0


@pytest.mark.parametrize("shape", [(37, 53), (40, 64, 3), (9, 17)])
def test_block_max_matches_numpy(shape, rng):
    img = rng.integers(0, 255, size=shape).astype(np.uint8)
    got = block_max(img, 8)
    H, W = shape[:2]
    ref = np.zeros(((H + 7) // 8, (W + 7) // 8), np.uint8)
    for i in range(ref.shape[0]):
        for j in range(ref.shape[1]):
            ref[i, j] = img[8 * i : 8 * i + 8, 8 * j : 8 * j + 8].max()
    np.testing.assert_array_equal(got, ref)


def test_centroids_on_simulator_frames_meet_the_issue_targets():
    """The simulator's own paper-like frames (markercl.sim, 640x480 crops of the default camera model):
    every drawn LED is found, error against truth_centroids' projection within the issue's targets."""
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    cfg = SimConfig(frames=40, seed=8, width=640, height=480)
    rng = np.random.default_rng(cfg.seed)
    scene = build_scene(cfg, make_camera(cfg, "A", rng), make_camera(cfg, "B", rng), rng)
    errs = []
    for k in range(cfg.frames):
        fr = render_frame(scene, k)
        for ci, img in enumerate((fr.image_a, fr.image_b)):
            truth = fr.uv_px[ci][fr.visible[ci]]
            b = detect_blobs(img)
            j = match(b, truth)
            assert np.all(j >= 0)
            errs.append(np.linalg.norm(b.uv[j] - truth, axis=1))
    e = np.concatenate(errs)
    assert e.size == 160
    assert e.mean() < CENTROID_MEAN_PX and np.percentile(e, 95) < CENTROID_P95_PX, (e.mean(), np.percentile(e, 95))


def test_a_glow_whose_box_holds_another_lights_clipped_pixel_is_measured_not_a_crash():
    """A C-shaped glow round a clipped pixel that does not touch it: the glow's bounding box holds a
    clipped pixel, none of its own is clipped. Its window is centred on its own peak instead of the
    mean of no pixels (a NaN centre and a ValueError for the whole image, found in the clutter study's
    ``real_clutter`` run, frame 368)."""
    rng = np.random.default_rng(0)
    img = np.clip(rng.normal(10.0, 1.5, (240, 320)), 0, 255)
    yy, xx = np.mgrid[0:240, 0:320]
    r, ang = np.hypot(yy - 120, xx - 160), np.arctan2(yy - 120, xx - 160)
    img[(np.abs(r - 6) < 1.2) & (np.abs(ang) > 0.6)] = 100.0  # a C open to the right
    img[120, 160] = 255.0  # clipped, inside the C, not touching it
    blobs = detect_blobs(img.astype(np.uint8))
    assert np.all(np.isfinite(blobs.uv))
    assert len(blobs.uv) >= 1 and np.linalg.norm(blobs.uv - [160.0, 120.0], axis=1).min() < 6.0
