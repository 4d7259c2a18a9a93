"""``markercl simulate`` with unsynchronised cameras and hidden LEDs, then ``markercl solve --sequence``
end to end: rows, statuses, n_leds, the simulator's timing, resume, evaluate."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.io.poses import read_poses


@pytest.fixture(scope="module")
def moving(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "ds"
    r = CliRunner().invoke(
        cli,
        ["simulate", str(out), "-n", "24", "--resolution", "640x480", "--motion", "smooth", "--fps", "30"]
        + ["--speed", "1.0", "--camera-offset-ms", "15", "--occlude", "0.25", "--seed", "5", "-q"],
    )
    assert r.exit_code == 0, r.output
    return out


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_simulator_timing_occlusion_and_speed(moving):
    ta = {r["frame"]: float(r["timestamp"]) for r in rows(moving / "timestamps_a.csv")}
    tb = {r["frame"]: float(r["timestamp"]) for r in rows(moving / "timestamps_b.csv")}
    assert all(abs(tb[f] - ta[f] - 0.015) < 1e-9 for f in ta)
    tc = rows(moving / "truth_centroids.csv")
    occluded = {(r["frame"], r["camera"]) for r in tc if r["reason"] == "occluded"}
    assert 0.1 < len(occluded) / (2 * 24) < 0.45  # one LED in about a quarter of the images
    assert all(r["visible"] == "0" for r in tc if r["reason"] == "occluded")
    gt = read_poses(moving / "groundtruth.csv")
    v = np.linalg.norm(np.diff(gt.t_ab, axis=0), axis=1) * 30
    assert 0.5 < v.mean() < 1.5  # about the 1 m/s asked for (the mean over the whole spline is exact)


def test_solve_sequence_end_to_end(moving, tmp_path):
    pp = tmp_path / "pp.csv"
    seq = tmp_path / "seq.csv"
    r = CliRunner().invoke(cli, ["solve", str(moving), "-o", str(pp), "-q", "-j", "1"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["solve", str(moving), "-o", str(seq), "-j", "2", "--sequence", "--lag", "4"])
    assert r.exit_code == 0, r.output
    assert "sequence: 1 track" in r.output
    a, s = read_poses(pp), read_poses(seq)
    assert s.frame == a.frame
    lines = rows(seq)
    assert list(lines[0])[-1] == "n_leds"
    gt = read_poses(moving / "groundtruth.csv")
    g = {f: i for i, f in enumerate(gt.frame)}
    part = [ln for ln in lines if ln["status"] == "partial"]
    assert part and all(ln["n_leds"] in ("1", "2", "3") and ln["x"] != "" for ln in part)
    assert all(ln["n_leds"] == "4" for ln in lines if ln["status"] == "ok")
    # every frame of the track has a pose, and the smoothed poses beat the per-pair ones
    assert sum(1 for ln in lines if ln["x"] != "") == 24
    err = lambda t, i: np.linalg.norm(t.t_ab[i] - gt.t_ab[g[t.frame[i]]])  # noqa: E731
    both = [i for i in range(24) if a.ok[i] and s.ok[i]]
    assert np.median([err(s, i) for i in both]) < 0.5 * np.median([err(a, i) for i in both])
    # markercl evaluate reads it as it is
    r = CliRunner().invoke(
        cli, ["evaluate", str(seq), str(moving / "groundtruth.csv"), "--align", "none", "--out", str(tmp_path / "ev")]
    )
    assert r.exit_code == 0, r.output
    assert (tmp_path / "ev" / "metrics.json").is_file()


def test_sequence_resume_and_bad_input(moving, tmp_path):
    from markercl.dataset import load_dataset
    from markercl.pipeline import SolveOptions, solve_dataset
    from markercl.sequence import SequenceOptions

    ds = load_dataset(moving)
    opts = SolveOptions(workers=1, sequence=SequenceOptions(lag=3))
    out = tmp_path / "s.csv"

    class Stop(Exception):
        pass

    def stop(done, total):
        if done == 10:
            raise Stop

    with pytest.raises(Stop):
        solve_dataset(ds, out, options=opts, progress=stop)
    assert len(rows(tmp_path / "s.csv.partial")) == 10
    s = solve_dataset(ds, out, options=opts, resume=True)
    assert s.resumed == 10 and s.n_frames == 24
    p = read_poses(out)
    assert p.frame == [f"{k:06d}" for k in range(24)] and all(np.all(np.isfinite(p.t_ab), axis=1))
    # resuming with other sequence settings would mix two kinds of rows
    out2 = tmp_path / "t.csv"
    with pytest.raises(Stop):
        solve_dataset(ds, out2, options=opts, progress=stop)
    r = CliRunner().invoke(cli, ["solve", str(moving), "-o", str(out2), "--resume", "--sequence", "--lag", "5"])
    assert r.exit_code == 1 and "other settings" in r.output
    r = CliRunner().invoke(
        cli, ["solve", str(moving), "-o", str(tmp_path / "u.csv"), "--sequence", "--motion-noise", "x"]
    )
    assert r.exit_code == 2 and "--motion-noise" in r.output


def test_sequence_needs_timestamps(tmp_path):
    from markercl.dataset import load_dataset
    from markercl.errors import DatasetError
    from markercl.pipeline import SolveOptions, solve_dataset
    from markercl.sequence import SequenceOptions
    from tests.test_solve import small_copy

    ds = small_copy(tmp_path, 2)
    text = (ds / "dataset.yaml").read_text()
    (ds / "dataset.yaml").write_text("\n".join(ln for ln in text.splitlines() if "timestamps" not in ln) + "\n")
    with pytest.raises(DatasetError, match="--sequence needs the time of every image"):
        solve_dataset(load_dataset(ds), tmp_path / "p.csv", options=SolveOptions(sequence=SequenceOptions()))


def test_rerun_has_the_smoothed_trajectory_beside_the_per_pair_poses(moving, tmp_path):
    pytest.importorskip("rerun")
    from tests.conftest import read_rrd

    out, rrd = tmp_path / "s.csv", tmp_path / "s.rrd"
    r = CliRunner().invoke(
        cli, ["solve", str(moving), "-o", str(out), "--rrd", str(rrd), "-q", "--sequence", "-j", "1"]
    )
    assert r.exit_code == 0, r.output
    table = read_rrd(rrd)
    cols = set(table.column_names)
    for ent in (
        "/world/rig_b:Transform3D:translation",
        "/world/smoothed/rig_b:Transform3D:translation",
        "/world/smoothed/uncertainty:Ellipsoids3D:half_sizes",
        "/metrics/smoothed_sigma_pos_m:Scalars:scalars",
        "/metrics/n_leds:Scalars:scalars",
    ):
        assert ent in cols, ent
    poses = read_poses(out)
    frames = table.column("frame").to_pylist()
    tr = table.column("/world/smoothed/rig_b:Transform3D:translation").to_pylist()
    got = {f: np.array(t[0]) for f, t in zip(frames, tr) if t is not None}
    assert sorted(got) == list(range(24))  # every smoothed pose at its own frame's row
    for k in range(24):
        np.testing.assert_allclose(got[k], poses.t_ab[k], atol=1e-5)
    assert "time" in cols
