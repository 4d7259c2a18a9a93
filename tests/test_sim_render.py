"""Image formation of the simulator (markercl.sim.render)."""

from __future__ import annotations

import numpy as np
import pytest

from markercl.sim.render import HotPixels, SensorNoise, Spots, quantize, random_distractors, render_image, render_signal
from tests.tolerances import SIM_CENTROID_PX


def _centroid(img: np.ndarray, u: float, v: float, r: int) -> np.ndarray:
    """Intensity-weighted centroid in a (2r+1)^2 window around (u, v), pixel-centre origin."""
    i0, j0 = int(round(v)) - r, int(round(u)) - r
    w = img[i0 : i0 + 2 * r + 1, j0 : j0 + 2 * r + 1].astype(np.float64)
    jj, ii = np.meshgrid(np.arange(j0, j0 + 2 * r + 1), np.arange(i0, i0 + 2 * r + 1))
    return np.array([(w * jj).sum() / w.sum(), (w * ii).sum() / w.sum()])


@pytest.mark.parametrize("sigma", [0.7, 1.0, 1.6, 3.0])
def test_isolated_spot_centroid_is_its_centre(sigma):
    rng = np.random.default_rng(11)
    for _ in range(20):
        uv = rng.uniform(40, 60, size=2)
        img = render_image(100, 100, Spots.make(uv, sigma, peak=0.7), bit_depth=None)
        assert np.max(np.abs(_centroid(img, *uv, r=int(8 * sigma) + 2) - uv)) < SIM_CENTROID_PX


def test_elongated_rotated_spot_centroid_and_flux():
    rng = np.random.default_rng(12)
    for _ in range(20):
        uv = rng.uniform(30, 50, size=2)
        sp = Spots.make(uv, np.array([[2.5, 0.9]]), flux=12.0, angle=rng.uniform(0, np.pi))
        img = render_signal(80, 80, sp)
        assert np.max(np.abs(_centroid(img, *uv, r=20) - uv)) < SIM_CENTROID_PX
        assert img.sum() == pytest.approx(12.0, rel=1e-6)


def test_background_subtracted_centroid_with_16_bit_quantisation():
    uv = np.array([40.3, 37.71])
    img = render_image(80, 80, Spots.make(uv, 1.2, peak=0.8), background=0.05, bit_depth=16)
    bg = round(0.05 * 65535)
    assert img.dtype == np.uint16
    c = _centroid(img.astype(np.float64) - bg, *uv, r=10)
    assert np.max(np.abs(c - uv)) < SIM_CENTROID_PX


def test_point_sampling_would_not_pass():
    """The test above can fail: a point-sampled Gaussian of sigma 0.5 is biased by more."""
    u, v = 40.37, 40.0
    jj, ii = np.meshgrid(np.arange(80), np.arange(80))
    g = np.exp(-0.5 * ((jj - u) ** 2 + (ii - v) ** 2) / 0.45**2)
    assert abs(_centroid(g, u, v, 6)[0] - u) > SIM_CENTROID_PX


def test_flux_and_peak():
    sp = Spots.make([[20.0, 20.0], [50.0, 50.0]], [1.0, 2.0], peak=[0.5, 0.25])
    np.testing.assert_allclose(sp.peak, [0.5, 0.25])
    np.testing.assert_allclose(sp.flux, [0.5 * 2 * np.pi, 0.25 * 8 * np.pi])
    img = render_signal(80, 80, sp)
    assert img.sum() == pytest.approx(sp.flux.sum(), rel=1e-9)
    # pixel integral at the centre is below the continuous peak, close for sigma 2
    assert 0.9 * 0.25 < img[50, 50] < 0.25


def test_spot_partly_outside_is_cut_not_an_error():
    img = render_signal(40, 30, Spots.make([[-2.0, 15.0], [100.0, 100.0]], 1.5, peak=1.0))
    assert img.shape == (30, 40)
    assert 0 < img.sum() < 2 * np.pi * 1.5**2


def test_saturation_and_quantisation():
    sp = Spots.make([30.0, 30.0], 1.0, peak=3.0)
    img8 = render_image(60, 60, sp, bit_depth=8)
    assert img8.dtype == np.uint8 and img8.max() == 255
    f = render_image(60, 60, sp, bit_depth=None, saturation=False)
    assert f.max() > 2.0
    np.testing.assert_array_equal(quantize(np.array([-0.1, 0.5, 1.2]), 8), [0, 128, 255])


def test_blooming_spills_along_columns_only():
    sp = Spots.make([30.0, 30.0], 1.0, peak=20.0)
    plain = render_image(60, 60, sp, bit_depth=None, saturation=False)
    bloomed = render_image(60, 60, sp, bit_depth=None, saturation=False, bloom=0.5, bloom_length_px=4.0)
    diff = bloomed - plain
    assert diff[30 + 8, 30] > 0.1  # below the spot, same column
    assert diff[30, 30 + 8] == pytest.approx(0.0, abs=1e-9)  # beside it: nothing


def test_noise_statistics():
    rng = np.random.default_rng(5)
    noise = SensorNoise(full_well_e=1000.0, read_noise=0.01, black_level=0.02)
    img = render_image(200, 200, Spots.empty(), background=0.2, noise=noise, rng=rng, bit_depth=None)
    assert img.mean() == pytest.approx(0.22, abs=2e-3)
    expected_sd = np.sqrt(0.2 / 1000.0 + 0.01**2)
    assert img.std() == pytest.approx(expected_sd, rel=0.03)


def test_noise_needs_rng_and_is_deterministic():
    sp = Spots.make([20.0, 20.0], 1.0, peak=0.5)
    with pytest.raises(ValueError, match="rng"):
        render_image(40, 40, sp, noise=SensorNoise())
    a = render_image(40, 40, sp, noise=SensorNoise(), rng=np.random.default_rng(3))
    b = render_image(40, 40, sp, noise=SensorNoise(), rng=np.random.default_rng(3))
    c = render_image(40, 40, sp, noise=SensorNoise(), rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)


def test_colour_channels():
    sp = Spots.make([[10.0, 10.0], [30.0, 10.0]], 1.0, peak=0.5, color_bgr=[[1, 0, 0], [0, 0, 1]])
    img = render_signal(40, 20, sp, color=True)
    assert img.shape == (20, 40, 3)
    assert img[10, 10, 0] > 0.3 and img[10, 10, 2] == 0
    assert img[10, 30, 2] > 0.3 and img[10, 30, 0] == 0
    grey = render_signal(40, 20, sp)
    assert grey[10, 10] == pytest.approx(img[10, 10, 0])


def test_hot_pixels_fixed_pattern():
    hp = HotPixels.random(50, 40, 7, np.random.default_rng(1))
    img = render_signal(50, 40, Spots.empty(), hot_pixels=hp)
    assert np.count_nonzero(img) == 7
    np.testing.assert_allclose(img[hp.ij[:, 0], hp.ij[:, 1]], hp.level)


def test_distractors_kinds_and_reflections_below_leds():
    rng = np.random.default_rng(8)
    leds = np.array([[300.0, 200.0], [500.0, 210.0]])
    d = random_distractors(rng, 800, 600, 30, kinds=("reflection",), led_uv_px=leds, led_flux=[10.0, 10.0])
    assert len(d) == 30 and set(d.label) == {"reflection"}
    assert np.all(d.uv_px[:, 1] > 200.0) and np.all(d.flux < 10.0 * 0.2 + 1e-12)
    mixed = random_distractors(rng, 800, 600, 60)
    assert set(mixed.label) == {"reflection", "lamp", "blob"}
    assert render_signal(800, 600, mixed).max() > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(bit_depth=12), "bit_depth"),
        (dict(bloom=2.0), "bloom"),
        (dict(background=np.zeros((3, 3))), "background"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        render_image(20, 10, Spots.empty(), **kwargs)


def test_bad_spots():
    with pytest.raises(ValueError, match="finite"):
        Spots.make([np.nan, 1.0], 1.0, peak=1.0)
    with pytest.raises(ValueError, match="sigma"):
        Spots.make([1.0, 1.0], 0.0, peak=1.0)
    with pytest.raises(ValueError, match="exactly one"):
        Spots.make([1.0, 1.0], 1.0)
    with pytest.raises(ValueError, match="distractor kind"):
        random_distractors(np.random.default_rng(0), 10, 10, 1, kinds=("ghost",))


# ------------------------------------------------------------------ LEDs as real cameras show them (issue 19)
@pytest.mark.parametrize(
    "ext",
    [
        dict(disc_px=5.0),
        dict(disc_px=np.array([[7.0, 3.0]]), angle=0.6),
        dict(motion_px=12.0, motion_angle=0.4),
        dict(defocus_px=2.5),
        dict(disc_px=4.0, halo_fraction=0.1, halo_px=6.0, halo_beta=1.8),
        dict(disc_px=3.0, motion_px=9.0, motion_angle=2.0, defocus_px=1.0),
    ],
)
def test_extended_led_is_centred_and_holds_its_flux(ext):
    """A diffuser's disc, a streak, defocus and a halo: each drawn point-symmetric about the true centre
    (noise-free centroid within SIM_CENTROID_PX), holding its flux (the halo is cut at 1e-4 of its peak)."""
    rng = np.random.default_rng(19)
    for _ in range(6):
        uv = rng.uniform(150, 160, size=2)
        sp = Spots.make(uv, rng.uniform(0.7, 1.6), flux=25.0, **ext)
        assert sp.extended[0]
        img = render_signal(310, 310, sp)
        assert np.max(np.abs(_centroid(img, *uv, r=150) - uv)) < SIM_CENTROID_PX
        assert img.sum() == pytest.approx(25.0, rel=2e-3 if "halo_fraction" in ext else 1e-6)


def test_a_disc_led_clips_into_a_plateau_of_its_size():
    sp = Spots.make([60.3, 59.8], 0.8, flux=20.0 * np.pi * 9.0, disc_px=6.0)  # 20 x full scale on a 6 px disc
    img = render_image(120, 120, sp, bit_depth=8)
    rows, cols = np.nonzero(img == 255)
    # the disc, and the flank where 20 x its light still exceeds the full well: 6 px + 2 x 2 sigma at most
    assert 6 <= np.ptp(cols) + 1 <= 10 and 6 <= np.ptp(rows) + 1 <= 10


def test_column_blooming_conserves_charge_fills_columns_and_can_be_uneven():
    from markercl.sim.render import _column_bloom

    sig = np.zeros((40, 5))
    sig[18:21, 2] = [4.0, 6.0, 3.0]  # 10 units of excess charge in one column
    out = _column_bloom(sig, 1.0, 0.5)
    assert out.sum() == pytest.approx(sig.sum())
    assert np.all(out <= 1.0 + 1e-12) and np.count_nonzero(out[:, 2] == 1.0) == 13  # 3 clipped + 10 filled
    np.testing.assert_array_equal(out[:, [0, 1, 3, 4]], 0.0)  # along the column only
    up = _column_bloom(sig, 1.0, 0.8)
    assert np.count_nonzero(up[:18, 2]) > np.count_nonzero(up[21:, 2])  # more of it upwards
    half = _column_bloom(sig, 0.5, 0.5)  # half the excess drained
    assert half.sum() == pytest.approx(3.0 + 0.5 * 10.0)


def test_jpeg_frames_are_what_a_decoder_reads_back(tmp_path):
    import cv2

    from markercl.sim.render import compress_jpeg

    rng = np.random.default_rng(20)
    sp = Spots.make([[40.2, 30.7], [80.9, 50.1]], 1.2, peak=0.9)
    for color in (False, True):
        img = render_image(128, 96, sp, noise=SensorNoise(), rng=rng, color=color)
        data, dec = compress_jpeg(img, 75)
        assert data[:2] == b"\xff\xd8" and dec.shape == img.shape and dec.dtype == np.uint8
        np.testing.assert_array_equal(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED), dec)
        assert 0 < np.abs(dec.astype(int) - img).max() < 60  # lossy, not broken
    with pytest.raises(ValueError, match="8-bit"):
        compress_jpeg(np.zeros((8, 8), np.uint16), 75)


def test_gamma_is_the_cameras_tone_curve():
    flat = render_image(16, 16, Spots.empty(), background=0.25, bit_depth=None, gamma=2.0)
    np.testing.assert_allclose(flat, 0.5)
    with pytest.raises(ValueError, match="gamma"):
        render_image(16, 16, Spots.empty(), gamma=0.0)


def test_bad_extended_spots():
    with pytest.raises(ValueError, match="disc_px"):
        Spots.make([1.0, 1.0], 1.0, flux=1.0, disc_px=-1.0)
    with pytest.raises(ValueError, match="halo"):
        Spots.make([1.0, 1.0], 1.0, flux=1.0, halo_fraction=0.1, halo_beta=1.0)
    with pytest.raises(TypeError, match="unknown"):
        Spots.make([1.0, 1.0], 1.0, flux=1.0, disk_px=2.0)
