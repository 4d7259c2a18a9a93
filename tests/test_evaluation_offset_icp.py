"""The estimated clock offset is kept only where it is resolved and better; ICP finds the alignment of a
path the estimates cover only in part, and refuses one it cannot pin down."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from markercl.errors import GeometryError
from markercl.evaluation.alignment import fit_icp
from markercl.evaluation.pipeline import evaluate
from markercl.geometry import compose_poses, invert_pose, quat_xyzw_from_matrix, rotation_distance, so3_exp
from markercl.io.poses import PoseTable
from markercl.io.trajectory import make_trajectory
from tests.test_evaluation import make_scenario
from tests.tolerances import EVAL_TIME_OFFSET_S

# --- the clock offset ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1])
def test_an_offset_of_zero_is_not_replaced_by_an_estimate_within_its_noise(seed):
    sc = make_scenario(seed=seed, clock_offset=0.0)
    given = evaluate(sc.poses, sc.mocap_b, tolerance_s=0.011)
    res = evaluate(sc.poses, sc.mocap_b, estimate_offset=True, tolerance_s=0.011)
    t = res.time_offset
    assert 0 < t.std_s < 0.005 and abs(t.estimated_s) < 4 * t.std_s
    assert not t.kept and t.offset_s == 0.0 and res.association.time_offset_s == 0.0 and t.reason
    assert res.position.mean == given.position.mean  # the result is that of the given offset
    d = res.metrics()["time_offset"]
    assert d["kept"] is False and d["std_s"] == pytest.approx(t.std_s) and d["reason"]
    assert "was not kept" in res.summary() and "ms" in res.summary()


def test_a_real_offset_is_found_kept_and_its_uncertainty_reported():
    sc = make_scenario(clock_offset=0.25)
    res = evaluate(sc.poses, sc.mocap_b, estimate_offset=True, tolerance_s=0.011)
    t = res.time_offset
    assert t.kept and t.offset_s == t.estimated_s and res.association.time_offset_s == t.offset_s
    assert abs(t.offset_s - sc.clock_offset) < EVAL_TIME_OFFSET_S
    assert abs(t.offset_s - sc.clock_offset) < 5 * t.std_s  # the reported std is that of the estimate
    assert t.cost_drop > 2 * t.cost_drop_noise
    assert "estimated" in res.summary() and "±" in res.summary()


def _tripod_take(seed=3, n=30, hold=0.6, rate=100.0, sigma_m=0.0005, sigma_rad=0.0005):
    """Rig B on a tripod: a pose per second held for ``hold`` of the interval around each frame time,
    moved in between (the paper's protocol, and the bundled sample's); mocap noisy, estimates noisy."""
    rng = np.random.default_rng(seed)
    R_w_b = Rotation.from_euler("yxz", rng.uniform(-25, 25, (n, 3)), degrees=True).as_matrix()
    t_w_b = np.stack([rng.uniform(-1, 1, n), rng.uniform(1, 2, n), rng.uniform(3.5, 6.5, n)], 1)
    R_bodyb_b = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()
    t_bodyb_b = np.array([0.05, -0.08, 0.03])
    tm = np.arange(-1.0, n + 1.0, 1.0 / rate)
    k = np.clip(np.floor(tm + 0.5), 0, n - 1).astype(int)
    frac = tm - np.round(tm)
    lo = np.clip(np.where(frac >= 0, k, k - 1), 0, n - 1)
    hi = np.clip(lo + 1, 0, n - 1)
    pos = np.where(frac >= 0, frac, frac + 1)
    w = np.clip((pos - hold / 2) / (1 - hold), 0, 1)
    rot = Rotation.from_matrix(R_w_b)
    R_path = np.stack(
        [
            (rot[a] * Rotation.from_rotvec(wi * (rot[a].inv() * rot[b]).as_rotvec())).as_matrix()
            for a, b, wi in zip(lo, hi, w)
        ]
    )
    t_path = (1 - w)[:, None] * t_w_b[lo] + w[:, None] * t_w_b[hi]
    R_body, t_body = compose_poses(R_path, t_path, *invert_pose(R_bodyb_b, t_bodyb_b))
    R_body = so3_exp(rng.normal(0, sigma_rad, (tm.size, 3))) @ R_body
    t_body = t_body + rng.normal(0, sigma_m, (tm.size, 3))
    mocap = make_trajectory("RigB", tm, t_body, quat_xyzw_from_matrix(R_body), kind="Rigid Body")
    R_ab, t_ab = R_w_b, t_w_b  # rig A's camera is the mocap world here: T_a_w = I
    R_est = so3_exp(rng.normal(0, 0.001, (n, 3))) @ R_ab
    t_est = t_ab + rng.normal(0, 0.001, (n, 3))
    poses = PoseTable.from_arrays([f"{i:06d}" for i in range(n)], R_est, t_est, timestamp=np.arange(n, dtype=float))
    return poses, mocap


def test_a_rig_at_rest_at_every_frame_does_not_fix_the_offset():
    poses, mocap = _tripod_take()
    res = evaluate(poses, mocap, estimate_offset=True, tolerance_s=0.011)
    t = res.time_offset
    assert t.std_s == math.inf and not t.kept and t.offset_s == 0.0
    assert "do not fix it" in t.reason and "not fixed by the data" in res.summary()


# --- icp -----------------------------------------------------------------------------------------


def _c_path(n=600, arc_deg=230.0):
    """A planar C: an arc whose radius grows along it (not a circle: no rotation maps it onto itself)."""
    th = np.radians(np.linspace(0.0, arc_deg, n))
    r = 0.6 + 0.25 * th / th[-1]
    return np.stack([r * np.cos(th), 0.15 * np.sin(0.5 * th), r * np.sin(th)], 1)


def test_icp_aligns_a_c_shaped_path_the_estimates_cover_in_part(rng):
    path = _c_path()
    R_a_w = Rotation.from_euler("xyz", [12.0, -150.0, 8.0], degrees=True).as_matrix()
    t_a_w = np.array([0.4, 0.9, 5.0])
    part = path[60:460:6]  # two thirds of the take, as when the cameras start late and stop early
    est = part @ R_a_w.T + t_a_w + rng.normal(0, 0.002, part.shape)
    al = fit_icp(path, rng.permutation(est))
    assert float(rotation_distance(al.R_a_ref, R_a_w)) < math.radians(0.5)
    assert np.linalg.norm(al.t_a_ref - t_a_w) < 0.01
    assert al.sigma_position_m < 0.003


def test_icp_refuses_a_sub_arc_of_a_circle_it_can_slide_along(rng):
    th = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    circle = np.stack([np.cos(th), 0.0 * th, np.sin(th)], 1) * 1.5
    R = Rotation.from_euler("y", 40, degrees=True).as_matrix()
    est = circle[100:300:4] @ R.T + [0.3, 0.0, 4.0] + rng.normal(0, 0.001, (50, 3))
    with pytest.raises(GeometryError, match="ambiguous --align icp"):
        fit_icp(circle, est)


def test_icp_refuses_estimates_that_fit_nowhere_on_the_path(rng):
    path = _c_path()
    other = np.stack([np.linspace(-1, 1, 80), 0.5 * np.sin(np.linspace(0, 9, 80)), np.linspace(0, 0.3, 80) ** 2], 1)
    with pytest.raises(GeometryError, match="no alignment that fits"):
        fit_icp(path, other + [0, 0, 5])
