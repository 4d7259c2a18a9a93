"""Evaluation building blocks: association, clock offset, alignments, metrics.

Every test draws a seeded scene where the truth is known: rig A's camera fixed
in a y-up mocap world, rig B's camera moving smoothly 4-6 m in front of it and
turning about all three axes, rigid-body frames that differ from the camera
frames (``T_ab = X M Y`` with known ``X``, ``Y``). :func:`make_scenario` is
shared with the other evaluation test files.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from markercl.errors import GeometryError
from markercl.evaluation.alignment import (
    check_position_excitation,
    check_rotation_excitation,
    fit_handeye,
    fit_icp,
    fit_umeyama,
    umeyama,
)
from markercl.evaluation.association import associate, estimate_time_offset, sample_trajectory, slerp
from markercl.evaluation.metrics import error_stats, orientation_errors
from markercl.geometry import (
    compose_poses,
    invert_pose,
    matrix_from_quat_xyzw,
    quat_xyzw_from_matrix,
    rotation_about_axis,
    rotation_distance,
    so3_exp,
    so3_log,
)
from markercl.io.mocap import make_trajectory
from markercl.io.poses import PoseTable
from tests.tolerances import (
    EVAL_INTERP_M,
    EVAL_INTERP_RAD,
    EVAL_SOLVER_AGREE,
    EVAL_STD_FACTOR,
    POSE_EXACT_M,
    POSE_EXACT_RAD,
    ROT_EXACT,
)

SEED = 20260107


def look_at(eye, target):
    """Camera rotations ``R_w_cam`` (OpenCV axes, y down) looking from ``eye`` to ``target``, y-up world."""
    eye = np.atleast_2d(eye)
    z = target - eye
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(np.array([0.0, -1.0, 0.0]), z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)


def make_scenario(
    seed: int = SEED,
    *,
    duration: float = 60.0,
    est_rate: float = 5.0,
    mocap_rate: float = 100.0,
    sigma_m: float = 0.01,
    sigma_rad: float = 0.01,
    clock_offset: float = 0.25,
    a_moving: bool = False,
    n_failed: int = 8,
    n_outliers: int = 0,
    gap=(20.0, 20.8),
    yaw_deg: float = 25.0,
    pitch_deg: float = 15.0,
    roll_deg: float = 10.0,
    motion_seed: int | None = None,
):
    """A seeded evaluation problem with known ``X = T_a_w`` (or ``T_a_bodya``) and ``Y = T_bodyb_b``.

    Mocap time runs from 0 to ``duration``; the estimates' clock is
    ``t_poses = t_mocap - clock_offset`` (so ``time_offset_s = clock_offset``).
    Estimates: true ``T_ab`` with per-axis Gaussian noise ``sigma_m`` on the
    position and ``sigma_rad`` on a left rotation vector; ``n_failed`` rows have
    a failure status, ``n_outliers`` rows a wrong pose. ``motion_seed`` draws another
    motion (and noise) with the same fixed transforms (a second run of one setup).
    """
    rng = np.random.default_rng(seed)
    c_a = np.array([0.3, 1.1, -0.2])
    R_w_a = look_at(c_a, c_a + np.array([0.2, 0.0, 5.0]))[0]
    # fixed body frames, 10-40 deg from the cameras and 5-15 cm off their centres
    R_bodyb_b = rotation_about_axis(rng.normal(size=3), math.radians(rng.uniform(10, 40)))
    t_bodyb_b = rng.uniform(0.05, 0.15, 3) * rng.choice([-1, 1], 3)
    R_bodya_a = rotation_about_axis(rng.normal(size=3), math.radians(rng.uniform(10, 40)))
    t_bodya_a = rng.uniform(0.05, 0.15, 3) * rng.choice([-1, 1], 3)
    if motion_seed is not None:
        rng = np.random.default_rng([seed, motion_seed])
    f = rng.uniform(0.04, 0.2, 6)
    ph = rng.uniform(0, 2 * np.pi, 6)

    def cam_a(t):
        n = t.size
        if not a_moving:
            return np.broadcast_to(R_w_a, (n, 3, 3)).copy(), np.tile(c_a, (n, 1))
        d = Rotation.from_euler(
            "yx", np.stack([8 * np.sin(0.07 * 2 * np.pi * t), 4 * np.sin(0.05 * 2 * np.pi * t)], -1), degrees=True
        ).as_matrix()
        p = c_a + np.stack(
            [0.3 * np.sin(0.03 * 2 * np.pi * t), 0.05 * np.sin(0.1 * t), 0.2 * np.sin(0.02 * 2 * np.pi * t)], -1
        )
        return R_w_a @ d, p

    def cam_b(t):
        p = c_a + np.stack(
            [
                1.5 * np.sin(f[0] * 2 * np.pi * t + ph[0]),
                0.4 * np.sin(f[1] * 2 * np.pi * t + ph[1]),
                5.0 + 1.0 * np.sin(f[2] * 2 * np.pi * t + ph[2]),
            ],
            axis=-1,
        )
        R = look_at(p, c_a)
        pert = Rotation.from_euler(
            "yxz",
            np.stack(
                [
                    yaw_deg * np.sin(f[3] * 2 * np.pi * t + ph[3]),
                    pitch_deg * np.sin(f[4] * 2 * np.pi * t + ph[4]),
                    roll_deg * np.sin(f[5] * 2 * np.pi * t + ph[5]),
                ],
                -1,
            ),
            degrees=True,
        ).as_matrix()
        return R @ pert, p

    def truth(t):
        R_wa, t_wa = cam_a(t)
        R_wb, t_wb = cam_b(t)
        R_aw, t_aw = invert_pose(R_wa, t_wa)
        return compose_poses(R_aw, t_aw, R_wb, t_wb)

    tm = np.arange(0.0, duration, 1.0 / mocap_rate)
    R_wb, t_wb = cam_b(tm)
    R_wbody_b, t_wbody_b = compose_poses(R_wb, t_wb, *invert_pose(R_bodyb_b, t_bodyb_b))
    R_wa, t_wa = cam_a(tm)
    R_wbody_a, t_wbody_a = compose_poses(R_wa, t_wa, *invert_pose(R_bodya_a, t_bodya_a))
    pos_b = t_wbody_b.copy()
    lost = (tm > gap[0]) & (tm < gap[1])
    pos_b[lost] = np.nan
    q_b = quat_xyzw_from_matrix(R_wbody_b) * rng.choice([-1.0, 1.0], size=(tm.size, 1))  # arbitrary sign
    mocap_b = make_trajectory("RigB", tm, pos_b, q_b, source="<scenario>", kind="Rigid Body")
    mocap_a = make_trajectory(
        "RigA", tm, t_wbody_a, quat_xyzw_from_matrix(R_wbody_a), source="<scenario>", kind="Rigid Body"
    )

    te_mocap = np.arange(1.0, duration - 1.0, 1.0 / est_rate) + rng.uniform(0, 1 / mocap_rate)
    R_ab, t_ab = truth(te_mocap)
    n = te_mocap.size
    R_est = so3_exp(rng.normal(0.0, sigma_rad, (n, 3))) @ R_ab
    t_est = t_ab + rng.normal(0.0, sigma_m, (n, 3))
    status = ["ok"] * n
    failed = rng.choice(n, n_failed, replace=False) if n_failed else np.zeros(0, int)
    for k in failed:
        status[k] = "no_detection"
    out_rows = np.setdiff1d(np.arange(n), failed)
    outliers = rng.choice(out_rows, n_outliers, replace=False) if n_outliers else np.zeros(0, int)
    if len(outliers):  # (scipy < 1.14 cannot make zero random rotations)
        R_est[outliers] = Rotation.random(len(outliers), random_state=seed).as_matrix()
    t_est[outliers] += rng.uniform(0.5, 1.5, (len(outliers), 3))
    poses = PoseTable.from_arrays(
        [f"{k:06d}" for k in range(n)], R_est, t_est, timestamp=te_mocap - clock_offset, status=status
    )
    for k in failed:
        poses.t_ab[k] = np.nan
        poses.quat_xyzw[k] = np.nan
    R_a_w, t_a_w = invert_pose(R_w_a, c_a)
    return SimpleNamespace(
        mocap_b=mocap_b,
        mocap_a=mocap_a,
        poses=poses,
        R_ab=R_ab,
        t_ab=t_ab,
        te_mocap=te_mocap,
        R_a_w=R_a_w,
        t_a_w=t_a_w,
        R_bodyb_b=R_bodyb_b,
        t_bodyb_b=t_bodyb_b,
        R_bodya_a=R_bodya_a,
        t_bodya_a=t_bodya_a,
        R_a_bodya=R_bodya_a.T,
        t_a_bodya=-R_bodya_a.T @ t_bodya_a,
        clock_offset=clock_offset,
        failed=failed,
        outliers=outliers,
        lost=(gap[0], gap[1]),
        sigma_m=sigma_m,
        sigma_rad=sigma_rad,
        truth=truth,
        cam_b=cam_b,
    )


# --- slerp and sampling --------------------------------------------------------------------------


def test_slerp_endpoints_midpoint_and_shortest_arc(rng):
    q0 = quat_xyzw_from_matrix(Rotation.random(50, random_state=1).as_matrix())
    axis = rng.normal(size=(50, 3))
    ang = rng.uniform(0.1, 3.0, 50)
    q1 = quat_xyzw_from_matrix(rotation_about_axis(axis, ang) @ matrix_from_quat_xyzw(q0))
    q1_flipped = -q1
    for u, expect in ((0.0, 0.0), (1.0, 1.0), (0.5, 0.5), (0.25, 0.25)):
        q = slerp(q0, q1_flipped, np.full(50, u))
        R_expect = rotation_about_axis(axis, ang * expect) @ matrix_from_quat_xyzw(q0)
        assert float(np.max(rotation_distance(matrix_from_quat_xyzw(q), R_expect))) < 1e-12


def test_sample_trajectory_interpolates_and_never_bridges_a_gap():
    t = np.arange(0.0, 1.0, 0.01)
    pos = np.stack([t, t**2, np.zeros_like(t)], 1)
    R = rotation_about_axis(np.array([0.0, 0.0, 1.0]), 2.0 * t)
    pos[40:45] = np.nan
    traj = make_trajectory("B", t, pos, quat_xyzw_from_matrix(R))
    q = np.array([0.005, 0.0355, 0.421, 0.43, -0.5, 1.2, 0.99, 0.995])
    s = sample_trajectory(traj, q, "interpolate", tolerance_s=0.01)
    assert s.ok.tolist() == [True, True, False, False, False, False, True, False]
    assert np.allclose(s.t[0], [0.005, 0.00005, 0.0])  # linear between samples
    assert (
        float(rotation_distance(matrix_from_quat_xyzw(s.q[1]), rotation_about_axis(np.array([0, 0, 1.0]), 0.071)))
        < 1e-12
    )  # slerp is exact for a constant rate
    assert list(s.reason[[2, 3, 4, 5, 7]]) == ["rig B's body not tracked"] * 2 + [
        "before the mocap take",
        "after the mocap take",
        "no sample of rig B's body within the tolerance",
    ]
    n = sample_trajectory(traj, q, "nearest", tolerance_s=0.006)
    assert n.ok.tolist() == [True, True, False, False, False, False, True, True]
    assert np.allclose(n.t[1], pos[4]) and n.time[1] == pytest.approx(0.04)


def test_associate_counts_every_row_with_its_reason():
    sc = make_scenario(n_failed=8)
    sc.poses.timestamp[3] = np.nan
    tol = 0.011
    a = associate(sc.poses, sc.mocap_b, mode="interpolate", tolerance_s=tol, time_offset_s=sc.clock_offset)
    c = a.counts
    # brute force: an estimate needs a tracked sample within the tolerance on each side (or exactly at it)
    T = sc.mocap_b.time_s
    tq = sc.te_mocap
    has_lo = np.array([np.any((T <= t) & (T >= t - tol)) for t in tq])
    has_hi = np.array([np.any((T >= t) & (T <= t + tol)) for t in tq])
    usable = ~np.isin(np.arange(len(sc.poses)), np.r_[sc.failed, 3])
    in_gap = int(np.sum(usable & ~(has_lo & has_hi)))
    assert c["status no_detection"] == 8 and c["no timestamp"] == (0 if 3 in sc.failed else 1)
    assert in_gap > 0 and c["rig B's body not tracked"] == in_gap
    assert c["associated"] == len(sc.poses) - 8 - c["no timestamp"] - in_gap == a.n_associated
    assert sum(c.values()) == len(sc.poses)
    # the associated M(t) composed with the true X, Y is the truth
    R, t = compose_poses(*compose_poses(sc.R_a_w, sc.t_a_w, a.R_ref_bodyb, a.t_ref_bodyb), sc.R_bodyb_b, sc.t_bodyb_b)
    assert float(np.max(np.linalg.norm(t - sc.t_ab[a.index], axis=1))) < EVAL_INTERP_M
    assert float(np.max(rotation_distance(R, sc.R_ab[a.index]))) < EVAL_INTERP_RAD
    late = associate(sc.poses, sc.mocap_b, time_offset_s=100.0)
    assert late.n_associated == 0 and late.counts["after the mocap take"] == len(sc.poses) - 8 - c["no timestamp"]


def test_associate_with_a_moving_rig_a():
    sc = make_scenario(a_moving=True)
    a = associate(sc.poses, sc.mocap_b, sc.mocap_a, tolerance_s=0.011, time_offset_s=sc.clock_offset)
    R, t = compose_poses(
        *compose_poses(sc.R_a_bodya, sc.t_a_bodya, a.R_ref_bodyb, a.t_ref_bodyb), sc.R_bodyb_b, sc.t_bodyb_b
    )
    assert a.n_associated > 200
    assert float(np.max(np.linalg.norm(t - sc.t_ab[a.index], axis=1))) < EVAL_INTERP_M
    assert float(np.max(rotation_distance(R, sc.R_ab[a.index]))) < EVAL_INTERP_RAD


# --- clock offset --------------------------------------------------------------------------------


def test_time_offset_from_rotation_angles_alone():
    sc = make_scenario(clock_offset=0.7)
    est = estimate_time_offset(sc.poses, sc.mocap_b, tolerance_s=0.011)
    # the angle stage is good to a few mocap intervals; the evaluation refines it (test_evaluation_pipeline)
    assert abs(est.offset_s - 0.7) < 3 * est.step_s
    assert est.cost_rad < 0.5 * est.cost_median_rad and est.search_lo_s < 0.7 < est.search_hi_s
    near = estimate_time_offset(sc.poses, sc.mocap_b, initial_s=0.5, max_offset_s=0.5, tolerance_s=0.011)
    assert abs(near.offset_s - est.offset_s) < 1e-3


def test_time_offset_without_rotation_is_refused():
    sc_static = make_scenario(sigma_rad=0.0)
    # freeze rig B's orientation in the estimates: no rotation signal at all
    R0 = sc_static.poses.R_ab[np.flatnonzero(sc_static.poses.ok)[0]]
    sc_static.poses.quat_xyzw[sc_static.poses.ok] = quat_xyzw_from_matrix(R0)
    with pytest.raises(GeometryError, match="hardly rotates"):
        estimate_time_offset(sc_static.poses, sc_static.mocap_b)


# --- alignments ----------------------------------------------------------------------------------


def test_umeyama_recovers_a_rigid_motion_exactly_and_never_reflects(rng):
    src = rng.normal(size=(30, 3))
    R = Rotation.random(random_state=3).as_matrix()
    t = rng.normal(size=3)
    R_hat, t_hat = umeyama(src, src @ R.T + t)
    assert float(rotation_distance(R_hat, R)) < ROT_EXACT and np.allclose(t_hat, t, atol=1e-12)
    mirrored = src * np.array([1.0, 1.0, -1.0])  # the best orthogonal map is a reflection
    R_m, _ = umeyama(src, mirrored)
    assert np.linalg.det(R_m) == pytest.approx(1.0)


def _assoc_truth(sc, mocap_a=None):
    a = associate(sc.poses, sc.mocap_b, mocap_a, tolerance_s=0.011, time_offset_s=sc.clock_offset)
    return a, sc.poses.R_ab[a.index], sc.poses.t_ab[a.index]


def test_handeye_noise_free_recovers_both_fixed_transforms():
    sc = make_scenario(sigma_m=0.0, sigma_rad=0.0)
    a, _, _ = _assoc_truth(sc)
    # exact estimates at the associated mocap times (interpolation error would otherwise show)
    R_true, t_true = compose_poses(
        *compose_poses(sc.R_a_w, sc.t_a_w, a.R_ref_bodyb, a.t_ref_bodyb), sc.R_bodyb_b, sc.t_bodyb_b
    )
    al = fit_handeye(a.R_ref_bodyb, a.t_ref_bodyb, R_true, t_true)
    assert float(rotation_distance(al.R_a_ref, sc.R_a_w)) < POSE_EXACT_RAD
    assert float(rotation_distance(al.R_bodyb_b, sc.R_bodyb_b)) < POSE_EXACT_RAD
    assert np.linalg.norm(al.t_a_ref - sc.t_a_w) < POSE_EXACT_M
    assert np.linalg.norm(al.t_bodyb_b - sc.t_bodyb_b) < POSE_EXACT_M
    assert al.n_inliers == al.n_frames == a.n_associated


@pytest.mark.parametrize("n_outliers", [0, 12])
def test_handeye_noisy_is_consistent_with_its_own_uncertainty(n_outliers):
    sc = make_scenario(n_outliers=n_outliers)
    a, R_est, t_est = _assoc_truth(sc)
    al = fit_handeye(a.R_ref_bodyb, a.t_ref_bodyb, R_est, t_est)
    # errors of X and Y within a few of their standard deviations, per component
    e_rot_X = so3_log(al.R_a_ref @ sc.R_a_w.T)
    e_rot_Y = so3_log(al.R_bodyb_b @ sc.R_bodyb_b.T)
    assert np.all(np.abs(e_rot_X) < EVAL_STD_FACTOR * al.std_rot_a_ref_rad)
    assert np.all(np.abs(e_rot_Y) < EVAL_STD_FACTOR * al.std_rot_bodyb_b_rad)
    assert np.all(np.abs(al.t_a_ref - sc.t_a_w) < EVAL_STD_FACTOR * al.std_t_a_ref_m)
    assert np.all(np.abs(al.t_bodyb_b - sc.t_bodyb_b) < EVAL_STD_FACTOR * al.std_t_bodyb_b_m)
    assert al.sigma_position_m == pytest.approx(sc.sigma_m, rel=0.15)
    assert al.sigma_rotation_rad == pytest.approx(sc.sigma_rad, rel=0.15)
    # every injected outlier is flagged, and (almost) nothing else
    out_pos = np.flatnonzero(np.isin(a.index, sc.outliers))
    assert not np.any(al.inlier[out_pos])
    assert al.n_frames - al.n_inliers <= n_outliers + 2


def test_handeye_outliers_would_pull_a_plain_least_squares_fit():
    sc = make_scenario(n_outliers=12)
    a, R_est, t_est = _assoc_truth(sc)
    robust = fit_handeye(a.R_ref_bodyb, a.t_ref_bodyb, R_est, t_est, robust=True)
    plain = fit_handeye(a.R_ref_bodyb, a.t_ref_bodyb, R_est, t_est, robust=False)
    err = lambda al: float(rotation_distance(al.R_a_ref, sc.R_a_w))  # noqa: E731
    assert err(plain) > 5 * err(robust)


def test_handeye_refuses_degenerate_motion():
    sc = make_scenario()
    a, R_est, t_est = _assoc_truth(sc)
    n = a.n_associated
    # static: the same mocap pose every time
    with pytest.raises(GeometryError, match="hardly rotates"):
        fit_handeye(np.broadcast_to(a.R_ref_bodyb[0], (n, 3, 3)), np.tile(a.t_ref_bodyb[0], (n, 1)), R_est, t_est)
    # straight-line translation without rotation
    line = a.t_ref_bodyb[0] + np.linspace(0, 2, n)[:, None] * np.array([1.0, 0.2, 0.0])
    with pytest.raises(GeometryError, match="hardly rotates"):
        fit_handeye(np.broadcast_to(a.R_ref_bodyb[0], (n, 3, 3)), line, R_est, t_est)
    # rotation about one (vertical) axis only, as for a robot on the floor
    R_yaw = rotation_about_axis(np.array([0.0, 1.0, 0.0]), np.linspace(-0.8, 0.8, n)) @ a.R_ref_bodyb[0]
    with pytest.raises(GeometryError, match="one axis only.*0.00.*shift along"):
        fit_handeye(R_yaw, a.t_ref_bodyb, R_est, t_est)
    with pytest.raises(GeometryError, match="at least 5"):
        fit_handeye(a.R_ref_bodyb[:4], a.t_ref_bodyb[:4], R_est[:4], t_est[:4])


def test_position_only_alignments_refuse_static_and_straight_line_paths(rng):
    base = rng.normal(size=3)
    with pytest.raises(GeometryError, match="static"):
        check_position_excitation(base + rng.normal(0, 1e-4, (50, 3)))
    with pytest.raises(GeometryError, match="straight line"):
        check_position_excitation(
            base + np.linspace(0, 3, 50)[:, None] * np.array([1.0, 0.0, 0.5]) + rng.normal(0, 1e-4, (50, 3))
        )
    e = check_position_excitation(base + rng.normal(0, 1.0, (50, 3)))
    assert e[0] >= e[1] >= e[2] > 0.5
    with pytest.raises(GeometryError, match="straight line"):
        fit_umeyama(np.linspace(0, 3, 20)[:, None] * np.ones(3), np.zeros((20, 3)))
    assert check_rotation_excitation(Rotation.random(30, random_state=4).as_matrix())[1] > 0.5


def test_umeyama_alignment_is_exact_when_the_body_is_the_camera():
    sc = make_scenario(sigma_m=0.0, sigma_rad=0.0)
    a, _, _ = _assoc_truth(sc)
    t_true = np.einsum("ij,nj->ni", sc.R_a_w, a.t_ref_bodyb) + sc.t_a_w  # Y = I
    al = fit_umeyama(a.t_ref_bodyb, t_true)
    assert float(rotation_distance(al.R_a_ref, sc.R_a_w)) < POSE_EXACT_RAD
    assert np.linalg.norm(al.t_a_ref - sc.t_a_w) < POSE_EXACT_M
    assert np.allclose(al.R_bodyb_b, np.eye(3)) and not al.estimates_body_to_camera


def test_icp_aligns_without_correspondences_and_refuses_a_symmetric_path(rng):
    sc = make_scenario(sigma_m=0.002)
    path = sc.mocap_b.t_w_body
    est = np.einsum("ij,nj->ni", sc.R_a_w, path[::37]) + sc.t_a_w + rng.normal(0, 0.002, (len(path[::37]), 3))
    al = fit_icp(path, rng.permutation(est))
    assert float(rotation_distance(al.R_a_ref, sc.R_a_w)) < math.radians(0.5)
    assert np.linalg.norm(al.t_a_ref - sc.t_a_w) < 0.02
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = np.stack([np.cos(th), np.zeros_like(th), np.sin(th)], 1) * 2.0
    on_circle = np.einsum("ij,nj->ni", sc.R_a_w, circle[::7]) + sc.t_a_w
    with pytest.raises(GeometryError, match="ambiguous"):
        fit_icp(circle, on_circle)


# --- metrics -------------------------------------------------------------------------------------


def test_error_stats_by_hand():
    s = error_stats([4.0, 1.0, np.nan, 3.0, 2.0])
    assert (s.n, s.mean, s.median, s.min, s.max) == (4, 2.5, 2.5, 1.0, 4.0)
    assert s.rmse == pytest.approx(math.sqrt(7.5)) and s.std == pytest.approx(math.sqrt(1.25))
    assert (s.p25, s.p75) == (pytest.approx(1.75), pytest.approx(3.25)) and s.p95 == pytest.approx(3.85)
    empty = error_stats([])
    assert empty.n == 0 and math.isnan(empty.mean) and empty.to_dict()["mean"] is None


def test_orientation_error_is_the_angle_of_R_est_R_true_T(rng):
    R_true = Rotation.random(10, random_state=5).as_matrix()
    ang = rng.uniform(0, 3.0, 10)
    axis = rng.normal(size=(10, 3))
    left = rotation_about_axis(axis, ang) @ R_true
    assert np.allclose(orientation_errors(left, R_true), ang, atol=1e-12)
    R_nan = R_true.copy()
    R_nan[2] = np.nan
    e = orientation_errors(left, R_nan)
    assert math.isnan(e[2]) and np.allclose(np.delete(e, 2), np.delete(ang, 2))


def test_handeye_refinement_reaches_the_scipy_least_squares_optimum():
    """Our Huber LM on the normal equations and scipy's least_squares(loss='huber') agree."""
    from scipy.optimize import least_squares

    from markercl.evaluation import alignment as A

    sc = make_scenario(n_outliers=10, duration=30.0)
    a, R_est, t_est = _assoc_truth(sc)
    X0 = (so3_exp(np.array([0.03, -0.02, 0.01])) @ sc.R_a_w, sc.t_a_w + 0.05)
    Y0 = (so3_exp(np.array([-0.02, 0.0, 0.03])) @ sc.R_bodyb_b, sc.t_bodyb_b - 0.03)
    sp, sr = sc.sigma_m, sc.sigma_rad
    X, Y = A._refine(a.R_ref_bodyb, a.t_ref_bodyb, R_est, t_est, X0, Y0, sp, sr, True)

    def fun(p):
        r_t, r_R = A._residuals(*A._unpack(p, X0, Y0), a.R_ref_bodyb, a.t_ref_bodyb, R_est, t_est)
        return np.concatenate([r_t / sp, r_R / sr], axis=1).ravel()

    ref = least_squares(
        fun, np.zeros(12), loss="huber", f_scale=A._HUBER_K, x_scale="jac", xtol=1e-14, ftol=1e-14, gtol=1e-14
    )
    R_X, t_X, R_Y, t_Y = A._unpack(ref.x, X0, Y0)
    assert float(rotation_distance(X[0], R_X)) < EVAL_SOLVER_AGREE and np.linalg.norm(X[1] - t_X) < EVAL_SOLVER_AGREE
    assert float(rotation_distance(Y[0], R_Y)) < EVAL_SOLVER_AGREE and np.linalg.norm(Y[1] - t_Y) < EVAL_SOLVER_AGREE


def test_handeye_analytic_jacobian_is_the_central_difference_one():
    import markercl.evaluation.alignment as A

    sc = make_scenario()
    a = associate(sc.poses, sc.mocap_b, tolerance_s=0.011, time_offset_s=sc.clock_offset)
    R_est, t_est = sc.poses.R_ab[a.index], sc.poses.t_ab[a.index]
    X = (so3_exp([0.01, 0.02, -0.03]) @ sc.R_a_w, sc.t_a_w + 0.01)  # off the optimum: residuals not small
    Y = (so3_exp([0.2, -0.1, 0.1]) @ sc.R_bodyb_b.T, -sc.R_bodyb_b.T @ sc.t_bodyb_b + 0.02)
    args = (a.R_ref_bodyb, a.t_ref_bodyb, R_est, t_est, X, Y, 0.01, 0.01)
    Ja, Jn = A._jacobian(*args), A._jacobian_numeric(*args)
    assert np.max(np.abs(Ja - Jn)) < 1e-6 * np.max(np.abs(Jn))
