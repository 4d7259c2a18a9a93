"""The whole evaluation: known noise in, the same noise reported; outputs; the command line.

The reported mean errors must match the injected noise within sampling error
(``EVAL_SE_FACTOR`` standard errors): for per-axis Gaussian noise ``sigma`` the
error norm follows a Maxwell distribution, mean ``2 sigma sqrt(2/pi)`` and
standard deviation ``sigma sqrt(3 - 8/pi)``. With a wrong alignment they must not.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.errors import GeometryError, InputFileError, NotSupportedError
from markercl.evaluation import (
    evaluate,
    evaluate_files,
    identity_alignment,
    load_alignment,
    save_alignment,
    write_evaluation,
)
from markercl.evaluation.alignment import Alignment
from markercl.evaluation.plots import FIGURES
from markercl.geometry import quat_xyzw_from_matrix, rotation_about_axis, rotation_distance
from markercl.io.mocap import make_trajectory
from markercl.io.motive import MotiveBody, write_motive_csv
from markercl.io.poses import PoseTable, write_poses_csv, write_tum
from tests.conftest import read_rrd
from tests.test_evaluation import make_scenario
from tests.tolerances import EVAL_SE_FACTOR, EVAL_TIME_OFFSET_S

MAXWELL_MEAN = 2.0 * math.sqrt(2.0 / math.pi)
MAXWELL_STD = math.sqrt(3.0 - 8.0 / math.pi)


def _matches_noise(stats, sigma) -> float:
    """How many standard errors the reported mean is from the injected noise's mean."""
    return abs(stats.mean - MAXWELL_MEAN * sigma) / (MAXWELL_STD * sigma / math.sqrt(stats.n))


def test_reported_errors_match_the_injected_noise_and_a_wrong_alignment_would_not():
    sc = make_scenario(sigma_m=0.01, sigma_rad=0.01)
    res = evaluate(sc.poses, sc.mocap_b, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert res.alignment.method == "handeye" and res.n_frames > 250
    assert _matches_noise(res.position, sc.sigma_m) < EVAL_SE_FACTOR
    assert _matches_noise(res.orientation, sc.sigma_rad) < EVAL_SE_FACTOR
    # the fitted X, Y are the true ones (to a few mm / tenths of a degree)
    assert float(rotation_distance(res.alignment.R_bodyb_b, sc.R_bodyb_b)) < math.radians(0.3)
    assert np.linalg.norm(res.alignment.t_bodyb_b - sc.t_bodyb_b) < 0.01
    # a 1-degree error in X, or ignoring the body-to-camera offset (umeyama, evo -a), is plainly visible
    wrong = replace(
        res.alignment,
        R_a_ref=rotation_about_axis(np.array([0.0, 1.0, 0.0]), math.radians(1.0)) @ res.alignment.R_a_ref,
        source="file test",
    )
    bad = evaluate(sc.poses, sc.mocap_b, alignment=wrong, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert _matches_noise(bad.position, sc.sigma_m) > 10 * EVAL_SE_FACTOR
    assert _matches_noise(bad.orientation, sc.sigma_rad) > 3 * EVAL_SE_FACTOR
    pos_only = evaluate(sc.poses, sc.mocap_b, align="umeyama", time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert _matches_noise(pos_only.position, sc.sigma_m) > 10 * EVAL_SE_FACTOR
    assert pos_only.orientation.mean == pytest.approx(float(rotation_distance(sc.R_bodyb_b, np.eye(3))), abs=0.02)


def test_the_errors_are_those_of_the_frames():
    sc = make_scenario()
    res = evaluate(sc.poses, sc.mocap_b, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    rows = res.row
    assert np.array_equal(res.t_est, sc.poses.t_ab[rows])
    assert np.allclose(res.position_error_m, np.linalg.norm(res.t_est - res.t_true, axis=1))
    # against the exact truth at the estimates' times: only interpolation and alignment errors remain
    assert float(np.max(np.linalg.norm(res.t_true - sc.t_ab[rows], axis=1))) < 0.01
    assert res.frame == tuple(sc.poses.frame[i] for i in rows)
    assert res.association.counts["status no_detection"] == 8
    with pytest.raises(ValueError):
        res.t_true[0, 0] = 1.0  # results are read-only


def test_moving_rig_a_needs_its_body():
    sc = make_scenario(a_moving=True)
    res = evaluate(sc.poses, sc.mocap_b, sc.mocap_a, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert res.alignment.reference == "body_a"
    assert _matches_noise(res.position, sc.sigma_m) < EVAL_SE_FACTOR
    assert _matches_noise(res.orientation, sc.sigma_rad) < EVAL_SE_FACTOR
    assert float(rotation_distance(res.alignment.R_a_ref, sc.R_a_bodya)) < math.radians(0.3)
    static = evaluate(sc.poses, sc.mocap_b, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert static.position.mean > 3 * res.position.mean


def test_clock_offset_is_found_from_the_data():
    sc = make_scenario(clock_offset=-1.37)
    res = evaluate(sc.poses, sc.mocap_b, estimate_offset=True, tolerance_s=0.011)
    assert res.time_offset is not None and res.time_offset.refined
    assert abs(res.association.time_offset_s - sc.clock_offset) < EVAL_TIME_OFFSET_S
    assert _matches_noise(res.position, sc.sigma_m) < EVAL_SE_FACTOR
    # a wrong clock without estimation shows as error
    off = evaluate(sc.poses, sc.mocap_b, time_offset_s=sc.clock_offset + 0.2, tolerance_s=0.011)
    assert off.position.mean > 2 * res.position.mean


def test_alignment_estimated_on_one_run_applies_to_another(tmp_path):
    calib = make_scenario(motion_seed=1)
    test = make_scenario(motion_seed=2, sigma_m=0.02, sigma_rad=0.005)
    res1 = evaluate(calib.poses, calib.mocap_b, time_offset_s=calib.clock_offset, tolerance_s=0.011)
    path = save_alignment(tmp_path / "alignment.yaml", res1.alignment)
    al = load_alignment(path)
    assert al.source == f"file {path}" and al.reference == "world"
    assert float(rotation_distance(al.R_bodyb_b, res1.alignment.R_bodyb_b)) < 1e-12
    assert np.allclose(al.t_a_ref, res1.alignment.t_a_ref, atol=1e-12)
    res2 = evaluate(test.poses, test.mocap_b, alignment=al, time_offset_s=test.clock_offset, tolerance_s=0.011)
    assert res2.alignment is al and res2.inlier.all()
    assert _matches_noise(res2.position, test.sigma_m) < EVAL_SE_FACTOR
    assert _matches_noise(res2.orientation, test.sigma_rad) < EVAL_SE_FACTOR
    with pytest.raises(NotSupportedError, match="with --body-a"):
        evaluate(test.poses, test.mocap_b, alignment=replace(al, reference="body_a"))


def test_broken_alignment_files(tmp_path):
    p = tmp_path / "a.yaml"
    p.write_text("format: markercl-alignment/1\nreference: world\nT_a_ref: {quat_xyzw: [0, 0, 0], t_m: [0, 0, 0]}\n")
    with pytest.raises(InputFileError, match="a.yaml: T_a_ref: expected quat_xyzw"):
        load_alignment(p)
    p.write_text("just: text\n")
    with pytest.raises(InputFileError, match="not a markercl alignment file"):
        load_alignment(p)
    with pytest.raises(InputFileError, match="file not found"):
        load_alignment(tmp_path / "missing.yaml")


def test_ground_truth_already_in_rig_a_with_align_none():
    sc = make_scenario(sigma_m=0.0, sigma_rad=0.0)
    gt = make_trajectory("", sc.te_mocap - sc.clock_offset, sc.t_ab, quat_xyzw_from_matrix(sc.R_ab))
    res = evaluate(sc.poses, gt, align="none", association="nearest", tolerance_s=1e-6)
    assert res.alignment.method == "none" and res.n_frames == len(sc.poses) - 8
    assert res.position.max < 1e-9 and res.orientation.max < 1e-9


def test_icp_and_space_association_for_unsynchronised_data():
    sc = make_scenario(sigma_m=0.005)
    poses = replace(sc.poses, timestamp=np.full(len(sc.poses), np.nan))
    with pytest.raises(NotSupportedError, match="correspondences in time"):
        evaluate(poses, sc.mocap_b, align="handeye", association="space")
    res = evaluate(poses, sc.mocap_b, align="icp", association="space")
    assert res.association.mode == "space" and res.n_frames == len(sc.poses) - 8
    assert float(rotation_distance(res.alignment.R_a_ref, sc.R_a_w)) < math.radians(2.0)
    with pytest.raises(InputFileError, match="no estimate has a timestamp.*--association space"):
        evaluate(poses, sc.mocap_b, align="icp")


def test_position_only_mocap_defaults_to_umeyama():
    sc = make_scenario()
    pos_only = make_trajectory("RigB", sc.mocap_b.time_s, sc.mocap_b.t_w_body, None)
    res = evaluate(sc.poses, pos_only, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert res.alignment.method == "umeyama" and res.orientation.n == 0
    assert res.metrics()["orientation_error_deg"] is None
    with pytest.raises(NotSupportedError, match="positions only"):
        evaluate(sc.poses, pos_only, align="handeye")


# --- outputs -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def result():
    sc = make_scenario(n_outliers=3)
    return evaluate(sc.poses, sc.mocap_b, time_offset_s=sc.clock_offset, tolerance_s=0.011)


def test_metrics_json_and_errors_csv(result, tmp_path):
    written = write_evaluation(result, tmp_path / "out", plots=False, save_alignment_path=tmp_path / "al.yaml")
    assert {p.name for p in written} == {"metrics.json", "errors.csv", "al.yaml"}
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["n_frames"] == result.n_frames
    assert m["units"] == {
        "position_error": "mm",
        "orientation_error": "deg",
        "position": "m",
        "distance": "m",
        "time": "s",
    }
    for key in ("position_error_mm", "orientation_error_deg"):
        assert {"mean", "median", "rmse", "std", "max", "p25", "p75", "p95"} <= set(m[key])
    assert m["position_error_mm"]["rmse"] == pytest.approx(1e3 * float(np.sqrt(np.mean(result.position_error_m**2))))
    assert m["orientation_error_deg"]["mean"] == pytest.approx(math.degrees(result.orientation.mean))
    assert m["alignment"]["sigma_position_mm"] == pytest.approx(1e3 * result.alignment.sigma_position_m)
    assert m["alignment"]["method"] == "handeye" and m["alignment"]["n_inliers"] < m["alignment"]["n_frames"]
    assert m["association"]["n_associated"] == result.n_frames
    assert sum(m["association"]["not_associated"].values()) + result.n_frames == m["association"]["n_rows"]
    lines = (tmp_path / "out" / "errors.csv").read_text().splitlines()
    assert lines[0].startswith("frame,timestamp,mocap_time,x_est") and len(lines) == result.n_frames + 1
    header, first = lines[0].split(","), lines[1].split(",")
    assert header[17:20] == ["position_error_mm", "orientation_error_deg", "distance_m"]
    assert first[0] == result.frame[0] and float(first[17]) == pytest.approx(1e3 * result.position_error_m[0])
    assert float(first[18]) == pytest.approx(math.degrees(result.orientation_error_rad[0]))
    assert load_alignment(tmp_path / "al.yaml").method == "handeye"


def test_figures_are_written(result, tmp_path):
    written = write_evaluation(result, tmp_path, plots=True)
    names = {p.name for p in written}
    assert set(FIGURES) <= names
    for f in FIGURES:
        data = (tmp_path / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_without_matplotlib_plots_fail_clearly_but_the_numbers_are_written(result, tmp_path, monkeypatch):
    for mod in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, mod, None)
    with pytest.raises(NotSupportedError, match="matplotlib.*--no-plots"):
        write_evaluation(result, tmp_path, plots=True)
    assert (tmp_path / "metrics.json").is_file() and (tmp_path / "errors.csv").is_file()


# --- files and the command line ------------------------------------------------------------------


def _files(tmp_path, sc, **kw):
    t = sc.mocap_b.time_s
    full = np.arange(t[0], t[-1] + 1e-9, np.median(np.diff(t)))
    pos = np.full((full.size, 3), np.nan)
    q = np.full((full.size, 4), np.nan)
    k = np.searchsorted(full, t - 1e-9)
    pos[k] = sc.mocap_b.t_w_body
    q[k] = sc.mocap_b.quat_xyzw
    bodies = [
        MotiveBody(
            "RigA",
            np.tile(sc.mocap_a.t_w_body[0], (full.size, 1)),  # rig A static
            np.tile(sc.mocap_a.quat_xyzw[0], (full.size, 1)),
        ),
        MotiveBody("RigB", pos, q),
    ]
    mocap = write_motive_csv(tmp_path / "mocap.csv", full, bodies, frame_rate=100.0, **kw)
    poses = write_poses_csv(tmp_path / "poses.csv", sc.poses)
    return poses, mocap


def test_cli_evaluate_end_to_end(tmp_path):
    sc = make_scenario()
    poses, mocap = _files(tmp_path, sc, length_units="Millimeters", crlf=True)
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        [
            "evaluate",
            str(poses),
            str(mocap),
            "--body-b",
            "RigB",
            "--out",
            str(out),
            "--time-offset",
            str(sc.clock_offset),
            "--tolerance",
            "0.011",
            "--save-alignment",
            str(tmp_path / "al.yaml"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "position error [mm]: mean" in r.output and "alignment: handeye" in r.output
    m = json.loads((out / "metrics.json").read_text())
    assert (
        _matches_noise(type("S", (), {"mean": m["position_error_mm"]["mean"] / 1e3, "n": m["n_frames"]}), sc.sigma_m)
        < EVAL_SE_FACTOR
    )
    assert all((out / f).is_file() for f in FIGURES)
    # apply the saved alignment to the TUM export of the same estimates, without figures
    tum = write_tum(tmp_path / "est.tum", sc.poses)
    r = CliRunner().invoke(
        cli,
        [
            "evaluate",
            str(tum),
            str(mocap),
            "--body-b",
            "RigB",
            "--out",
            str(tmp_path / "o2"),
            "--alignment",
            str(tmp_path / "al.yaml"),
            "--time-offset",
            str(sc.clock_offset),
            "--tolerance",
            "0.011",
            "--no-plots",
        ],
    )
    assert r.exit_code == 0, r.output
    m2 = json.loads((tmp_path / "o2" / "metrics.json").read_text())
    assert m2["position_error_mm"]["mean"] == pytest.approx(m["position_error_mm"]["mean"], rel=1e-6)
    assert not (tmp_path / "o2" / FIGURES[0]).exists()


@pytest.mark.parametrize(
    "args,expect",
    [
        (["--body-b", "RigC"], "no rigid body named 'RigC'; the rigid bodies in this file are: 'RigA', 'RigB'"),
        ([], "name the rigid body"),
        (["--body-b", "RigB", "--time-offset", "500"], "no estimate could be associated"),
        (["--body-b", "RigB", "--alignment", "x.yaml", "--align", "umeyama"], "do not combine it with --align"),
        (["--body-b", "RigB", "--body-a", "RigB"], "both name 'RigB'"),
    ],
)
def test_cli_user_errors_are_one_line(tmp_path, args, expect):
    sc = make_scenario(duration=20.0, n_failed=0)
    poses, mocap = _files(tmp_path, sc)
    r = CliRunner().invoke(cli, ["evaluate", str(poses), str(mocap), "--out", str(tmp_path / "o"), "--no-plots"] + args)
    assert r.exit_code == 1, r.output
    assert expect in r.output and "Traceback" not in r.output
    assert r.output.strip().count("\n") == 0 and r.output.startswith("markercl: error:")


def test_cli_refuses_a_file_that_is_not_mocap(tmp_path):
    sc = make_scenario(duration=20.0, n_failed=0)
    poses, _ = _files(tmp_path, sc)
    bad = tmp_path / "notes.csv"
    bad.write_text("hello,world\n1,2\n")
    r = CliRunner().invoke(cli, ["evaluate", str(poses), str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "notes.csv" in r.output and "generic CSV" in r.output


def test_degenerate_data_is_refused_with_the_reason():
    sc = make_scenario(duration=20.0)
    frozen = make_trajectory(
        "RigB",
        sc.mocap_b.time_s,
        np.tile(sc.mocap_b.t_w_body[0], (len(sc.mocap_b), 1)),
        np.tile(sc.mocap_b.quat_xyzw[0], (len(sc.mocap_b), 1)),
    )
    with pytest.raises(GeometryError, match="handeye.*hardly rotates"):
        evaluate(sc.poses, frozen, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    with pytest.raises(GeometryError, match="static"):
        evaluate(sc.poses, frozen, align="umeyama", time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert identity_alignment().method == "none" and isinstance(identity_alignment(), Alignment)


def test_evaluate_files_reads_every_mocap_kind(tmp_path):
    sc = make_scenario(duration=20.0)
    poses, mocap = _files(tmp_path, sc)
    a = evaluate_files(poses, mocap, body_b="RigB", time_offset_s=sc.clock_offset, tolerance_s=0.011)
    tab = PoseTable.from_arrays(
        [str(i) for i in range(len(sc.mocap_b))], sc.mocap_b.R_w_body, sc.mocap_b.t_w_body, timestamp=sc.mocap_b.time_s
    )
    gt_tum = write_tum(tmp_path / "mocap.tum", tab)
    b = evaluate_files(poses, gt_tum, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert b.n_frames == a.n_frames
    assert b.position.mean == pytest.approx(a.position.mean, rel=1e-3)


def test_evaluation_imports_neither_opencv_nor_matplotlib_nor_rerun():
    import subprocess

    code = (
        "import sys, markercl.evaluation, markercl.io.motive, markercl.io.mocap\n"
        "print(','.join(k for k in ('cv2', 'matplotlib', 'rerun') if k in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "", r.stdout + r.stderr


def test_cli_evaluate_rrd_reads_back_with_truth_estimates_and_errors(tmp_path):
    pytest.importorskip("rerun")
    from markercl.evaluation.pipeline import evaluate_files

    sc = make_scenario()
    poses, mocap = _files(tmp_path, sc)
    rrd = tmp_path / "eval.rrd"
    args = ["--body-b", "RigB", "--time-offset", str(sc.clock_offset), "--tolerance", "0.011"]
    r = CliRunner().invoke(
        cli, ["evaluate", str(poses), str(mocap), "--out", str(tmp_path / "o"), "--no-plots", "--rrd", str(rrd), *args]
    )
    assert r.exit_code == 0, r.output
    res = evaluate_files(poses, mocap, body_b="RigB", time_offset_s=sc.clock_offset, tolerance_s=0.011)
    table = read_rrd(rrd)
    cols = set(table.column_names)
    for ent in (
        "/world/truth/rig_b:Transform3D:translation",
        "/world/estimate/rig_b:Transform3D:translation",
        "/world/estimate/rig_b:Transform3D:mat3x3",
        "/errors/position_mm:Scalars:scalars",
        "/errors/orientation_deg:Scalars:scalars",
        "/world/error:LineStrips3D:strips",
        "/world/truth/track:Points3D:positions",
    ):
        assert ent in cols, ent
    frames = table.column("frame").to_pylist()
    by_frame = {}
    for col, key in (
        ("/world/truth/rig_b:Transform3D:translation", "t_true"),
        ("/world/estimate/rig_b:Transform3D:translation", "t_est"),
        ("/errors/position_mm:Scalars:scalars", "pos"),
        ("/errors/orientation_deg:Scalars:scalars", "rot"),
    ):
        for f, v in zip(frames, table.column(col).to_pylist()):
            if f is not None and v is not None:
                by_frame.setdefault(f, {})[key] = np.array(v[0] if key.startswith("t_") else v, dtype=float)
    assert sorted(by_frame) == sorted(int(x) for x in res.row)
    for k, row in enumerate(res.row):
        got = by_frame[int(row)]
        np.testing.assert_allclose(got["t_true"], res.t_true[k], atol=1e-5)  # float32 in the recording
        np.testing.assert_allclose(got["t_est"], res.t_est[k], atol=1e-5)
        np.testing.assert_allclose(got["pos"].ravel()[0], 1e3 * res.position_error_m[k], rtol=1e-12)  # mm
        np.testing.assert_allclose(got["rot"].ravel()[0], np.degrees(res.orientation_error_rad[k]), rtol=1e-12)  # deg


def test_cli_evaluate_out_must_be_a_folder_checked_first(tmp_path):
    sc = make_scenario()
    poses, mocap = _files(tmp_path, sc)
    r = CliRunner().invoke(
        cli,
        [
            "evaluate",
            str(poses),
            str(mocap),
            "--body-b",
            "RigB",
            "--out",
            str(poses),
            "--time-offset",
            str(sc.clock_offset),
        ],
    )
    assert r.exit_code == 2 and "--out" in r.output and "position error" not in r.output


def test_large_errors_get_a_note_pointing_at_the_time_association(tmp_path):
    """Estimates matched with the mocap at the wrong clock offset: the numbers are not the estimator's."""
    sc = make_scenario()
    poses, mocap = _files(tmp_path, sc)
    good = evaluate_files(poses, mocap, body_b="RigB", time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert not any("time association" in n for n in good.notes())
    bad = evaluate_files(
        poses, mocap, body_b="RigB", time_offset_s=sc.clock_offset + 0.5, tolerance_s=0.011, align="umeyama"
    )
    notes = bad.notes()
    assert any("--estimate-time-offset" in n for n in notes), notes
    assert "note: the mean position error" in bad.summary() and bad.metrics()["notes"] == notes


def test_too_few_associated_frames_for_the_fit_says_why(tmp_path):
    sc = make_scenario()
    ts = sc.poses.timestamp.copy()
    ts[3:] += 1000.0  # all but three estimates after the end of the mocap take
    sc.poses = replace(sc.poses, timestamp=ts)
    poses, mocap = _files(tmp_path, sc)
    with pytest.raises(GeometryError) as ei:
        evaluate_files(poses, mocap, body_b="RigB", time_offset_s=sc.clock_offset, tolerance_s=0.011)
    msg = str(ei.value)
    assert "needs at least 5" in msg and "3 of" in msg and "after the mocap" in msg and "mocap times" in msg
