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


def test_workers_and_an_interrupted_run_resumed_give_the_same_file(simulated, tmp_path):
    from markercl.dataset import load_dataset
    from markercl.detect.run import detect_dataset

    ds = load_dataset(simulated)
    one = detect_dataset(ds, tmp_path / "one.csv", workers=1, report=tmp_path / "r1.csv")
    detect_dataset(ds, tmp_path / "two.csv", workers=2, report=tmp_path / "r2.csv")
    assert (tmp_path / "one.csv").read_text() == (tmp_path / "two.csv").read_text()
    assert (tmp_path / "r1.csv").read_text() == (tmp_path / "r2.csv").read_text()

    class Stop(Exception):
        pass

    def stop(done, total):
        if done == 3:
            raise Stop

    out = tmp_path / "c.csv"
    with pytest.raises(Stop):
        detect_dataset(ds, out, workers=1, progress=stop)
    assert not out.exists() and (tmp_path / "c.csv.partial").exists()
    # the run stopped after writing frame 3's rows but before its status: those rows are dropped, redone
    with open(tmp_path / "c.csv.partial", "a") as f:
        f.write("000003,A,L,1,1,0.1,ok,upright,1,1\n")
    r = CliRunner().invoke(cli, ["detect", str(simulated), "--out", str(out)])
    assert r.exit_code == 1 and "--resume" in r.output
    r = CliRunner().invoke(cli, ["detect", str(simulated), "--out", str(out), "--resume", "--roi"])
    assert r.exit_code == 1 and "other settings" in r.output
    r = CliRunner().invoke(
        cli, ["detect", str(simulated), "--out", str(out), "--resume", "--report", str(tmp_path / "r.csv")]
    )
    assert r.exit_code == 0, r.output
    assert out.read_text() == (tmp_path / "one.csv").read_text()
    assert (tmp_path / "r.csv").read_text() == (tmp_path / "r1.csv").read_text()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("c.csv")) == ["c.csv"]
    assert one.n_rows == 20
    r = CliRunner().invoke(cli, ["detect", str(simulated), "--out", str(out), "--resume"])
    assert r.exit_code == 1 and "nothing to resume" in r.output
