"""The bundled sample data: loads, is small, and is what scripts/make_sample.py makes."""

from __future__ import annotations

import importlib.util

from markercl.dataset import load_dataset
from markercl.frames import pair_frames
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
    for name in ("cam_a.yaml", "cam_b.yaml"):
        assert (tmp_path / "calib" / name).read_bytes() == (ROOT / "calib" / name).read_bytes()
    for cam in ("a", "b"):
        assert (tmp_path / "s" / cam / "000000.png").read_bytes() == (SAMPLE / cam / "000000.png").read_bytes(), \
            "data/sample is stale: run python scripts/make_sample.py"
