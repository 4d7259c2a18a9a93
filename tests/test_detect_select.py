"""Choosing the two LEDs and their L/R labels on simulated pairs (markercl.detect.select, identify, pair)."""

from __future__ import annotations

import numpy as np
import pytest

from markercl.detect import (
    LABELINGS,
    DetectorConfig,
    choose_leds,
    detect_blobs,
    detect_pair,
    identify_labels,
    parse_led_colors,
)
from markercl.detect.blobs import Blobs
from markercl.sim.dataset import render_frame
from markercl.sim.scene import SimConfig, build_scene, make_camera
from tests.tolerances import RIGHT_LED_PX

W, H = 640, 480  # small frames keep the tests fast; the LED spots are the paper's (sigma ~1 px)


def make_scene(seed, frames, **kw):
    cfg = SimConfig(frames=frames, seed=seed, width=W, height=H, **kw)
    rng = np.random.default_rng(cfg.seed)
    cam_a, cam_b = make_camera(cfg, "A", rng), make_camera(cfg, "B", rng)
    return build_scene(cfg, cam_a, cam_b, rng)


def run(scene, config=DetectorConfig(), frames=None):  # noqa: B008
    """Detect every frame; returns a list of (FrameRender, PairDetection); the prior is the last ok selection
    of the previous three frames (as markercl detect does)."""
    out, prior, age = [], None, 0
    for k in range(frames or scene.config.frames):
        fr = render_frame(scene, k)
        det = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, config, prior=prior)
        if det.selection.ok:
            prior, age = det.selection, 0
        age += 1
        if age > 3:
            prior = None
        out.append((fr, det))
    return out


def right(fr, sel, tol=RIGHT_LED_PX):
    return bool(np.all(fr.visible) and np.all(np.linalg.norm(sel.uv - fr.uv_px, axis=2) < tol))


def test_clean_pairs_are_chosen_and_labelled():
    for fr, det in run(make_scene(1, 12)):
        sel = det.selection
        assert sel.status == "ok", sel.detail
        assert right(fr, sel)
        assert sel.labels_by == "upright"
        np.testing.assert_array_equal(sel.uv_a, det.blobs_a.uv[sel.index_a])
        assert np.all(sel.sigma > 0) and sel.chi2 < DetectorConfig().chi2_max


def test_clutter_right_leds_and_never_confidently_wrong():
    res = run(make_scene(2, 40, distractors=(1, 3)))
    n_right = sum(right(fr, det.selection) and det.selection.ok for fr, det in res)
    wrong_ok = sum(det.selection.ok and not right(fr, det.selection) for fr, det in res)
    assert wrong_ok == 0
    assert n_right >= 39
    assert sum(len(det.blobs_a) > 2 or len(det.blobs_b) > 2 for _, det in res) >= 20  # the clutter is there


def test_identification_facing_upright_rigs_roll_45():
    res = run(make_scene(3, 40, roll=(-45.0, 45.0)))
    assert all(det.selection.ok and right(fr, det.selection) for fr, det in res)


def test_relative_roll_near_90_degrees_is_ambiguous_not_wrong():
    res = run(make_scene(4, 30, roll=(72.0, 90.0)))
    statuses = [det.selection.status for _, det in res]
    assert all(right(fr, det.selection) for fr, det in res if det.selection.ok)  # never confidently wrong
    assert statuses.count("ambiguous") >= 20
    for _fr, det in res:  # the best guess is given, labelled "none"
        if det.selection.status == "ambiguous":
            assert det.selection.has_guess and det.selection.labels_by == "none"


def test_colour_rule_identifies_any_roll():
    cfg = DetectorConfig(identify=("color", "upright"), led_colors=parse_led_colors("red,green"))
    res = run(make_scene(5, 20, roll=(-180.0, 180.0), led_colors=("distinct",)), cfg)
    assert all(det.selection.ok and right(fr, det.selection) for fr, det in res)
    assert {det.selection.labels_by for _, det in res} == {"color"}


def test_temporal_rule_follows_a_roll_through_90_degrees():
    scene = make_scene(31, 50, roll=(-180.0, 180.0), motion="smooth", fps=10.0, motion_period=1.0)
    R_ab, _ = scene.trajectory.relative_at(scene.frame_times)
    assert R_ab[0, 1, 1] > 0.5 and np.sum(R_ab[:, 1, 1] < -0.5) >= 8  # B turns beyond 120 deg and back
    res = run(scene, DetectorConfig(identify=("temporal", "upright")))
    assert all(det.selection.ok and right(fr, det.selection) for fr, det in res)
    assert sum(det.selection.labels_by == "temporal" for _, det in res) >= 45


def test_single_swap_is_inconsistent_double_swap_is_the_180_degree_twin():
    scene = make_scene(7, 1)
    fr = render_frame(scene, 0)
    ba, bb = detect_blobs(fr.image_a), detect_blobs(fr.image_b)
    from markercl.solver import closed_form

    ra = scene.rig_a.camera.rays_from_pixels(fr.uv_px[0])
    rb = scene.rig_b.camera.rays_from_pixels(fr.uv_px[1])
    rays_a = np.stack([ra if not sa else ra[::-1] for sa, _ in LABELINGS])
    rays_b = np.stack([rb if not sb else rb[::-1] for _, sb in LABELINGS])
    cf = closed_form(rays_a, rays_b, scene.rig_a, scene.rig_b)
    f = scene.rig_a.camera.fx
    assert cf.score[0] * f < 1e-6  # noise-free truth
    assert cf.score[1] * f > 20 and cf.score[2] * f > 20  # one image swapped: far from consistent
    assert cf.score[3] * f < 0.05  # both swapped: consistent (nearly: the baselines differ)
    assert cf.R_ab[0][1, 1] > 0.5 and cf.R_ab[3][1, 1] < -0.5  # ... turned 180 deg about the line of sight
    sel = choose_leds(ba, bb, scene.rig_a, scene.rig_b)
    assert sel.ok and right(fr, sel)


def _only(blobs: Blobs, idx) -> Blobs:
    return blobs.subset(np.asarray(idx, dtype=np.int64))


def test_statuses_for_missing_and_extra_leds():
    scene = make_scene(8, 1)
    fr = render_frame(scene, 0)
    ba, bb = detect_blobs(fr.image_a), detect_blobs(fr.image_b)
    assert len(ba) == 2 and len(bb) == 2
    r = scene.rig_a, scene.rig_b
    assert choose_leds(_only(ba, []), bb, *r).status == "leds_not_found"
    s = choose_leds(ba, _only(bb, [0]), *r)
    assert s.status == "one_led" and "B" in s.detail and not s.has_guess
    merged = _only(bb, [0])
    merged = Blobs(**{**merged.__dict__, "sigma_px": np.array([[3.0, 1.0]])})
    assert choose_leds(ba, merged, *r).status == "leds_merged"
    # a fixed threshold above what the image can hold: said, not just "no blob"
    from markercl.detect import DetectorConfig

    high = DetectorConfig(threshold=300.0)
    s = choose_leds(detect_blobs(fr.image_a, high), detect_blobs(fr.image_b, high), *r, high)
    assert s.status == "leds_not_found" and "saturation level 255" in s.detail


def test_hidden_led_with_a_reflection_in_its_place_is_not_ok():
    """One LED dropped, distractors present: never a confident (wrong) choice."""
    res = run(make_scene(9, 40, distractors=(1, 3), drop_prob=0.15))
    missing = [(fr, det) for fr, det in res if not np.all(fr.visible)]
    assert len(missing) >= 8
    assert all(not det.selection.ok for _, det in missing)
    # a lone reflection (elongated, now a candidate: a motion streak is an elongated LED) reads as merged LEDs
    allowed = {"inconsistent", "one_led", "leds_not_found", "ambiguous", "leds_merged"}
    assert {det.selection.status for _, det in missing} <= allowed


def test_identify_labels_rules():
    R_up = np.diag([-1.0, 1.0, -1.0])  # facing, upright: R_ab[1, 1] = +1
    R_dn = np.diag([1.0, -1.0, -1.0])  # the 180-degree twin
    Rs = np.stack([R_up, R_up, R_up, R_dn])
    chi2 = np.array([0.5, 900.0, 900.0, 0.6])
    d = identify_labels(chi2, Rs, ("upright",), chi2_max=25, min_margin=6, upright_margin=0.34)
    assert (d.labeling, d.labels_by, d.ambiguous) == (0, "upright", False)
    # the twin inconsistent too (an asymmetric rig): consistency alone decides
    d = identify_labels(
        np.array([0.5, 900, 900, 300.0]), Rs, ("upright",), chi2_max=25, min_margin=6, upright_margin=0.34
    )
    assert (d.labeling, d.labels_by) == (0, "consistency")
    # relative roll of 90 degrees: R_ab[1,1] ~ 0 for both -> ambiguous
    R90 = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    d = identify_labels(
        chi2,
        np.stack([R90, R90, R90, R90 @ np.diag([-1.0, -1.0, 1.0])]),
        ("upright",),
        chi2_max=25,
        min_margin=6,
        upright_margin=0.34,
    )
    assert d.ambiguous and d.labels_by == "none"
    # colour decides before upright when listed first
    d = identify_labels(
        chi2,
        Rs,
        ("color", "upright"),
        chi2_max=25,
        min_margin=6,
        upright_margin=0.34,
        color_cost=np.array([40.0, 0, 0, 0.5]),
    )
    assert (d.labeling, d.labels_by) == (3, "color")
    # temporal: labeling 3 moved little, labeling 0 moved by the whole separation
    disp = np.array([[100.0] * 4, [0] * 4, [0] * 4, [3.0] * 4])
    d = identify_labels(
        chi2,
        Rs,
        ("temporal", "upright"),
        chi2_max=25,
        min_margin=6,
        upright_margin=0.34,
        displacement=disp,
        separation=np.full(4, 100.0),
    )
    assert (d.labeling, d.labels_by) == (3, "temporal")


def test_roi_with_prior_gives_the_same_leds_and_falls_back():
    scene = make_scene(10, 6, motion="smooth", fps=15.0)
    cfg = DetectorConfig(use_roi=True)
    res = run(scene, cfg)
    assert all(det.selection.ok and right(fr, det.selection) for fr, det in res)
    assert sum(det.used_roi for _, det in res) == 5  # all but the first frame
    # a prior far from the LEDs: the ROI misses them and the whole frame is searched
    fr = render_frame(scene, 3)
    prior = res[2][1].selection
    from dataclasses import replace

    far = replace(prior, uv_a=prior.uv_a * 0 + [[5.0, 5.0], [9.0, 5.0]], uv_b=prior.uv_b * 0 + [[5.0, 5.0], [9.0, 5.0]])
    det = detect_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, cfg, prior=far)
    assert det.selection.ok and not det.used_roi and right(fr, det.selection)


def test_parse_led_colors():
    assert parse_led_colors("red,green") == (((0, 0, 1), (0, 1, 0)), ((0, 0, 1), (0, 1, 0)))
    c = parse_led_colors("blue, yellow, 0/0.5/1, white")
    assert c[1] == ((0.0, 0.5, 1.0), (1, 1, 1))
    for bad in ("red", "red,purple", "1/2,red"):
        with pytest.raises(ValueError):
            parse_led_colors(bad)
    with pytest.raises(ValueError, match="led_colors"):
        DetectorConfig(identify=("color",))


def test_merged_leds_at_long_range():
    """Two LED spots 3 px apart form one elongated blob: leds_merged, not a guess."""
    from markercl.sim.render import SensorNoise, Spots, render_image

    scene = make_scene(12, 1)
    fr = render_frame(scene, 0)
    rng = np.random.default_rng(12)
    img_a = render_image(
        W, H, Spots.make([[300.0, 200.0], [303.0, 200.5]], 1.0, peak=0.6), background=0.01, noise=SensorNoise(), rng=rng
    )
    ba, bb = detect_blobs(img_a), detect_blobs(fr.image_b)
    assert len(ba) == 1 and ba.elongation[0] > 1.6
    sel = choose_leds(ba, bb, scene.rig_a, scene.rig_b)
    assert sel.status == "leds_merged" and not sel.has_guess
