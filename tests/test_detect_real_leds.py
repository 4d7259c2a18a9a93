"""LEDs as real cameras show them (issue 19): clipped plateaus, halos, blooming, streaks, JPEG.

Built from the simulator's real-LED effects (markercl.sim.render: a diffuser's disc, a Moffat halo,
column blooming, motion streaks, JPEG 4:2:0) on small frames, so that the suite stays fast; the full
study is scripts/study_real_leds.py.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from markercl.detect import DetectorConfig, choose_leds, detect_blobs, detect_pair
from markercl.detect.limits import distance_range, image_limits
from markercl.sim.dataset import render_frame
from markercl.sim.render import SensorNoise, Spots, render_image
from markercl.sim.scene import SimConfig, build_scene, make_camera
from tests.tolerances import (
    CLIPPED_CENTROID_MAX_PX,
    CLIPPED_CENTROID_MEAN_PX,
    CLIPPED_CHI2_MEAN,
    RIGHT_LED_PX,
    STREAK_CENTROID_MAX_PX,
)

NOISE = SensorNoise(full_well_e=4000.0, read_noise=1.5 / 255, black_level=2 / 255)
W, H = 640, 480


def clipped_led(rng, uv, halo=0.0):
    """A diffuser's disc 2-8 px across blurred by sigma 0.7-1.6 px, its plateau 3-60 x full scale."""
    s, d = rng.uniform(0.7, 1.6), rng.uniform(2.0, 8.0)
    flux = np.exp(rng.uniform(np.log(3.0), np.log(60.0))) * np.pi * (0.25 * d * d + 2 * s * s)
    return Spots.make(uv, s, flux=flux, disc_px=d, halo_fraction=halo, halo_px=rng.uniform(3.0, 12.0))


@pytest.mark.parametrize("halo", [0.0, 0.08])
def test_clipped_plateaus_of_any_size_are_kept_accurate_and_honest(halo):
    """Plateaus 3-10 px across (the old rule took a saturated spot wider than 3 px for a lamp), with and
    without a halo: one blob each, flagged, centroid from the footprint within the targets, and a
    covariance that predicts the scatter (mean e'C^-1e near 2)."""
    rng = np.random.default_rng(31)
    errs, chi2 = [], []
    for _ in range(40):
        uv = rng.uniform(40, 80, size=2)
        img = render_image(120, 120, clipped_led(rng, uv, halo), background=0.01, noise=NOISE, rng=rng)
        b = detect_blobs(img)
        assert len(b) == 1 and b.saturated[0], b.rejections()
        e = b.uv[0] - uv
        errs.append(np.linalg.norm(e))
        chi2.append(e @ np.linalg.solve(b.cov[0], e))
    assert np.mean(errs) < CLIPPED_CENTROID_MEAN_PX and np.max(errs) < CLIPPED_CENTROID_MAX_PX
    assert CLIPPED_CHI2_MEAN[0] < np.mean(chi2) < CLIPPED_CHI2_MEAN[1]


def test_uneven_blooming_streak_the_row_comes_from_the_columns_that_did_not_bloom():
    """Charge filling the column, 65 % of it upwards, moves the plateau's centre by more than a pixel; the
    row of the light beside the streak does not move."""
    rng = np.random.default_rng(32)
    for _ in range(10):
        uv = rng.uniform(60, 100, size=2)
        sp = Spots.make(uv, 1.0, flux=30.0 * np.pi * 6.0, disc_px=4.0, halo_fraction=0.05, halo_px=5.0)
        img = render_image(160, 160, sp, background=0.01, noise=NOISE, rng=rng, column_bloom=0.3, column_bloom_up=0.65)
        rows, _ = np.nonzero(img == 255)
        offset = abs(rows.mean() - uv[1])
        assert offset > 0.8  # the streak's own centre is off
        b = detect_blobs(img)
        assert len(b) == 1
        err_u, err_v = np.abs(b.uv[0] - uv)
        assert err_u < 0.05 and err_v < 0.6 * offset
        assert err_v < 4.0 * np.sqrt(b.cov[0, 1, 1])  # the row is said to be known less well


def test_motion_streaks_are_leds():
    """Streaks 6-16 px long in any direction: kept (no elongation limit), centred."""
    rng = np.random.default_rng(33)
    for _ in range(20):
        uv = rng.uniform(50, 70, size=2)
        s = rng.uniform(0.9, 1.6)
        sp = Spots.make(uv, s, peak=0.6 * 11.0 / (np.sqrt(2 * np.pi) * s), motion_px=rng.uniform(6, 16))
        sp = Spots.make(uv, s, flux=sp.flux, motion_px=sp.motion_px, motion_angle=rng.uniform(0, np.pi))
        b = detect_blobs(render_image(120, 120, sp, background=0.01, noise=NOISE, rng=rng))
        assert len(b) == 1 and b.elongation[0] > 1.5
        assert np.linalg.norm(b.uv[0] - uv) < STREAK_CENTROID_MAX_PX


def real_scene(seed, **kw):
    cfg = SimConfig(frames=3, seed=seed, width=W, height=H, **kw)
    rng = np.random.default_rng(cfg.seed)
    return build_scene(cfg, make_camera(cfg, "A", rng), make_camera(cfg, "B", rng), rng)


def right(fr, sel):
    return bool(sel.ok and np.all(np.linalg.norm(sel.uv - fr.uv_px, axis=2) < RIGHT_LED_PX))


BLOOMED_JPEG = dict(
    led_profile="disc",
    led_size=0.02,
    led_blur_px=1.0,
    led_brightness=20.0,
    led_halo=0.08,
    led_halo_px=(4.0, 10.0),
    jpeg_quality=75,
)


@pytest.mark.parametrize("color", [False, True])
def test_bloomed_jpeg_leds_one_blob_each_never_their_fragments(color):
    """Clipped LEDs with a halo, JPEG q75 (grey, or colour with 4:2:0 chroma): the ringing and the halo
    break into fragments around each LED; they are merged into it before the choice, so that each LED
    is one blob and the pair is chosen right."""
    scene = real_scene(40 + color, color=color, **BLOOMED_JPEG)
    for k in range(3):
        fr = render_frame(scene, k)
        det = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b)
        for blobs, truth in ((det.blobs_a, fr.uv_px[0]), (det.blobs_b, fr.uv_px[1])):
            for t in truth:
                near = np.linalg.norm(blobs.uv - t, axis=1) < 25
                assert near.sum() == 1, blobs.uv[near]
        assert right(fr, det.selection), det.selection.detail
        assert "fragment" in det.blobs_a.rejected_reason + det.blobs_b.rejected_reason


def test_only_fragments_of_one_led_are_not_two_leds():
    """One LED hidden: the other's fragments (a halo and JPEG ringing around a clipped plateau) are all that
    is left beside it. Never ok (the issue's 352 m pose came from fragments taken for the two LEDs)."""
    scene = real_scene(42, drop_prob=0.0, **BLOOMED_JPEG)
    fr = render_frame(scene, 0)
    cfg = scene.config
    # A's image again, with only B's L
    from markercl.sim.render import compress_jpeg

    sp = Spots.make(
        fr.uv_px[0, :1], cfg.led_blur_px, flux=20.0 * np.pi * 25.0, disc_px=10.0, halo_fraction=0.1, halo_px=8.0
    )
    img = compress_jpeg(render_image(W, H, sp, background=0.01, noise=NOISE, rng=np.random.default_rng(5)), 75)[1]
    sel = detect_pair(img, fr.image_b, scene.rig_a, scene.rig_b).selection
    assert not sel.ok and sel.status in ("one_led", "inconsistent"), (sel.status, sel.detail)


def test_a_choice_implying_an_implausible_distance_is_not_ok():
    """The rigs are 3.5-6.5 m apart; told 1-3 m, every choice of LEDs (the right ones included) implies a
    distance outside the range: not ok, and the detail says so. Told nothing, the same pair is ok."""
    scene = real_scene(43)
    fr = render_frame(scene, 0)
    ok = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b).selection
    assert right(fr, ok)
    cfg = DetectorConfig(distance_range_m=(1.0, 3.0))
    sel = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, cfg).selection
    assert not sel.ok and sel.status == "inconsistent"
    assert "distance outside 1-3 m" in sel.detail


def test_leds_a_pixel_apart_are_one_light():
    """Blobs closer than their spreads (or 2 px) cannot be the two LEDs of a rig, whatever the range."""
    scene = real_scene(44)
    fr = render_frame(scene, 0)
    ba, bb = detect_blobs(fr.image_a), detect_blobs(fr.image_b)
    assert choose_leds(ba, bb, scene.rig_a, scene.rig_b).ok
    for blobs in (ba, bb):
        uv = blobs.uv.copy()
        uv[1] = uv[0] + [1.2, 0.4]
        object.__setattr__(blobs, "uv", uv)
    sel = choose_leds(ba, bb, scene.rig_a, scene.rig_b)
    assert sel.status == "one_led" and "one light" in sel.detail


def test_limits_come_from_the_rigs_and_the_range():
    """A near rig allows big LED images; the range bounds the separations; the configured blob limits are
    the floor."""
    scene = real_scene(45)
    cam, d = scene.rig_a.camera, scene.rig_b.baseline
    wide = image_limits(cam, d, distance_range(scene.rig_a, scene.rig_b), DetectorConfig())
    near = image_limits(cam, d, (0.5, 2.0), DetectorConfig())
    far = image_limits(cam, d, (20.0, 50.0), DetectorConfig())
    f = 0.5 * (cam.fx + cam.fy)
    assert near.separation_px[1] == pytest.approx(min(f * d / 0.5, np.hypot(*cam.size)))
    assert far.separation_px == pytest.approx((max(f * d * np.cos(np.radians(80)) / 50.0, 2.0), f * d / 20.0))
    assert near.max_sigma_px > DetectorConfig().max_spot_sigma_px == far.max_sigma_px
    lo, hi = wide.distance_range_m
    assert lo == pytest.approx(f * d / np.hypot(*cam.size), rel=0.2) and hi > 100.0


def test_rejections_say_the_number_that_decided():
    rng = np.random.default_rng(46)
    sp = Spots.concat(
        Spots.make([[60.2, 50.7]], 1.0, peak=0.7),
        Spots.make([[150.0, 80.0]], np.array([[14.0, 11.0]]), peak=0.6),  # a lamp
    )
    b = detect_blobs(render_image(240, 160, sp, background=0.01, noise=NOISE, rng=rng))
    lines = b.rejections()
    assert len(b) == 1 and len(lines) == len(b.rejected_reason) == len(b.rejected_detail)
    wide = [line for line in lines if "too_wide" in line]
    assert wide and " px > 6 px" in wide[0]


def test_explain_prints_every_blob_and_rejection(tmp_path):
    from markercl.cli import cli

    ds = tmp_path / "ds"
    r = CliRunner().invoke(
        cli,
        ["simulate", str(ds), "-n", "2", "--resolution", "640x480", "--no-mocap", "-q", "--led-profile", "disc"]
        + ["--led-size", "0.02", "--led-brightness", "20", "--led-halo", "0.08", "--jpeg-quality", "75"],
    )
    assert r.exit_code == 0, r.output
    assert sorted(p.suffix for p in (ds / "a").iterdir()) == [".jpg", ".jpg"]
    r = CliRunner().invoke(cli, ["detect", str(ds), "--explain", "000001"])
    assert r.exit_code == 0, r.output
    assert "image A (shows B's LEDs)" in r.output and "<- L" in r.output and "choice: ok" in r.output
    assert "fragment" in r.output
    r = CliRunner().invoke(cli, ["detect", str(ds), "--explain", "nope"])
    assert r.exit_code != 0 and "no frame 'nope'" in r.output
    # --report: a frame without a choice says why, with the rejections and their numbers
    rep = tmp_path / "report.csv"
    r = CliRunner().invoke(
        cli, ["detect", str(ds), "-o", str(tmp_path / "c.csv"), "--report", str(rep), "--distance-range", "20,50"]
    )
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(open(rep)))
    assert rows and all(x["status"] != "ok" for x in rows)
    assert any("20-50 m" in x["detail"] and "rejected in" in x["detail"] for x in rows), rows


def test_an_led_joined_by_glow_to_two_clipped_lights_is_still_found():
    """A lamp's glow joins, above the threshold, a clipped LED standing in it, the lamp's own clipped
    plateau and the other, unclipped LED 90 px away: one component with two clipped plateaus. The two
    plateaus are split as lights touching; the unclipped LED in the same component is found by the
    sharp-spot search, not lost with the component (found on a 320x240 simulation, seed 5, frame 5,
    where the choice was ``one_led``)."""
    cfg = SimConfig(frames=6, seed=5, width=320, height=240, distractors=(1, 1))
    cam_a = make_camera(cfg, "A", np.random.default_rng([cfg.seed, 1]))  # as simulate_dataset makes them
    cam_b = make_camera(cfg, "B", np.random.default_rng([cfg.seed, 1, 1]))
    scene = build_scene(cfg, cam_a, cam_b, np.random.default_rng([cfg.seed, 2]))
    fr = render_frame(scene, 5)
    det = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b)
    assert "compound" in det.blobs_a.rejected_reason  # the case this test is about
    for blobs, truth in ((det.blobs_a, fr.uv_px[0]), (det.blobs_b, fr.uv_px[1])):
        for t in truth:
            assert np.linalg.norm(blobs.uv - t, axis=1).min() < RIGHT_LED_PX, (t, blobs.uv)
    assert det.selection.status == "ok" and right(fr, det.selection), det.selection.detail


def _clipped_led_joined_to_a_light(seed: int) -> tuple[np.ndarray, tuple[float, float]]:
    """A clipped LED (a disc of radius 3.5 px, pixel coverage from 8 x 8 samples, blurred by 1 px, 20 x
    the clipping level) and, 13-16 px below it, an unclipped light (peak 120 of 255, sigma 2.2 px),
    joined to it by a strip of glow above the detection threshold but below a tenth of the way to
    clipping: one component, one clipped plateau (the clutter study's ``real_clutter`` frame 186)."""
    import cv2

    rng = np.random.default_rng(seed)
    H, W = 240, 320
    c = (160.0 + rng.uniform(-0.5, 0.5), 100.0 + rng.uniform(-0.5, 0.5))
    d = (c[0] + rng.uniform(-2.0, 2.0), c[1] + rng.uniform(13.0, 16.0))
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    s = 8
    ys, xs = np.mgrid[0 : H * s, 0 : W * s]
    disc = np.hypot((xs + 0.5) / s - 0.5 - c[0], (ys + 0.5) / s - 0.5 - c[1]) < 3.5
    led = cv2.GaussianBlur(disc.reshape(H, s, W, s).mean(axis=(1, 3)), (0, 0), 1.0) * 5000.0
    light = 120.0 * np.exp(-0.5 * (np.hypot(xx - d[0], yy - d[1]) / 2.2) ** 2)
    glow = 16.0 * ((np.abs(xx - 0.5 * (c[0] + d[0])) < 2.5) & (yy > c[1] + 6) & (yy < d[1] - 3))
    img = 10.0 + led + light + glow + rng.normal(0.0, 1.5, (H, W))
    return np.clip(np.round(img), 0, 255).astype(np.uint8), c


@pytest.mark.parametrize("seed", range(4))
def test_a_clipped_led_joined_by_faint_glow_to_a_light_is_centred_on_its_own_footprint(seed):
    """The centroid window of a component with one clipped plateau is sized from the plateau's footprint
    (its pixels above a tenth of the way to clipping, connected to it), not from the whole component:
    sized from the component, it reached into the joined light, whose pixels above that level pulled
    the footprint's centre 1-2.5 px towards it (about 1 px here, 2.4 px in the study's frame)."""
    img, c = _clipped_led_joined_to_a_light(seed)
    blobs = detect_blobs(img)
    near = np.linalg.norm(blobs.uv - c, axis=1)
    k = int(np.argmin(near))
    assert blobs.saturated[k] and blobs.area[k] > 100  # one component holding both lights, as in the study
    assert near[k] < 0.05, (blobs.uv[k], c)
