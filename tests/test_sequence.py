"""The sequence smoother (issue 15): model Jacobians, convergence, consistency, partial frames, gaps,
robustness, and the stage that turns per-pair results into smoothed rows."""

from __future__ import annotations

import numpy as np
import pytest

from markercl.geometry import so3_exp
from markercl.pipeline import FrameResult
from markercl.rig import Rig
from markercl.sequence import FixedLagSmoother, Observation, SequenceOptions, SequenceStage
from markercl.sequence.gtsam_smoother import GtsamSmoother, gtsam_available
from markercl.sequence.model import led_residuals, motion_residuals, retract
from markercl.sim.scene import SimConfig, make_camera, project_leds, rig_markers

BACKENDS = [FixedLagSmoother] + ([GtsamSmoother] if gtsam_available() else [])
# the scipy smoother is several times slower: shorter sequences keep the tests to seconds
N = {FixedLagSmoother: 12, GtsamSmoother: 30}
# the fast one for the statistical tests (both backends solve the same problem: see the noise-free
# and wrong-blob tests, which run both)
FAST = BACKENDS[-1]
OFFSET = 0.015  # rig B's images 15 ms after rig A's


def rigs():
    cfg = SimConfig(width=800, height=600)
    ca = make_camera(cfg, "A", np.random.default_rng(1))
    cb = make_camera(cfg, "B", np.random.default_rng(2))
    La, Ra = rig_markers(0.831)
    Lb, Rb = rig_markers(0.757, 0.05, 30.0)  # B's camera off its rod
    return Rig("A", ca, La, Ra), Rig("B", cb, Lb, Rb)


RIG_A, RIG_B = rigs()
# a constant-velocity relative motion (the model's own): B about 5 m in front of A, facing it
R0 = so3_exp(np.array([0.05, np.pi + 0.1, 0.02]))
P0 = np.array([0.3, -0.1, 5.0])
W = np.array([0.1, -0.3, 0.2])  # rad/s, B's frame
V = np.array([0.6, 0.2, -0.5])  # m/s, A's frame


def truth(t):
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    return R0 @ so3_exp(t[:, None] * W), P0 + t[:, None] * V


def observations(k, t, rng, noise, hide=()):
    out = []
    for c, tc in ((0, t), (1, t + OFFSET)):
        R, p = truth(tc)
        view = project_leds(RIG_A, RIG_B, R[0], p[0])
        for m in (0, 1):
            if (c, m) in hide:
                continue
            uv = view.uv_px[c, m] + (noise * rng.standard_normal(2) if noise else 0.0)
            out.append(Observation(c, m, uv, max(noise, 0.3), float(tc)))
    return out


def run(backend, n, noise, seed=0, lag=5, hide_every=None, wrong=None, q=1e-2, start_error=True):
    rng = np.random.default_rng(seed)
    sm = backend(RIG_A, RIG_B, q, q, lag=lag, initial_sigma=(0.5, 1.0, 10.0, 10.0))
    out = []
    for k in range(n):
        t = k / 30
        hide = ((k % 2, k % 4 // 2),) if hide_every and k % hide_every == 1 else ()
        obs = observations(k, t, rng, noise, hide)
        if wrong is not None and k == wrong:
            obs[0] = Observation(
                obs[0].camera, obs[0].marker, obs[0].uv + np.array([12.0, -9.0]), obs[0].sigma, obs[0].time
            )
        R, p = truth(t)
        pose = (R[0], p[0]) if k == 0 else None
        if k == 0 and start_error:  # a per-pair pose is a few mm and mrad off
            pose = (R[0] @ so3_exp(np.array([0.003, -0.002, 0.001])), p[0] + 0.004)
        out += sm.add(k, t, obs, pose=pose, velocity=None if start_error else (W, V))
    out += sm.flush()
    assert [n_.key for n_ in out] == list(range(n)) and len(sm) == 0
    return out


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(3)
    R, p = truth(np.array([0.0, 0.04, 0.07]))
    w, v = rng.normal(0, 0.5, (3, 3)), rng.normal(0, 1, (3, 3))
    st = (R, p, w, v)

    def numeric(f):
        cols = []
        for i in range(36):
            d = np.zeros(36)
            d[i] = 1e-6
            cols.append((f(retract(*st, d)) - f(retract(*st, -d))) / 2e-6)
        return np.array(cols).T

    for cam, dtime in ((0, np.zeros(4)), (0, np.array([0.01, -0.02, 0.015, 0.0])), (1, np.array([0.015] * 4))):
        node = np.array([0, 1, 2, 1])
        pts = (RIG_B if cam == 0 else RIG_A).markers[[0, 1, 0, 1]]
        c = (RIG_A if cam == 0 else RIG_B).camera
        args = (node, dtime, cam, pts, np.zeros((4, 2)), np.full(4, 0.5), c)
        _r, J = led_residuals(*st, *args, jacobian=True)
        Ja = np.zeros((8, 36))
        for i in range(4):
            Ja[2 * i : 2 * i + 2, 12 * node[i] : 12 * node[i] + 12] = J[i]
        Jn = numeric(lambda s, args=args: led_residuals(*s, *args).ravel())
        np.testing.assert_allclose(Ja, Jn, atol=1e-5 * np.abs(Jn).max())
    dt = np.array([0.033, 0.05])
    _r, (Jk, Jk1) = motion_residuals(*st, dt, 0.5, 2.0, jacobian=True)
    Ja = np.zeros((24, 36))
    for i in range(2):
        Ja[12 * i : 12 * i + 12, 12 * i : 12 * i + 24] = np.hstack([Jk[i], Jk1[i]])
    Jn = numeric(lambda s: motion_residuals(*s, dt, 0.5, 2.0).ravel())
    np.testing.assert_allclose(Ja, Jn, atol=1e-6 * np.abs(Jn).max())


@pytest.mark.parametrize("backend", BACKENDS)
def test_noise_free_sequence_converges_to_the_truth(backend):
    """Images of a constant-velocity motion, rig B's 15 ms after rig A's: every node to the truth."""
    for start_error, tol in ((False, 1e-9), (True, 2e-5)):
        # from the true start (pose and velocity): to near machine precision; from a start 4 mm off
        # and at rest, the first node's weak priors (1 m; 10 m/s, rad/s) keep it a few um away
        out = run(backend, N[backend] // 2, noise=0.0, start_error=start_error)
        for n in out:
            R, p = truth(n.time)
            assert np.linalg.norm(n.p - p[0]) < tol
            assert np.linalg.norm(np.eye(3) - R[0].T @ n.R) < tol
            np.testing.assert_allclose(n.v, V, atol=100 * tol)
            np.testing.assert_allclose(n.w, W, atol=100 * tol)
            assert n.n_inliers == 4


def test_noisy_errors_are_consistent_with_the_covariance():
    backend = FAST
    nees, err_seq = [], []
    for seed in range(2):
        for n in run(backend, N[backend], noise=0.5, seed=seed)[3:]:
            d = n.p - truth(n.time)[1][0]
            nees.append(d @ np.linalg.solve(n.covariance[3:6, 3:6], d))
            err_seq.append(np.linalg.norm(d))
    # 3 degrees of freedom: a mean near 3 (the robust weights make it a little smaller)
    assert 1.5 < np.mean(nees) < 4.5, np.mean(nees)
    # and far better than one frame's pixels alone: the per-pair solver on the same noise
    from markercl.solver import solve

    rng = np.random.default_rng(0)
    pp = []
    for k in range(N[backend]):
        R, p = truth(k / 30)
        view = project_leds(RIG_A, RIG_B, R[0], p[0])
        uv = view.uv_px + 0.5 * rng.standard_normal((2, 2, 2))
        r = solve(uv[0], uv[1], RIG_A, RIG_B, sigma_px=0.5)
        pp.append(np.linalg.norm(r.t_ab[0] - p[0]))
    assert np.median(err_seq) < 0.6 * np.median(pp)  # clearly better (measured: about half)


def test_partial_frames_get_a_pose_with_a_larger_covariance():
    backend = FAST
    out = run(backend, N[backend], noise=0.3, seed=5, hide_every=3)
    part = [n for n in out if len(n.observations) == 3]
    full = [n for n in out[3:] if len(n.observations) == 4]
    assert len(part) >= N[backend] // 4
    for n in part:
        assert n.n_inliers == 3
        assert np.linalg.norm(n.p - truth(n.time)[1][0]) < 0.02
    tr = lambda ns: np.median([np.trace(n.covariance[3:6, 3:6]) for n in ns])  # noqa: E731
    assert tr(part) > tr(full)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_wrong_blob_does_not_pull_the_track(backend):
    """One LED pixel 15 px off (a reflection taken for the LED): rejected, the pose stays right."""
    good = run(backend, N[backend] // 2 + 5, noise=0.3, seed=7)
    bad = run(backend, N[backend] // 2 + 5, noise=0.3, seed=7, wrong=6)
    n = bad[6]
    assert n.n_inliers == 3 and not n.inlier[0]
    assert np.linalg.norm(n.p - good[6].p) < 2e-3
    assert np.linalg.norm(n.p - truth(n.time)[1][0]) < 0.01


def test_first_node_needs_a_pose_and_times_must_increase():
    sm = FixedLagSmoother(RIG_A, RIG_B, 1.0, 1.0)
    with pytest.raises(ValueError, match="starting pose"):
        sm.add(0, 0.0, [])
    R, p = truth(0.0)
    sm.add(0, 0.0, observations(0, 0.0, None, 0.0), pose=(R[0], p[0]))
    with pytest.raises(ValueError, match="not after"):
        sm.add(1, 0.0, [])


# ------------------------------------------------------------------ the stage
def frame_result(k, t, rng, noise=0.2, hide=(), distractor=None):
    """A per-pair result as the workers make it: all four LEDs (an ok pose) or blobs only."""
    uv = np.full((2, 2, 2), np.nan)
    for c, tc in ((0, t), (1, t + OFFSET)):
        R, p = truth(tc)
        uv[c] = project_leds(RIG_A, RIG_B, R[0], p[0]).uv_px[c] + noise * rng.standard_normal((2, 2))
    common = dict(frame=f"{k:06d}", timestamp=t, time_a=t, time_b=t + OFFSET, skew=OFFSET)
    if not hide:
        R, p = truth(t)
        return FrameResult(
            status="ok", R_ab=R[0], t_ab=p[0], covariance=np.eye(6) * 1e-6, uv_a=uv[0], uv_b=uv[1],
            led_sigma=np.full((2, 2), noise), blobs_a=uv[0], blobs_b=uv[1], **common,
        )  # fmt: skip
    blobs = [[uv[c, m] for m in (0, 1) if (c, m) not in hide] for c in (0, 1)]
    if distractor is not None:
        blobs[distractor[0]].append(distractor[1])
    return FrameResult(
        status="one_led",
        blobs_a=np.array(blobs[0]).reshape(-1, 2),
        blobs_b=np.array(blobs[1]).reshape(-1, 2),
        blob_sigma_a=np.full(len(blobs[0]), noise),
        blob_sigma_b=np.full(len(blobs[1]), noise),
        **common,
    )


def stage_run(frames, **opts):
    rows = []
    st = SequenceStage(RIG_A, RIG_B, SequenceOptions(motion_noise=(0.01, 0.01), **opts), rows.append)
    for r in frames:
        st.push(r)
    st.close()
    return rows, st.summary


def test_stage_labels_lone_leds_from_the_track_and_keeps_the_order():
    rng = np.random.default_rng(1)
    frames = []
    for k in range(30):
        t = k / 30
        if k % 5 == 3:
            # A's image shows only B's R (with a far distractor); B's image both of A's LEDs
            frames.append(frame_result(k, t, rng, hide={(0, 0)}, distractor=(0, np.array([50.0, 40.0]))))
        else:
            frames.append(frame_result(k, t, rng))
    rows, summ = stage_run(frames, lag=4)
    assert [r.frame for r in rows] == [f.frame for f in frames]
    part = [r for r in rows if r.status == "partial"]
    assert len(part) == 6 and all(r.n_leds == 3 for r in part) and "no A:L" in part[0].detail
    for r in rows:
        assert r.has_pose and np.linalg.norm(r.t_ab - truth(r.timestamp)[1][0]) < 0.01
    assert summ.tracks == 1 and summ.carried == 30 and summ.partial == 6
    assert all(r.n_leds == 4 for r in rows if r.status == "ok")


def test_a_gap_longer_than_max_gap_starts_a_new_track():
    rng = np.random.default_rng(2)
    frames = [frame_result(k, k / 30, rng) for k in range(10)]
    frames += [frame_result(k, k / 30 + 1.0, rng) for k in range(10, 20)]  # a second later
    rows, summ = stage_run(frames, max_gap=0.5)
    assert summ.tracks == 2 and len(rows) == 20 and all(r.status == "ok" for r in rows)
    rows, summ = stage_run(frames, max_gap=2.0)
    assert summ.tracks == 1


def test_frames_before_a_track_keep_their_per_pair_row():
    rng = np.random.default_rng(3)
    frames = [frame_result(k, k / 30, rng, hide={(1, 1)}) for k in range(3)]
    frames += [frame_result(k, k / 30, rng) for k in range(3, 8)]
    rows, summ = stage_run(frames)
    assert [r.status for r in rows[:3]] == ["one_led"] * 3 and all(not r.has_pose for r in rows[:3])
    assert all(r.status == "ok" for r in rows[3:]) and summ.tracks == 1


def test_options_are_checked():
    from markercl.errors import MarkerclError

    for bad in (dict(lag=-1), dict(max_gap=0.0), dict(motion_noise=(1.0,)), dict(motion_noise=(1.0, -1.0))):
        with pytest.raises(MarkerclError):
            SequenceOptions(**bad)
