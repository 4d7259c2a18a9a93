"""The bundled sample data: loads, is small, and is what scripts/make_sample.py makes."""

from __future__ import annotations

import importlib.util

import cv2
import numpy as np

from markercl.dataset import load_dataset
from markercl.frames import pair_frames
from markercl.io.calibration import load_camera
from markercl.io.motive import read_motive_csv
from tests.conftest import ROOT

SAMPLE = ROOT / "data" / "sample"


def _make_sample_module():
    spec = importlib.util.spec_from_file_location("make_sample", ROOT / "scripts" / "make_sample.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sample_loads_with_mocap_and_truth():
    ds = load_dataset(SAMPLE)
    rep = pair_frames(ds)
    assert len(rep.pairs) == 30 and rep.n_complete == 30
    assert ds.rig_a.camera.source.endswith("calib/cam_a.yaml")
    take = read_motive_csv(ds.mocap)
    assert {"RigA", "RigB"} <= set(take.bodies)
    assert (SAMPLE / "truth_centroids.csv").is_file() and (SAMPLE / "mocap_truth.yaml").is_file()


def test_data_folder_is_well_under_25_mb():
    total = sum(p.stat().st_size for p in (ROOT / "data").rglob("*") if p.is_file())
    assert total < 20e6, f"data/ is {total / 1e6:.1f} MB"


def test_sample_is_what_the_script_makes(tmp_path):
    """Frame 0 and the calibrations do not depend on the number of frames: regenerate just them."""
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    mod = _make_sample_module()
    cfg = SimConfig(**{**mod.SAMPLE_CONFIG, "frames": 1, "mocap": False})
    simulate_dataset(tmp_path / "s", cfg, calib_dir=tmp_path / "calib")
    # Values, not bytes: the shortest repr of a float and the PNG encoder's
    # output differ between numpy / OpenCV releases while the data do not.
    for name in ("cam_a.yaml", "cam_b.yaml"):
        new, old = load_camera(tmp_path / "calib" / name), load_camera(ROOT / "calib" / name)
        np.testing.assert_allclose(new.K, old.K, rtol=1e-13, atol=0, err_msg=name)
        np.testing.assert_allclose(new.dist, old.dist, rtol=1e-13, atol=1e-15, err_msg=name)
        assert (new.width, new.height, new.model, new.name) == (old.width, old.height, old.model, old.name)
    for cam in ("a", "b"):
        new = cv2.imread(str(tmp_path / "s" / cam / "000000.png"), cv2.IMREAD_UNCHANGED)
        old = cv2.imread(str(SAMPLE / cam / "000000.png"), cv2.IMREAD_UNCHANGED)
        assert new.dtype == old.dtype and new.shape == old.shape
        assert np.array_equal(new, old), "data/sample is stale: run python scripts/make_sample.py"
