"""Scene geometry, trajectories, options and image files of the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from markercl.geometry import rotation_distance
from markercl.sim.mocap import CHUNK, _gaps, random_mount
from markercl.sim.scene import (
    SimConfig,
    SimOptionError,
    build_scene,
    led_relative_intensity,
    look_rotation,
    make_camera,
    parse_color,
    parse_range,
    project_leds,
    rig_markers,
)
from markercl.sim.writer import encode_png, encode_pnm


@pytest.mark.parametrize(
    "text, expected",
    [
        ("3.5-6.5", (3.5, 6.5)),
        ("3.5,6.5", (3.5, 6.5)),
        ("-20,20", (-20.0, 20.0)),
        ("-20:-5", (-20.0, -5.0)),
        ("4", (4.0, 4.0)),
        ((1, 2), (1.0, 2.0)),
        (" 1e-1 .. 2 ", (0.1, 2.0)),
    ],
)
def test_parse_range(text, expected):
    assert parse_range(text) == expected


@pytest.mark.parametrize("text", ["abc", "3-", "5-1", "1,2,3", "nan"])
def test_parse_range_errors_name_the_option(text):
    with pytest.raises(SimOptionError, match="distance"):
        parse_range(text, "distance")


def test_parse_range_integers():
    assert parse_range("1-3", "distractors", integer=True) == (1, 3)
    with pytest.raises(SimOptionError, match="whole"):
        parse_range("1.5-3", "distractors", integer=True)


def test_parse_color():
    assert parse_color("white") == (1.0, 1.0, 1.0)
    assert parse_color("0/0.5/1") == (0.0, 0.5, 1.0)
    assert parse_color("0/1/2") == (0.0, 0.5, 1.0)
    with pytest.raises(SimOptionError, match="purple"):
        parse_color("purple")


def test_config_normalises_and_rejects():
    cfg = SimConfig(distance="4-5", led_colors="distinct", distractors="1-2")
    assert cfg.distance == (4.0, 5.0) and cfg.distractors == (1, 2)
    assert cfg.led_colors == ("red", "green", "red", "green") and cfg.is_color
    assert not SimConfig().is_color and SimConfig().frame_rate == 1.0
    assert SimConfig(motion="smooth").frame_rate == 15.0
    for kwargs, field in [
        (dict(frames=0), "frames"),
        (dict(bit_depth=12), "bit_depth"),
        (dict(motion="warp"), "motion"),
        (dict(led_colors=("red", "green", "blue")), "led_colors"),
        (dict(baseline_a=0.0), "baseline_a"),
        (dict(mocap_version="2.0"), "mocap_version"),
        (dict(yaw=(-90, 0)), "yaw"),
    ]:
        with pytest.raises(SimOptionError) as ei:
            SimConfig(**kwargs)
        assert ei.value.option == field


@pytest.mark.parametrize("offset, direction", [(0.0, 0.0), (0.1, 0.0), (0.25, 90.0), (0.05, 200.0)])
def test_rig_markers_offset(offset, direction):
    L, R = rig_markers(0.757, offset, direction)
    assert np.linalg.norm(R - L) == pytest.approx(0.757)
    F = (L + R) / 2  # camera midway: the foot point is the midpoint
    S = -F
    assert np.linalg.norm(S) == pytest.approx(offset)
    if offset:
        phi = math.radians(direction)
        np.testing.assert_allclose(S / offset, [0.0, -math.cos(phi), math.sin(phi)], atol=1e-12)
    assert np.dot(S, R - L) == pytest.approx(0.0, abs=1e-15)


def test_generated_camera_has_the_field_of_view():
    cfg = SimConfig(camera_spread=0.0, width=800, height=600, fov_deg=75.0)
    cam = make_camera(cfg, "A", np.random.default_rng(0))
    assert cam.size == (800, 600)
    assert math.degrees(cam.diagonal_fov()) == pytest.approx(75.0, abs=1e-8)
    spread = make_camera(SimConfig(width=800, height=600), "B", np.random.default_rng(0))
    assert not np.allclose(spread.K, cam.K)
    assert abs(math.degrees(spread.diagonal_fov()) - 75.0) < 2.0


def test_led_intensity_half_at_half_viewing_angle():
    assert led_relative_intensity(0.0) == pytest.approx(1.0)
    assert led_relative_intensity(math.radians(70.0), 140.0) == pytest.approx(0.5)
    assert led_relative_intensity(math.radians(30.0), 60.0) == pytest.approx(0.5)
    assert led_relative_intensity(math.radians(95.0)) == 0.0


def test_look_rotation_is_an_upright_camera():
    R = look_rotation(np.array([[0.3, 0.1, 1.0]]))[0]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert R[1, 0] == pytest.approx(0.0, abs=1e-15)  # camera x is horizontal (world y up)
    assert R[1, 1] < 0  # camera y points down


def _scene(**kw):
    cfg = SimConfig(**{"width": 640, "height": 480, **kw})
    ca = make_camera(cfg, "A", np.random.default_rng(1))
    cb = make_camera(cfg, "B", np.random.default_rng(2))
    return build_scene(cfg, ca, cb, np.random.default_rng(3))


def test_static_scene_every_led_in_view_within_the_margin():
    sc = _scene(frames=40, offset_a=0.1, offset_b=0.15, offset_b_dir=90.0)
    R_ab, t_ab = sc.trajectory.relative_at(sc.frame_times)
    d = np.linalg.norm(t_ab, axis=1)
    assert np.all((d >= 3.5 - 1e-9) & (d <= 6.5 + 1e-9))
    for k in range(len(d)):
        v = project_leds(sc.rig_a, sc.rig_b, R_ab[k], t_ab[k], margin_px=sc.config.margin_px)
        assert np.all(v.in_view), (k, v.reason)
        assert np.all(v.off_axis < math.radians(80))
    # independent poses: B's orientation varies by tens of degrees (hand-eye needs that)
    ang = rotation_distance(R_ab[:, None], R_ab[None, :])
    assert ang.max() > math.radians(30)
    assert np.linalg.norm(sc.rig_b.offset) == pytest.approx(0.15)


def test_static_model_holds_the_pose_around_each_frame():
    sc = _scene(frames=3)
    t = sc.frame_times[1]
    R0, t0 = sc.trajectory.relative_at(np.array([t]))
    R1, t1 = sc.trajectory.relative_at(np.array([t - 0.25, t + 0.25]))
    np.testing.assert_allclose(t1, np.repeat(t0, 2, axis=0), atol=1e-12)
    # and moves in between
    Rm, tm = sc.trajectory.relative_at(np.array([t + 0.5]))
    assert np.linalg.norm(tm - t0) > 1e-3


def test_smooth_model_is_continuous():
    sc = _scene(frames=60, motion="smooth", fps=30.0)
    R_ab, t_ab = sc.trajectory.relative_at(sc.frame_times)
    step = np.linalg.norm(np.diff(t_ab, axis=0), axis=1)
    assert step.max() < 0.2 and step.min() > 0
    rot = rotation_distance(R_ab[1:], R_ab[:-1])
    assert rot.max() < math.radians(5)


def test_impossible_geometry_is_a_clear_error():
    with pytest.raises(SimOptionError, match="cannot place rig B"):
        _scene(frames=1, distance=(0.3, 0.4))


def test_mocap_mount_is_a_few_cm_and_tens_of_degrees():
    rng = np.random.default_rng(0)
    for _ in range(20):
        m = random_mount(rng)
        assert 0.02 < np.linalg.norm(m.t_x_body) < 0.3
        assert math.radians(10) - 1e-9 <= rotation_distance(m.R_x_body, np.eye(3)) <= math.radians(40) + 1e-9
        np.testing.assert_allclose(m.markers_body.mean(axis=0), 0.0, atol=1e-12)


def test_mocap_gaps_carry_over_chunks():
    rng = np.random.default_rng(1)
    mask, carry = _gaps(100, 0.0, rng, carry=5)
    assert mask[:5].all() and not mask[5:].any() and carry == 0
    mask, carry = _gaps(3, 0.0, rng, carry=5)
    assert mask.all() and carry == 2
    mask, _ = _gaps(CHUNK, 0.002, rng)
    assert 0 < mask.mean() < 0.05


def test_png_and_pnm_round_trip_through_opencv(tmp_path):
    import cv2

    rng = np.random.default_rng(2)
    for shape in [(13, 17), (13, 17, 3)]:
        for dtype in (np.uint8, np.uint16):
            img = rng.integers(0, np.iinfo(dtype).max, size=shape, endpoint=True).astype(dtype)
            img[3:6] = 9  # runs of equal values exercise the filters
            for ext, data in ((".png", encode_png(img)), (".pnm", encode_pnm(img))):
                back = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
                assert back.dtype == dtype and back.shape == img.shape, (shape, dtype, ext)
                np.testing.assert_array_equal(back, img)
    with pytest.raises(ValueError, match="uint8 or uint16"):
        encode_png(np.zeros((2, 2)))
