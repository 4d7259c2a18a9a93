"""``markercl detect`` on a small simulated dataset: the centroids format, per-frame problems, errors."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.io.centroids import read_centroids
from tests.tolerances import RIGHT_LED_PX


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    out = tmp_path_factory.mktemp("sim") / "ds"
    simulate_dataset(out, SimConfig(frames=5, seed=21, width=480, height=360, distractors=(0, 2), mocap=False))
    return out


def truth(path):
    t = {}
    with open(path / "truth_centroids.csv", newline="") as f:
        for row in csv.DictReader(f):
            t[(row["frame"], row["camera"], row["marker"])] = (float(row["u"]), float(row["v"]))
    return t


def test_detect_writes_exactly_the_centroids_format(simulated, tmp_path):
    out = tmp_path / "c.csv"
    r = CliRunner().invoke(cli, ["detect", str(simulated), "--out", str(out), "--report", str(tmp_path / "r.csv")])
    assert r.exit_code == 0, r.output
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:5] == ["frame", "camera", "marker", "u", "v"]
    table = read_centroids(out)
    tr = truth(simulated)
    assert len(table) == 5 and len(lines) == 1 + 20
    for frame in table.order:
        uv = table.frame_uv(frame)
        for ci, cam in enumerate("AB"):
            for mi, mk in enumerate("LR"):
                assert np.linalg.norm(uv[ci, mi] - tr[(frame, cam, mk)]) < RIGHT_LED_PX
    assert "frames: 5, ok: 5" in r.output
    rep = list(csv.DictReader(open(tmp_path / "r.csv")))
    assert [x["status"] for x in rep] == ["ok"] * 5


def test_problem_frames_are_reported_not_fatal(simulated, tmp_path):
    import shutil

    ds = tmp_path / "ds"
    shutil.copytree(simulated, ds)
    (ds / "b" / "000001.png").write_bytes(b"not a png")  # corrupt
    (ds / "a" / "000003.png").unlink()  # missing partner
    import cv2

    cv2.imwrite(str(ds / "a" / "000004.png"), np.zeros((360, 480), np.uint8))  # no LEDs
    out = tmp_path / "c.csv"
    r = CliRunner().invoke(cli, ["detect", str(ds), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "unreadable_image: 1" in r.output and "missing_image: 1" in r.output
    assert "leds_not_found: 1" in r.output and "frame 000004" in r.output
    table = read_centroids(out)
    assert table.order == ["000000", "000002"]
    # no overwrite without --overwrite
    r = CliRunner().invoke(cli, ["detect", str(ds), "--out", str(out)])
    assert r.exit_code == 1 and "exists" in r.output and "Traceback" not in r.output


def test_user_errors(tmp_path, simulated):
    r = CliRunner().invoke(cli, ["detect", str(tmp_path / "nothing")])
    assert r.exit_code == 1 and "nothing" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(
        cli, ["detect", str(simulated), "--led-colors", "red,purple", "--out", str(tmp_path / "x.csv")]
    )
    assert r.exit_code == 2 and "purple" in r.output
    r = CliRunner().invoke(cli, ["detect", str(simulated), "--identify", "sideways", "--out", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and "sideways" in r.output
