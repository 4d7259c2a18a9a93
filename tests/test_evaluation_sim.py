"""Evaluation on the simulator's own files (``markercl simulate``): the issue's "must show".

The simulator writes the true ``T_ab`` per frame (``groundtruth.csv``), a Motive
1.23 export of rigid bodies RigA and RigB whose frames are not the camera frames
(``mocap.csv``, y-up world, tracking gaps, its own clock) and the true fixed
transforms (``mocap_truth.yaml``). Known noise is added to the true poses; the
evaluation must report that noise back, recover the fixed transforms, and would
not with a wrong alignment.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from markercl.cli import cli
from markercl.evaluation import evaluate, evaluate_files, load_alignment
from markercl.geometry import matrix_from_quat_xyzw, rotation_about_axis, rotation_distance, so3_exp, so3_log
from markercl.io.mocap import read_mocap
from markercl.io.poses import PoseTable, read_poses, write_poses_csv
from tests.test_evaluation_pipeline import _matches_noise
from tests.tolerances import EVAL_SE_FACTOR, EVAL_STD_FACTOR, EVAL_TIME_OFFSET_S

OFFSET = -0.35  # t_mocap = t_camera + OFFSET (s), the simulator's --mocap-time-offset
SIGMA_M, SIGMA_RAD = 0.01, 0.01


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "run"
    args = [
        "simulate",
        str(out),
        "--frames",
        "240",
        "--seed",
        "11",
        "--motion",
        "smooth",
        "--resolution",
        "160x120",
        "--margin",
        "1",
        "--mocap-time-offset",
        str(OFFSET),
        "-q",
    ]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    gt = read_poses(out / "groundtruth.csv")
    rng = np.random.default_rng(20260111)
    n = len(gt)
    noisy = PoseTable.from_arrays(
        gt.frame,
        so3_exp(rng.normal(0, SIGMA_RAD, (n, 3))) @ gt.R_ab,
        gt.t_ab + rng.normal(0, SIGMA_M, (n, 3)),
        timestamp=gt.timestamp,
    )
    write_poses_csv(out / "noisy.csv", noisy)
    truth = yaml.safe_load((out / "mocap_truth.yaml").read_text())
    return out, truth


def _pose(node):
    return matrix_from_quat_xyzw(np.array(node["quat_xyzw"])), np.array(node["t"])


def _within_std(R, t, R_true, t_true, std_rot, std_t):
    return np.all(np.abs(so3_log(R @ R_true.T)) < EVAL_STD_FACTOR * std_rot) and np.all(
        np.abs(t - t_true) < EVAL_STD_FACTOR * std_t
    )


def test_reported_errors_match_the_noise_added_to_the_simulated_truth(sim):
    out, truth = sim
    res = evaluate_files(out / "noisy.csv", out / "mocap.csv", body_b="RigB", time_offset_s=OFFSET)
    assert res.n_frames >= 0.9 * 240 and res.alignment.method == "handeye"
    assert _matches_noise(res.position, SIGMA_M) < EVAL_SE_FACTOR
    assert _matches_noise(res.orientation, SIGMA_RAD) < EVAL_SE_FACTOR
    al = res.alignment
    R_aw, t_aw = _pose(truth["T_a_w"])
    R_y, t_y = _pose(truth["T_bodyb_b"])
    assert _within_std(al.R_a_ref, al.t_a_ref, R_aw, t_aw, al.std_rot_a_ref_rad, al.std_t_a_ref_m)
    assert _within_std(al.R_bodyb_b, al.t_bodyb_b, R_y, t_y, al.std_rot_bodyb_b_rad, al.std_t_bodyb_b_m)
    # with the true transforms from mocap_truth.yaml: the same noise
    true = evaluate_files(
        out / "noisy.csv",
        out / "mocap.csv",
        body_b="RigB",
        time_offset_s=OFFSET,
        alignment_path=out / "mocap_truth.yaml",
    )
    assert _matches_noise(true.position, SIGMA_M) < EVAL_SE_FACTOR
    assert _matches_noise(true.orientation, SIGMA_RAD) < EVAL_SE_FACTOR


def test_a_wrong_alignment_would_not_match(sim):
    out, truth = sim
    kw = dict(body_b="RigB", time_offset_s=OFFSET)
    # position only (evo -a): the body-to-camera rotation shows as a constant orientation error
    pos_only = evaluate_files(out / "noisy.csv", out / "mocap.csv", align="umeyama", **kw)
    R_y, _ = _pose(truth["T_bodyb_b"])
    assert _matches_noise(pos_only.orientation, SIGMA_RAD) > 10 * EVAL_SE_FACTOR
    assert pos_only.orientation.mean == pytest.approx(float(rotation_distance(R_y, np.eye(3))), abs=0.03)
    # the true alignment turned by one degree about the vertical
    al = load_alignment(out / "mocap_truth.yaml")
    from dataclasses import replace

    tilted = replace(al, R_a_ref=al.R_a_ref @ rotation_about_axis(np.array([0.0, 1.0, 0.0]), math.radians(1.0)))
    bad = evaluate(
        read_poses(out / "noisy.csv"), read_mocap(out / "mocap.csv", "RigB"), alignment=tilted, time_offset_s=OFFSET
    )
    assert _matches_noise(bad.position, SIGMA_M) > 10 * EVAL_SE_FACTOR
    # the simulator's clock offset ignored
    late = evaluate_files(out / "noisy.csv", out / "mocap.csv", body_b="RigB")
    assert _matches_noise(late.position, SIGMA_M) > EVAL_SE_FACTOR


def test_clock_offset_and_moving_reference_on_simulated_files(sim):
    out, truth = sim
    res = evaluate_files(out / "noisy.csv", out / "mocap.csv", body_b="RigB", body_a="RigA", estimate_offset=True)
    assert abs(res.association.time_offset_s - OFFSET) < EVAL_TIME_OFFSET_S
    assert res.alignment.reference == "body_a"
    assert _matches_noise(res.position, SIGMA_M) < EVAL_SE_FACTOR
    R_abody, t_abody = _pose(truth["T_a_bodya"])
    al = res.alignment
    assert _within_std(al.R_a_ref, al.t_a_ref, R_abody, t_abody, al.std_rot_a_ref_rad, al.std_t_a_ref_m)


def test_cli_on_simulated_files_and_groundtruth_with_align_none(sim, tmp_path):
    out, _ = sim
    r = CliRunner().invoke(
        cli,
        [
            "evaluate",
            str(out / "noisy.csv"),
            str(out / "mocap.csv"),
            "--body-b",
            "RigB",
            "--out",
            str(tmp_path / "e"),
            "--time-offset",
            str(OFFSET),
            "--no-plots",
        ],
    )
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert m["association"]["n_rows"] == 240 and m["n_frames"] == m["association"]["n_associated"]
    r = CliRunner().invoke(
        cli,
        [
            "evaluate",
            str(out / "noisy.csv"),
            str(out / "groundtruth.csv"),
            "--align",
            "none",
            "--out",
            str(tmp_path / "g"),
            "--no-plots",
            "--association",
            "nearest",
            "--tolerance",
            "1e-6",
        ],
    )
    assert r.exit_code == 0, r.output
    g = json.loads((tmp_path / "g" / "metrics.json").read_text())
    assert g["n_frames"] == 240
    assert (
        abs(g["position_error_mm"]["mean"] / 1e3 - MAXWELL_MEAN * SIGMA_M) / (MAXWELL_STD * SIGMA_M / math.sqrt(240))
        < EVAL_SE_FACTOR
    )


MAXWELL_MEAN = 2.0 * math.sqrt(2.0 / math.pi)
MAXWELL_STD = math.sqrt(3.0 - 8.0 / math.pi)
