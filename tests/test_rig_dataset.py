"""Rig geometry and the dataset description."""

import numpy as np
import pytest

from markercl.camera import Camera
from markercl.dataset import load_dataset
from markercl.errors import CalibrationError, DatasetError
from markercl.frames import list_images, pair_frames
from markercl.io.calibration import save_camera
from markercl.rig import Rig

CAM = Camera(K=[[1000.0, 0, 799.5], [0, 1000.0, 599.5], [0, 0, 1]], dist=[0, 0, 0, 0, 0], width=1600, height=1200)


def test_collinear_rig_like_the_paper():
    rig = Rig("A", CAM, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
    assert rig.baseline == pytest.approx(0.831)
    assert rig.d_L == pytest.approx(0.4155) and rig.d_R == pytest.approx(0.4155)
    assert rig.is_collinear
    np.testing.assert_allclose(rig.offset, 0, atol=1e-15)
    np.testing.assert_allclose(rig.axis, [1, 0, 0])


def test_offset_and_asymmetric_rig(rng):
    for _ in range(20):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        S = rng.normal(size=3)
        S -= S.dot(u) * u  # offset perpendicular to the rod
        dL, dR = rng.uniform(0.1, 0.6, 2)
        F = -S  # the camera is at the origin, C = F + S
        L, R = F - dL * u, F + dR * u
        rig = Rig("B", CAM, L=L, R=R)
        assert rig.d_L == pytest.approx(dL) and rig.d_R == pytest.approx(dR)
        np.testing.assert_allclose(rig.offset, S, atol=1e-12)
        np.testing.assert_allclose(rig.foot_point, F, atol=1e-12)
        assert not rig.is_collinear
    # a camera beyond the end of the rod: negative d_L
    rig = Rig("C", CAM, L=[0.1, 0, 0], R=[0.9, 0, 0])
    assert rig.d_L == pytest.approx(-0.1) and rig.d_R == pytest.approx(0.9)


def test_rig_refuses_coincident_leds():
    with pytest.raises(ValueError, match="coincide"):
        Rig("A", CAM, L=[0.1, 0, 0], R=[0.1, 0, 0])


MINIMAL = """
rigs:
  A:
    camera: cam_a.yaml        # path relative to dataset.yaml; any supported format
    images: a                 # folder of rig A's camera images (they show rig B's LEDs)
    markers: {L: [-0.4155, 0.0, 0.0], R: [0.4155, 0.0, 0.0]}   # metres, rig A camera frame
  B:
    camera: cam_b.yaml
    images: b
    markers: {L: [-0.3785, 0.0, 0.0], R: [0.3785, 0.0, 0.0]}
"""


@pytest.fixture
def ds_dir(tmp_path):
    save_camera(CAM, tmp_path / "cam_a.yaml", "opencv")
    save_camera(CAM, tmp_path / "cam_b.yaml", "ros")
    for f in ("a", "b"):
        (tmp_path / f).mkdir()
    for s in ("frame2", "frame10", "frame1"):
        (tmp_path / "a" / f"{s}.png").write_bytes(b"")
    for s in ("frame1", "frame2", "frame3"):
        (tmp_path / "b" / f"{s}.png").write_bytes(b"")
    (tmp_path / "a" / "notes.txt").write_text("not an image")
    (tmp_path / "dataset.yaml").write_text(MINIMAL)
    return tmp_path


def test_minimal_dataset_is_accepted_exactly_as_written(ds_dir):
    ds = load_dataset(ds_dir)
    assert ds.rig_a.baseline == pytest.approx(0.831) and ds.rig_b.baseline == pytest.approx(0.757)
    assert ds.a.images == ds_dir / "a" and ds.pairing.by == "stem"
    # also by the file's own path
    assert load_dataset(ds_dir / "dataset.yaml").rig_b.name == "B"


def test_pairing_by_stem_keeps_unmatched_frames_in_natural_order(ds_dir):
    pairs = pair_frames(load_dataset(ds_dir)).pairs
    assert [p.frame for p in pairs] == ["frame1", "frame2", "frame3", "frame10"]
    assert pairs[2].image_a is None and pairs[2].image_b is not None
    assert pairs[3].image_b is None
    assert list(list_images(ds_dir / "a")) == ["frame1", "frame2", "frame10"]


def _edit(ds_dir, old, new):
    p = ds_dir / "dataset.yaml"
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))


@pytest.mark.parametrize(
    "old,new,key",
    [
        ("    images: b\n", "    images: b\n    colour: red\n", "rigs.B.colour"),
        ("images: a ", "images: missing_folder ", "rigs.A.images"),
        ("camera: cam_b.yaml", "camera: nope.yaml", "rigs.B.camera"),
        ("R: [0.4155, 0.0, 0.0]", "R: [0.4155, 0.0]", "rigs.A.markers.R"),
        ("R: [0.4155, 0.0, 0.0]", "R: [0.4155, zero, 0.0]", "rigs.A.markers.R"),
        ("{L: [-0.3785, 0.0, 0.0], R: [0.3785, 0.0, 0.0]}", "{L: [-0.3785, 0.0, 0.0]}", "rigs.B.markers.R"),
        ("  B:\n", "  C:\n", "rigs.C"),
        ("rigs:\n", "rigz:\n", "rigz"),
        ("    markers: {L: [-0.4155", "    markers: [1, 2]\n    other: {L: [-0.4155", "rigs.A"),
    ],
)
def test_bad_descriptions_name_the_key(ds_dir, old, new, key):
    _edit(ds_dir, old, new)
    with pytest.raises(DatasetError) as ei:
        load_dataset(ds_dir)
    assert key in str(ei.value) and "dataset.yaml" in str(ei.value)


def test_bad_calibration_names_the_calibration_file(ds_dir):
    (ds_dir / "cam_b.yaml").write_text(
        "camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0]}\ndistortion_model: plumb_bob\n"
    )
    with pytest.raises(CalibrationError, match="cam_b.yaml"):
        load_dataset(ds_dir)


def test_no_dataset_yaml(tmp_path):
    with pytest.raises(DatasetError, match="no dataset.yaml"):
        load_dataset(tmp_path)


def test_invalid_yaml(ds_dir):
    (ds_dir / "dataset.yaml").write_text("rigs: [unclosed\n")
    with pytest.raises(DatasetError, match="invalid YAML"):
        load_dataset(ds_dir)


def test_duplicate_stems_are_refused(ds_dir):
    (ds_dir / "a" / "frame1.jpg").write_bytes(b"")
    with pytest.raises(DatasetError, match="frame1"):
        pair_frames(load_dataset(ds_dir))


@pytest.mark.parametrize(
    "pairing,key",
    [
        ("pairing: {by: time}", "pairing.by"),
        ("pairing: {by: timestamp, tolerance: -1}", "pairing.tolerance"),
        ("pairing: {by: timestamp, unit: fortnights}", "pairing.unit"),
        ("pairing: {by: timestamp, slack: 1}", "pairing.slack"),
    ],
)
def test_bad_pairing(ds_dir, pairing, key):
    (ds_dir / "dataset.yaml").write_text(MINIMAL + pairing + "\n")
    with pytest.raises(DatasetError, match=key.replace(".", r"\.")):
        load_dataset(ds_dir)
