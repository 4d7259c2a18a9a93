"""`partial` rows (solve --sequence: frames with 1-3 LEDs) are evaluated: apart from the ok rows as
well as with them, against an alignment fitted on the ok rows (they do not pull it)."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import replace

import numpy as np

from markercl.evaluation import evaluate, write_evaluation
from markercl.evaluation.pipeline import errors_csv_text
from tests.test_evaluation import make_scenario
from tests.test_evaluation_pipeline import _matches_noise
from tests.tolerances import EVAL_SE_FACTOR

BIAS_M = 0.05  # the partial rows' position bias: what hidden LEDs may cost, and what must not leak into the fit


def _with_partial(sc, rng, fraction: float = 0.3, sigma_scale: float = 3.0):
    """The scenario's poses with a fraction of the ok rows made ``partial``: 3x the noise and a bias."""
    p = sc.poses
    ok = np.flatnonzero(np.array([s == "ok" for s in p.status]))
    part = rng.choice(ok, int(fraction * ok.size), replace=False)
    t = p.t_ab.copy()
    t[part] += rng.normal(0.0, sigma_scale * sc.sigma_m, (part.size, 3)) + np.array([BIAS_M, 0.0, 0.0])
    status = list(p.status)
    for k in part:
        status[k] = "partial"
    return replace(p, t_ab=t, status=status), part


def test_partial_rows_are_evaluated_apart_against_the_ok_rows_alignment(rng, tmp_path):
    sc = make_scenario(sigma_m=0.005, sigma_rad=0.005)
    poses, part = _with_partial(sc, rng)
    kw = dict(time_offset_s=sc.clock_offset, tolerance_s=0.011)
    res = evaluate(poses, sc.mocap_b, **kw)
    groups = res.by_status()
    assert list(groups) == ["ok", "partial"] and res.fit_statuses == ("ok",)
    n_ok = int(sum(s == "ok" for s in res.frame_status))
    assert groups["ok"][0].n == n_ok and groups["partial"][0].n == res.n_frames - n_ok > 0.25 * res.n_frames
    # the ok rows: the injected noise; the partial rows: about the bias, far above it
    assert _matches_noise(groups["ok"][0], sc.sigma_m) < EVAL_SE_FACTOR
    assert _matches_noise(groups["ok"][1], sc.sigma_rad) < EVAL_SE_FACTOR
    assert abs(groups["partial"][0].median - BIAS_M) < 0.2 * BIAS_M
    # the alignment is the one of the ok rows alone: the partial rows do not move it
    only_ok = evaluate(poses, sc.mocap_b, statuses=("ok",), **kw)
    assert only_ok.n_frames == n_ok and list(only_ok.by_status()) == ["ok"]
    for f in ("R_a_ref", "t_a_ref", "R_bodyb_b", "t_bodyb_b"):
        assert np.allclose(getattr(res.alignment, f), getattr(only_ok.alignment, f), atol=1e-12, rtol=0), f
    assert np.array_equal(groups["ok"][0].to_dict()["mean"], only_ok.position.mean)
    # fitted on every row instead, the bias would have leaked into X and Y
    mixed = evaluate(replace(poses, status=["ok" if s == "partial" else s for s in poses.status]), sc.mocap_b, **kw)
    assert np.linalg.norm(mixed.alignment.t_a_ref - only_ok.alignment.t_a_ref) > 0.1 * BIAS_M
    # outputs: per-status metrics, a status per evaluated frame, a summary line for each
    m = res.metrics()
    assert m["by_status"]["partial"]["n_frames"] == groups["partial"][0].n and m["alignment_fitted_on"] == ["ok"]
    assert m["by_status"]["ok"]["position_error_mm"]["mean"] == groups["ok"][0].mean * 1e3
    rows = list(csv.DictReader(io.StringIO(errors_csv_text(res))))
    assert [r["status"] for r in rows] == list(res.frame_status)
    assert {r["frame"] for r in rows if r["status"] == "partial"} == {poses.frame[k] for k in part} & set(res.frame)
    text = res.summary()
    assert f"partial ({groups['partial'][0].n} frames)" in text and "alignment fitted on the ok rows" in text
    write_evaluation(res, tmp_path, plots=False)
    assert json.loads((tmp_path / "metrics.json").read_text())["by_status"].keys() == {"ok", "partial"}


def test_only_partial_rows_fit_the_alignment_themselves(rng):
    sc = make_scenario(sigma_m=0.005, sigma_rad=0.005)
    poses = replace(sc.poses, status=["partial" if s == "ok" else s for s in sc.poses.status])
    res = evaluate(poses, sc.mocap_b, time_offset_s=sc.clock_offset, tolerance_s=0.011)
    assert res.fit_statuses == ("partial",) and list(res.by_status()) == ["partial"]
    assert _matches_noise(res.position, sc.sigma_m) < EVAL_SE_FACTOR
    assert "partial (" not in res.summary()  # one status: no per-status lines
