"""Refinement, covariance and the full solve from pixels.

PoseLib's refinement checks: analytic Jacobian against central finite
differences, residual = 0 and gradient = 0 at the truth, convergence to the
truth from a perturbed start; then statistics: with pixel noise the refined
errors are distributed as the covariance says (NEES), and solve() statuses.
"""

import numpy as np
import pytest

from markercl.camera import Camera
from markercl.geometry import rotation_distance, so3_exp
from markercl.rig import Rig
from markercl.solver import FINITE_POSE, STATUSES, BearingModel, CameraModel, RigGeometry, closed_form, refine, solve
from markercl.solver.crlb import pose_covariance
from markercl.solver.problems import c905_like_camera, random_problems, visible_problems
from markercl.solver.refinement import residuals
from tests.tolerances import GRADIENT_AT_TRUTH, JACOBIAN_REL, NEES_SIGMAS, POSE_EXACT_M, POSE_EXACT_RAD

CAM = c905_like_camera()
FISHEYE = Camera(
    K=[[420.0, 0, 640], [0, 420.0, 400], [0, 0, 1]],
    dist=[0.05, -0.01, 0.002, -0.0005],
    model="fisheye",
    width=1280,
    height=800,
)
RIG_A = Rig("A", CAM, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
RIG_B = Rig("B", CAM, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])
# offsets of 35% of the baseline, asymmetric, rod tilted; the camera still sees the other rig
RIG_A_OFF = Rig("A", CAM, L=[-0.25, -0.2, 0.12], R=[0.58, -0.25, 0.05])
RIG_B_OFF = Rig("B", FISHEYE, L=[-0.5, 0.26, -0.05], R=[0.25, 0.2, 0.02])

VIEW = dict(cone_a=np.radians(22), cone_b=np.radians(22), roll=np.pi)


def pixels_of(R, t, rig_a, rig_b):
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    Xa = np.einsum("nij,kj->nki", R, np.stack([gb.L_m[0], gb.R_m[0]])) + t[:, None]
    Xb = np.einsum("nji,nkj->nki", R, np.stack([ga.L_m[0], ga.R_m[0]])[None] - t[:, None])
    return rig_a.camera.pixels_from_rays(Xa), rig_b.camera.pixels_from_rays(Xb)


def setup_refine(rig_a, rig_b, R, t, uv_a, uv_b, sigma=0.3):
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    XB = np.stack([gb.L_m, gb.R_m], axis=1)
    XA = np.stack([ga.L_m, ga.R_m], axis=1)
    w = np.full((len(t), 2), 1.0 / sigma)
    return dict(
        XB=XB,
        XA=XA,
        model_a=CameraModel(rig_a.camera),
        model_b=CameraModel(rig_b.camera),
        obs_a=uv_a,
        obs_b=uv_b,
        w_a=w,
        w_b=w,
    )


@pytest.mark.parametrize("rigs", [(RIG_A, RIG_B), (RIG_A_OFF, RIG_B_OFF)], ids=["paper", "offsets_fisheye"])
def test_jacobian_matches_finite_differences(rigs):
    rng = np.random.default_rng(1)
    P, uv_a, uv_b = visible_problems(rng, 50, *rigs, distance=(2.0, 8.0), **VIEW)
    # evaluate away from the truth, where the residual is not zero
    R = so3_exp(rng.normal(scale=0.02, size=(P.n, 3))) @ P.R_ab
    t = P.t_ab + rng.normal(scale=0.05, size=(P.n, 3))
    D = setup_refine(*rigs, R, t, uv_a, uv_b)
    r0, J = residuals(R, t, **D)
    h = 1e-6
    num = np.empty_like(J)
    for k in range(6):
        d = np.zeros((P.n, 6))
        d[:, k] = h

        def at(dd):
            return residuals(so3_exp(dd[:, :3]) @ R, t + dd[:, 3:], **D, jacobian=False)

        num[:, :, k] = (at(d) - at(-d)) / (2 * h)
    scale = np.max(np.abs(J), axis=(1, 2), keepdims=True)
    assert np.max(np.abs(num - J) / scale) < JACOBIAN_REL


def test_bearing_model_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    P = random_problems(rng, 50, max_offset=0.35, foot_range=(0.1, 0.9))
    R = so3_exp(rng.normal(scale=0.02, size=(P.n, 3))) @ P.R_ab
    t = P.t_ab + rng.normal(scale=0.05, size=(P.n, 3))
    ma, mb = BearingModel(P.rays_a), BearingModel(P.rays_b)
    D = dict(
        XB=np.stack([P.rig_b.L_m, P.rig_b.R_m], 1),
        XA=np.stack([P.rig_a.L_m, P.rig_a.R_m], 1),
        model_a=ma,
        model_b=mb,
        obs_a=ma.observation,
        obs_b=mb.observation,
        w_a=np.ones((P.n, 2)),
        w_b=np.ones((P.n, 2)),
    )
    _, J = residuals(R, t, **D)
    h = 1e-6
    for k in range(6):
        d = np.zeros((P.n, 6))
        d[:, k] = h
        num = (
            residuals(so3_exp(d[:, :3]) @ R, t + d[:, 3:], **D, jacobian=False)
            - residuals(so3_exp(-d[:, :3]) @ R, t - d[:, 3:], **D, jacobian=False)
        ) / (2 * h)
        assert np.max(np.abs(num - J[:, :, k])) < JACOBIAN_REL * np.max(np.abs(J))


@pytest.mark.parametrize("rigs", [(RIG_A, RIG_B), (RIG_A_OFF, RIG_B_OFF)], ids=["paper", "offsets_fisheye"])
def test_residual_and_gradient_vanish_at_the_truth(rigs):
    rng = np.random.default_rng(3)
    P, uv_a, uv_b = visible_problems(rng, 200, *rigs, distance=(2.0, 8.0), **VIEW)
    D = setup_refine(*rigs, P.R_ab, P.t_ab, uv_a, uv_b)
    r, J = residuals(P.R_ab, P.t_ab, **D)
    assert np.max(np.abs(r)) < 1e-9  # weighted (1 / 0.3 px): a few 1e-10 px
    g = np.einsum("nki,nk->ni", J, r)
    assert np.max(np.linalg.norm(g, axis=1) / np.max(np.abs(J), axis=(1, 2))) < GRADIENT_AT_TRUTH


@pytest.mark.parametrize("rigs", [(RIG_A, RIG_B), (RIG_A_OFF, RIG_B_OFF)], ids=["paper", "offsets_fisheye"])
def test_refinement_converges_to_the_truth_from_a_perturbed_start(rigs):
    rng = np.random.default_rng(4)
    P, uv_a, uv_b = visible_problems(rng, 300, *rigs, distance=(2.0, 9.0), **VIEW)
    R0 = so3_exp(rng.normal(scale=0.03, size=(P.n, 3))) @ P.R_ab
    t0 = P.t_ab + rng.normal(scale=0.1, size=(P.n, 3))
    ga, gb = RigGeometry.from_rig(rigs[0]), RigGeometry.from_rig(rigs[1])
    w = np.full((P.n, 2), 1 / 0.3)
    res = refine(R0, t0, uv_a, uv_b, ga, gb, CameraModel(rigs[0].camera), CameraModel(rigs[1].camera), w, w, tol=1e-24)
    assert np.all(res.finite)
    assert np.max(np.linalg.norm(res.t_ab - P.t_ab, axis=1)) < POSE_EXACT_M
    assert np.max(rotation_distance(res.R_ab, P.R_ab)) < POSE_EXACT_RAD
    assert np.max(res.residual) < 1e-8


@pytest.mark.parametrize(
    "kw",
    [
        dict(),
        dict(max_offset=0.35, foot_range=(0.1, 0.9), axis_tilt=0.5),
        dict(distance=(6.5, 40.0), max_offset=0.35, foot_range=(-0.3, 1.3)),
    ],
    ids=["paper", "offsets_asym", "far_beyond_led"],
)
def test_bearing_refinement_noise_free_per_problem_rigs(kw):
    rng = np.random.default_rng(5)
    P = random_problems(rng, 500, **kw)
    cf = closed_form(P.rays_a, P.rays_b, P.rig_a, P.rig_b, "paper")  # an inexact start
    ma, mb = BearingModel(P.rays_a), BearingModel(P.rays_b)
    w = np.ones((P.n, 2))
    res = refine(cf.R_ab, cf.t_ab, ma.observation, mb.observation, P.rig_a, P.rig_b, ma, mb, w, w, tol=1e-24)
    assert np.max(np.linalg.norm(res.t_ab - P.t_ab, axis=1)) < POSE_EXACT_M
    assert np.max(rotation_distance(res.R_ab, P.R_ab)) < POSE_EXACT_RAD


@pytest.mark.parametrize("rigs", [(RIG_A, RIG_B), (RIG_A_OFF, RIG_B_OFF)], ids=["paper", "offsets_fisheye"])
def test_solve_noise_free_pixels_recovers_the_truth(rigs):
    rng = np.random.default_rng(6)
    P, uv_a, uv_b = visible_problems(rng, 400, *rigs, distance=(2.0, 12.0), **VIEW)
    res = solve(uv_a, uv_b, *rigs, sigma_px=0.3)
    assert np.all(res.status == "ok"), np.unique(res.status, return_counts=True)
    assert np.max(np.linalg.norm(res.t_ab - P.t_ab, axis=1)) < POSE_EXACT_M
    assert np.max(rotation_distance(res.R_ab, P.R_ab)) < POSE_EXACT_RAD
    assert np.max(res.residual_px) < 1e-8
    # the closed form it started from is exact too
    assert np.max(np.linalg.norm(res.t_ab_init - P.t_ab, axis=1)) < POSE_EXACT_M


def test_noisy_errors_follow_the_covariance():
    """NEES: e^T C^-1 e over many poses has mean 6 (the dimension) for an efficient estimator.

    With n poses its standard error is sqrt(12 / n); the refined estimate
    must lie within NEES_SIGMAS of it, the closed form (6 of 8
    coordinates) clearly above the bound.
    """
    rng = np.random.default_rng(7)
    n = 600
    P, uv_a, uv_b = visible_problems(rng, n, RIG_A, RIG_B, distance=(3.5, 6.5), **VIEW)
    sigma = 0.3
    na = uv_a + rng.normal(scale=sigma, size=uv_a.shape)
    nb = uv_b + rng.normal(scale=sigma, size=uv_b.shape)
    res = solve(na, nb, RIG_A, RIG_B, sigma_px=sigma)
    assert np.all(res.status == "ok")
    e = np.concatenate([np.stack([_rotvec_err(res.R_ab, P.R_ab)], 0)[0], P.t_ab - res.t_ab], axis=1)
    C = pose_covariance(
        P.R_ab,
        P.t_ab,
        RigGeometry.from_rig(RIG_A),
        RigGeometry.from_rig(RIG_B),
        CameraModel(CAM),
        CameraModel(CAM),
        sigma,
    )
    nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(C), e)
    assert abs(np.mean(nees) - 6.0) < NEES_SIGMAS * np.sqrt(12.0 / n), np.mean(nees)
    # the reported covariance is the bound at the estimate: close to the one at the truth
    np.testing.assert_allclose(
        np.sqrt(np.einsum("nii->n", res.covariance[:, 3:, 3:])), np.sqrt(np.einsum("nii->n", C[:, 3:, 3:])), rtol=0.02
    )
    # residual: 2 redundant coordinates of 8 -> RMS about sigma * sqrt(2 / 8)
    assert 0.8 < np.sqrt(np.mean(res.residual_px**2)) / (sigma * 0.5) < 1.2
    cf_err = np.concatenate([_rotvec_err(res.R_ab_init, P.R_ab), P.t_ab - res.t_ab_init], axis=1)
    cf_nees = np.einsum("ni,nij,nj->n", cf_err, np.linalg.inv(C), cf_err)
    assert np.mean(cf_nees) > 6.0 + NEES_SIGMAS * np.sqrt(12.0 / n)
    # ... and its own linearised covariance (refine=False) describes it
    cf = solve(na, nb, RIG_A, RIG_B, sigma_px=sigma, refine=False)
    np.testing.assert_allclose(cf.t_ab, res.t_ab_init, rtol=0, atol=1e-12)
    own = np.einsum("ni,nij,nj->n", cf_err, np.linalg.inv(cf.covariance), cf_err)
    assert abs(np.mean(own) - 6.0) < NEES_SIGMAS * np.sqrt(12.0 / n), np.mean(own)


def _rotvec_err(R_est, R_true):
    """Left rotation-vector error: R_true = exp([e]x) R_est."""
    from markercl.geometry import so3_log

    return so3_log(R_true @ np.swapaxes(R_est, 1, 2))


def test_sigma_shapes_and_weights():
    rng = np.random.default_rng(8)
    P, uv_a, uv_b = visible_problems(rng, 5, RIG_A, RIG_B, **VIEW)
    na = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    nb = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    ref = solve(na, nb, RIG_A, RIG_B, sigma_px=0.3)
    for s in (np.full(5, 0.3), np.full((2, 2), 0.3), np.full((5, 2, 2), 0.3)):
        r = solve(na, nb, RIG_A, RIG_B, sigma_px=s)
        np.testing.assert_allclose(r.t_ab, ref.t_ab, rtol=0, atol=1e-12)
    # scaling every sigma scales the covariance, not the pose
    r = solve(na, nb, RIG_A, RIG_B, sigma_px=0.6)
    np.testing.assert_allclose(r.t_ab, ref.t_ab, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.covariance, 4 * ref.covariance, rtol=1e-6, atol=0)
    # a noisier LED pulls less
    s = np.full((5, 2, 2), 0.3)
    s[:, 0, 0] = 30.0
    r = solve(na, nb, RIG_A, RIG_B, sigma_px=s)
    assert np.all(r.status == "ok") and not np.allclose(r.t_ab, ref.t_ab, atol=1e-6)
    for bad in (0.0, -1.0, np.nan, np.ones(3)):
        with pytest.raises(ValueError, match="sigma_px"):
            solve(na, nb, RIG_A, RIG_B, sigma_px=bad)


def test_solve_statuses_and_single_pair():
    rng = np.random.default_rng(9)
    P, uv_a, uv_b = visible_problems(rng, 6, RIG_A, RIG_B, **VIEW)
    a, b = uv_a.copy(), uv_b.copy()
    a[0, 1] = a[0, 0] + 0.5  # LED images 0.5 px apart
    a[1, 0] = np.nan  # missing centroid
    b[2] = b[2, ::-1]  # L/R swapped in one image only
    res = solve(a, b, RIG_A, RIG_B)
    assert set(res.status) <= set(STATUSES)
    assert res.status[0] == "degenerate" and "px apart" in res.detail[0]
    assert res.status[1] == "invalid_input"
    assert res.status[2] == "inconsistent" and res.residual_px[2] > 3.0
    assert np.all(res.status[3:] == "ok")
    finite = np.isin(res.status, list(FINITE_POSE))
    assert np.all(np.isnan(res.t_ab[~finite])) and np.all(np.isfinite(res.t_ab[finite]))
    assert np.all(np.isnan(res.covariance[~finite])) and np.all(np.isfinite(res.covariance[finite]))
    assert np.all(res.detail[res.status == "ok"] == "")
    # a single pair, (2, 2) inputs
    one = solve(uv_a[4], uv_b[4], RIG_A, RIG_B)
    assert one.R_ab.shape == (1, 3, 3) and one.status.shape == (1,) and one.status[0] == "ok"
    np.testing.assert_allclose(one.t_ab[0], P.t_ab[4], atol=POSE_EXACT_M)
    # without refinement: the closed form, its residual, and a covariance
    cf = solve(uv_a, uv_b, RIG_A, RIG_B, refine=False)
    assert np.all(cf.status == "ok") and np.all(cf.iterations == 0)
    assert np.max(np.linalg.norm(cf.t_ab - P.t_ab, axis=1)) < POSE_EXACT_M
    assert np.all(np.isfinite(cf.covariance))
    with pytest.raises(ValueError, match=r"\(N, 2, 2\)"):
        solve(np.zeros((3, 2)), uv_b, RIG_A, RIG_B)


def test_paper_start_refines_to_the_same_optimum():
    rng = np.random.default_rng(10)
    P, uv_a, uv_b = visible_problems(rng, 300, RIG_A_OFF, RIG_B_OFF, distance=(3.0, 8.0), **VIEW)
    na = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    nb = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    ex = solve(na, nb, RIG_A_OFF, RIG_B_OFF, method="exact", tol=1e-24)
    pa = solve(na, nb, RIG_A_OFF, RIG_B_OFF, method="paper", tol=1e-24)
    both = (ex.status == "ok") & (pa.status == "ok")
    assert both.mean() > 0.95
    np.testing.assert_allclose(pa.t_ab[both], ex.t_ab[both], rtol=0, atol=POSE_EXACT_M)
    # with the default tolerance both stop within a small fraction of the standard deviation
    d = solve(na, nb, RIG_A_OFF, RIG_B_OFF)
    assert np.max(np.linalg.norm(d.t_ab - ex.t_ab, axis=1) / d.sigma_position) < 1e-3


def test_refinement_statuses_ill_conditioned_and_not_converged():
    rng = np.random.default_rng(11)
    P, uv_a, uv_b = visible_problems(rng, 50, RIG_A, RIG_B, **VIEW)
    na = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    nb = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    ref = solve(na, nb, RIG_A, RIG_B)
    assert np.all(ref.status == "ok")
    # a covariance limit below what 0.3 px allows flags every pose, which keeps its pose
    strict = solve(na, nb, RIG_A, RIG_B, max_rel_sigma=1e-5)
    assert np.all(strict.status == "ill_conditioned") and np.all(np.isfinite(strict.t_ab))
    assert all("predicted position std" in d for d in strict.detail)
    np.testing.assert_array_equal(strict.t_ab, ref.t_ab)
    # one step cannot meet a 1e-24 tolerance from a noisy start
    short = solve(na, nb, RIG_A, RIG_B, max_iter=1, tol=1e-24)
    assert np.all(short.status == "not_converged") and np.all(np.isfinite(short.t_ab))
    assert np.all(short.iterations == 1)
    # quaternions and standard deviations of the result
    q = ref.quat_xyzw
    assert q.shape == (50, 4) and np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all((ref.sigma_position > 1e-4) & (ref.sigma_position < 0.1))


def test_two_candidates_refined_and_the_truth_wins():
    """A camera beyond its LEDs admits a second distance root; after refining both, the truth is first."""
    cam = CAM
    rig_a = Rig("A", cam, L=[0.15, 0, 0], R=[0.95, 0, 0])  # camera 0.15 m beyond L
    rig_b = Rig("B", cam, L=[-0.9, 0, 0], R=[-0.1, 0, 0])  # camera 0.1 m beyond R
    rng = np.random.default_rng(12)
    P, uv_a, uv_b = visible_problems(rng, 300, rig_a, rig_b, distance=(2.0, 8.0), **VIEW)
    res = solve(uv_a, uv_b, rig_a, rig_b)
    assert np.all(res.status == "ok")
    two = res.closed_form.hypotheses.count == 2
    assert two.sum() > 10
    assert np.max(np.linalg.norm(res.t_ab - P.t_ab, axis=1)) < POSE_EXACT_M
    h = res.hypotheses
    assert np.all(h.valid[two, 1]) and np.all(h.score[two, 1] > 1e3 * h.score[two, 0])


@pytest.mark.parametrize("rigs", [(RIG_A, RIG_B), (RIG_A_OFF, RIG_B_OFF)], ids=["paper", "offsets_fisheye"])
def test_solve_from_a_given_closed_form_and_rays_equals_the_full_solve(rigs):
    """The LED selection hands over its closed form and rays: the result must be the same."""
    rng = np.random.default_rng(7)
    P, uv_a, uv_b = visible_problems(rng, 40, *rigs, distance=(2.0, 8.0), **VIEW)
    uv_a = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    uv_b = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    full = solve(uv_a, uv_b, *rigs, sigma_px=0.3)
    # the selection computed a bigger batch; it passes the rows of the chosen observations
    rays_a = rigs[0].camera.rays_from_pixels(uv_a)
    rays_b = rigs[1].camera.rays_from_pixels(uv_b)
    big = closed_form(np.concatenate([rays_a[::-1], rays_a]), np.concatenate([rays_b[::-1], rays_b]), *rigs)
    rows = np.arange(P.n, 2 * P.n)
    given = solve(uv_a, uv_b, *rigs, sigma_px=0.3, closed_form_init=big.take(rows), rays=(rays_a, rays_b))
    assert list(given.status) == list(full.status)
    np.testing.assert_allclose(given.t_ab, full.t_ab, atol=1e-12, rtol=0)
    np.testing.assert_allclose(given.R_ab, full.R_ab, atol=1e-12, rtol=0)
    np.testing.assert_allclose(given.covariance, full.covariance, rtol=1e-9, atol=1e-18)
    with pytest.raises(ValueError, match="closed_form_init"):
        solve(uv_a, uv_b, *rigs, closed_form_init=big)


def test_small_spd_solvers_single_matrix_path_equals_the_batch_path(rng):
    """The N = 1 Cholesky path (Python floats, used by one-pose refinements) gives the batch path's
    results to the last bit, and the same NaN for a matrix that is not positive definite."""
    from markercl.solver import _vec as V

    for _ in range(20):
        M = rng.normal(size=(6, 6))
        A = M @ M.T + 1e-3 * np.eye(6)
        b = rng.normal(size=6)
        A2 = np.stack([A, A], axis=-1)  # batch of two: the vectorised path
        b2 = np.stack([b, b], axis=-1)
        L1, L2 = V.cholesky_soa(A[:, :, None]), V.cholesky_soa(A2)
        assert np.array_equal(L1[:, :, 0], L2[:, :, 0])
        x1, x2 = V.cholesky_solve_soa(L1, b[:, None]), V.cholesky_solve_soa(L2, b2)
        assert np.array_equal(x1[:, 0], x2[:, 0])
        np.testing.assert_allclose(A @ x1[:, 0], b, rtol=1e-9, atol=1e-9)
        C1, C2 = V.cholesky_inverse_soa(L1), V.cholesky_inverse_soa(L2)
        assert np.array_equal(C1[:, :, 0], C2[:, :, 0])
        np.testing.assert_allclose(C1[:, :, 0] @ A, np.eye(6), atol=1e-6)
    bad = np.diag([1.0, 2.0, -1.0, 3.0, 1.0, 1.0])
    Lb1, Lb2 = V.cholesky_soa(bad[:, :, None]), V.cholesky_soa(np.stack([bad, bad], axis=-1))
    assert np.array_equal(np.isnan(Lb1[:, :, 0]), np.isnan(Lb2[:, :, 0])) and np.isnan(Lb1[2, 2, 0])
    xb1 = V.cholesky_solve_soa(Lb1, np.ones((6, 1)))
    xb2 = V.cholesky_solve_soa(Lb2, np.ones((6, 2)))
    assert np.array_equal(np.isnan(xb1[:, 0]), np.isnan(xb2[:, 0]))


def test_a_poses_covariance_does_not_depend_on_its_batch():
    """A row refined alone (N = 1, or the last row left in its block) gets the covariance it gets in a
    batch: the undamped J^T J, not the Levenberg-Marquardt matrix with its damping (a bug until the
    damping was added to a copy: for one row the transposed J^T J was a view)."""
    rng = np.random.default_rng(21)
    P, uv_a, uv_b = visible_problems(rng, 8, RIG_A, RIG_B, **VIEW)
    uv_a = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    uv_b = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    batch = solve(uv_a, uv_b, RIG_A, RIG_B)
    assert np.all(batch.status == "ok")
    for i in range(P.n):
        one = solve(uv_a[i], uv_b[i], RIG_A, RIG_B)
        scale = np.sqrt(np.outer(np.diag(batch.covariance[i]), np.diag(batch.covariance[i])))
        np.testing.assert_allclose(one.t_ab[0], batch.t_ab[i], rtol=0, atol=1e-12)
        assert np.max(np.abs(one.covariance[0] - batch.covariance[i]) / scale) < 1e-12
