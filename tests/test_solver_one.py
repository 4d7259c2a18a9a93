"""The one-pose fast path (solve_one, closed_form_one) against the batched path, its reference.

The batched solver is tested against ground truth elsewhere (test_solver_closed_form.py,
test_solver_refine.py); here every row of seeded batches (noise-free, noisy, damaged, with the
status limits pushed so that every status occurs) is solved again one pose at a time and must
give the batched row: the same status, detail, iterations and candidates, the pose to 1e-12 and
the covariance to 1e-9 of its scale. The fast path must also really be taken (no silent
fallback to the batched path on ordinary input), and its noisy estimates must follow the
Cramer-Rao bound as the batched ones do.
"""

import numpy as np
import pytest

import markercl.solver.one as one_mod
from markercl.camera import Camera
from markercl.geometry import so3_log
from markercl.rig import Rig
from markercl.solver import (
    STATUSES,
    CameraModel,
    RigGeometry,
    closed_form,
    closed_form_one,
    solve,
    solve_one,
)
from markercl.solver.crlb import pose_covariance
from markercl.solver.from_pixels import _DETAIL_LOST as DETAIL_LOST
from markercl.solver.problems import c905_like_camera, random_problems, visible_problems
from tests.tolerances import NEES_SIGMAS

CAM = c905_like_camera()
FISHEYE = Camera(
    K=[[420.0, 0, 640], [0, 420.0, 400], [0, 0, 1]],
    dist=[0.05, -0.01, 0.002, -0.0005],
    model="fisheye",
    width=1280,
    height=800,
)
RATIONAL = Camera(
    K=[[700.0, 0.4, 640], [0, 702.0, 360], [0, 0, 1]],
    dist=[-0.25, 0.05, 0.0005, 0.0002, 0.01, 0.02, 0.01, 0.002, 0.001, -0.0005, 0.0008, 0.0002],
    width=1280,
    height=720,
)
RIGS = {
    "paper": (Rig("A", CAM, L=[-0.4155, 0, 0], R=[0.4155, 0, 0]), Rig("B", CAM, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])),
    "offsets_fisheye": (
        Rig("A", CAM, L=[-0.25, -0.2, 0.12], R=[0.58, -0.25, 0.05]),
        Rig("B", FISHEYE, L=[-0.5, 0.26, -0.05], R=[0.25, 0.2, 0.02]),
    ),
    # cameras beyond an LED: a second root of the distance equation, two candidates refined
    "beyond": (Rig("A", CAM, L=[0.15, 0, 0], R=[0.95, 0, 0]), Rig("B", CAM, L=[-0.9, 0, 0], R=[-0.1, 0, 0])),
    "rational_offset_b": (
        Rig("A", RATIONAL, L=[-0.3, 0.0, 0.0], R=[0.4, 0.0, 0.0]),
        Rig("B", CAM, L=[-0.3785, 0.05, 0.02], R=[0.3785, 0.05, 0.02]),
    ),
}
VIEW = dict(cone_a=np.radians(22), cone_b=np.radians(22), roll=np.pi)

POSE_REL = 1e-12  # |t - t_ref| / |t_ref|, and |R - R_ref| (max element)
COV_REL = 1e-9  # |C - C_ref| / sqrt(C_ref_ii C_ref_jj)


def _damaged_problems(rng, rigs, n):
    """Noisy pixels of ``n`` poses at 2-30 m, one row in five damaged (statuses other than ok)."""
    _, uv_a, uv_b = visible_problems(rng, n, *rigs, distance=(2.0, 30.0), **VIEW)
    a = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    b = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    a[0::5] = uv_a[0::5]  # noise-free rows
    a[1::20, 1] = a[1::20, 0] + rng.uniform(-1.0, 1.0, size=a[1::20, 1].shape)  # LED images one blob
    a[2::20, 0] = np.nan  # a missing centroid
    b[3::20] = b[3::20, ::-1]  # L and R swapped in one image
    a[4::20] = rng.uniform(0.0, 1000.0, size=a[4::20].shape)  # garbage: no pose, or none that fits
    b[6::20] = rng.uniform(0.0, 1000.0, size=b[6::20].shape)
    a[7::20] += rng.normal(scale=4.0, size=a[7::20].shape)  # large noise: inconsistent
    b[8::20, 1] = b[8::20, 0] + 2.5  # close, but above the 2 px limit
    sig = rng.uniform(0.1, 1.0, size=(n, 2, 2))
    return a, b, sig


def _check_rows(ref, rows, what, max_residual_px=3.0):
    """Every row of ``rows`` (PoseResults) against row i of the batched result ``ref``."""
    wandered = 0
    for i, r in enumerate(rows):
        where = f"{what}, row {i}"
        if "inconsistent" in (r.status, ref.status[i]):
            # the best fit of observations that fit no pose: Levenberg-Marquardt wanders (often to
            # kilometres, rejecting and accepting steps by their cost) and the order of a few sums
            # is enough to send the two paths along different iterates. Both end above the limit,
            # or, rarely, one path's last (untested) step leaves a camera's model domain
            # ("no_solution"): either way the frame is flagged unusable.
            for st, res, det in (
                (r.status, r.residual_px, r.detail),
                (ref.status[i], ref.residual_px[i], ref.detail[i]),
            ):
                assert (st == "inconsistent" and res > max_residual_px) or det == DETAIL_LOST, where
            wandered += r.status != ref.status[i]
            continue
        assert r.status == ref.status[i], where
        assert r.detail == ref.detail[i], where
        assert r.iterations == ref.iterations[i], where
        np.testing.assert_array_equal(r.hypotheses.valid[0], ref.hypotheses.valid[i], err_msg=where)
        if r.status not in ("ok", "ill_conditioned", "not_converged"):
            assert np.all(np.isnan(r.t_ab)) and np.all(np.isnan(r.covariance)), where
            continue
        t_ref = ref.t_ab[i]
        assert np.max(np.abs(r.t_ab - t_ref)) <= POSE_REL * np.linalg.norm(t_ref), where
        assert np.max(np.abs(r.R_ab - ref.R_ab[i])) <= POSE_REL, where
        np.testing.assert_allclose(r.residual_px, ref.residual_px[i], rtol=1e-9, atol=1e-12, err_msg=where)
        np.testing.assert_allclose(r.t_ab_init, ref.t_ab_init[i], rtol=0, atol=1e-15 * np.linalg.norm(t_ref))
        C = ref.covariance[i]
        scale = np.sqrt(np.outer(np.diag(C), np.diag(C)))
        assert np.max(np.abs(r.covariance - C) / scale) <= COV_REL, where
    assert wandered <= 0.01 * len(rows) + 1, f"{what}: {wandered} inconsistent rows changed status"


@pytest.fixture
def no_fallback(monkeypatch):
    """Fail if solve_one hands a pose to the batched path (allowed only where the test says)."""
    calls = []

    def batched(*args, **kw):
        calls.append(args)
        return real(*args, **kw)

    real = one_mod._batched
    monkeypatch.setattr(one_mod, "_batched", batched)
    return calls


@pytest.mark.parametrize("family", list(RIGS))
@pytest.mark.parametrize("given", [True, False], ids=["closed_form_given", "from_pixels"])
def test_solve_one_is_row_0_of_the_batched_solve(family, given, no_fallback):
    rigs = RIGS[family]
    rng = np.random.default_rng(list(RIGS).index(family) + 10 * given)
    n = 250 if given else 100
    a, b, sig = _damaged_problems(rng, rigs, n)
    limits = dict(max_rel_sigma=0.01) if family == "paper" else {}  # ill_conditioned at long range
    rows = []
    if given:
        # as the pipeline calls it: the LED selection's closed form (rows of a bigger batch, computed
        # with the default limits) and rays, handed to the batched path too
        rays_a, rays_b = rigs[0].camera.rays_from_pixels(a), rigs[1].camera.rays_from_pixels(b)
        big = closed_form(np.concatenate([rays_a[::-1], rays_a]), np.concatenate([rays_b[::-1], rays_b]), *rigs)
        given_cf = dict(closed_form_init=big.take(np.arange(n, 2 * n)), rays=(rays_a, rays_b))
        ref = solve(a, b, *rigs, sigma_px=sig, **limits, **given_cf)
        for i in range(n):
            cf = big.take(np.array([n + i]))
            rows.append(
                solve_one(a[i], b[i], *rigs, sig[i], closed_form_init=cf, rays=(rays_a[i], rays_b[i]), **limits)
            )
    else:
        ref = solve(a, b, *rigs, sigma_px=sig, **limits)
        rows = [solve_one(a[i], b[i], *rigs, sig[i], **limits) for i in range(n)]
    # the degenerate-input cases must not cost the fast path: it handles them itself
    assert no_fallback == []
    _check_rows(ref, rows, family)
    seen = set(ref.status)
    assert {"ok", "degenerate", "invalid_input", "inconsistent"} <= seen, seen
    if family == "paper":
        assert "ill_conditioned" in seen


def test_statuses_of_the_limits_and_of_garbage(no_fallback):
    """not_converged (one step, a tolerance that cannot be met), ill_conditioned, no_solution and
    behind_camera (random pixels) agree too."""
    rigs = RIGS["beyond"]
    rng = np.random.default_rng(3)
    a, b, sig = _damaged_problems(rng, rigs, 120)
    for kw in (dict(max_iter=1, tol=1e-24), dict(max_iter=2), dict(max_rel_sigma=1e-4, max_residual_px=1.0)):
        ref = solve(a, b, *rigs, sigma_px=sig, **kw)
        rows = [solve_one(a[i], b[i], *rigs, sig[i], **kw) for i in range(len(a))]
        _check_rows(ref, rows, str(kw), kw.get("max_residual_px", 3.0))
    assert "not_converged" in set(solve(a, b, *rigs, sigma_px=sig, max_iter=1, tol=1e-24).status)
    garbage_a = rng.uniform(0.0, 1600.0, size=(150, 2, 2))
    garbage_b = rng.uniform(0.0, 1200.0, size=(150, 2, 2))
    ref = solve(garbage_a, garbage_b, *rigs)
    _check_rows(ref, [solve_one(garbage_a[i], garbage_b[i], *rigs) for i in range(150)], "garbage")
    assert {"no_solution", "behind_camera"} <= set(ref.status), set(ref.status)
    assert set(ref.status) <= set(STATUSES)
    assert no_fallback == []


def _compare_closed_forms(c1, c0, where):
    assert list(c1.status) == list(c0.status) and list(c1.detail) == list(c0.detail), where
    for f in ("score", "alpha", "separation_a", "separation_b"):
        np.testing.assert_allclose(getattr(c1, f), getattr(c0, f), rtol=1e-12, atol=1e-15, err_msg=f"{where}: {f}")
    H1, H0 = c1.hypotheses, c0.hypotheses
    np.testing.assert_array_equal(H1.valid, H0.valid, err_msg=where)
    np.testing.assert_array_equal(H1.in_front, H0.in_front, err_msg=where)
    np.testing.assert_array_equal(H1.iterations, H0.iterations, err_msg=where)
    for f in ("R_ab", "t_ab", "score", "beta", "camera_point_a"):
        x1, x0 = getattr(H1, f), getattr(H0, f)
        np.testing.assert_allclose(x1, x0, rtol=1e-12, atol=1e-13, err_msg=f"{where}: {f}")
    np.testing.assert_allclose(c1.t_ab, c0.t_ab, rtol=1e-12, atol=0, err_msg=where)


@pytest.mark.parametrize(
    "kw",
    [
        dict(),  # the paper's rigs
        dict(foot_range=(0.2, 0.8)),  # d_L != d_R
        dict(foot_range=(-0.3, 1.3)),  # cameras beyond an LED: two roots
        dict(max_offset=0.35, foot_range=(0.2, 0.8), axis_tilt=0.3),  # offsets: the vector iteration
        dict(distance=(20.0, 60.0), cone_a=np.radians(80)),  # long range, sharp beta
    ],
    ids=["paper", "asymmetric", "beyond", "offsets", "far_sharp"],
)
def test_closed_form_one_is_row_0_of_the_batched_closed_form(kw):
    """On rays, over rigs drawn per problem (each row solved with its own rig geometry)."""
    rng = np.random.default_rng(len(kw) + int(10 * kw.get("max_offset", 0)))
    P = random_problems(rng, 200, **kw)
    ra = P.rays_a + rng.normal(scale=3e-4, size=P.rays_a.shape)
    rb = P.rays_b + rng.normal(scale=3e-4, size=P.rays_b.shape)
    ra[::25, 1] = ra[::25, 0] + 1e-5  # degenerate (min_separation)
    rb[1::25] = rng.normal(size=rb[1::25].shape)  # garbage
    ra[2::25, 0] = np.nan  # invalid_input
    ref = closed_form(ra, rb, P.rig_a, P.rig_b)
    for i in range(P.n):
        one = closed_form_one(ra[i], rb[i], P.rig_a.take([i]), P.rig_b.take([i]))
        _compare_closed_forms(one, ref.take(np.array([i])), f"{kw}, row {i}")
    assert {"ok", "degenerate", "invalid_input"} <= set(ref.status)


def test_noisy_one_pose_estimates_follow_the_covariance():
    """NEES of solve_one's estimates against the Cramer-Rao bound at the truth (mean 6 within its
    standard error), as test_solver_refine checks for the batched path."""
    rigs = RIGS["paper"]
    rng = np.random.default_rng(17)
    n = 300
    P, uv_a, uv_b = visible_problems(rng, n, *rigs, distance=(3.5, 6.5), **VIEW)
    na = uv_a + rng.normal(scale=0.3, size=uv_a.shape)
    nb = uv_b + rng.normal(scale=0.3, size=uv_b.shape)
    rows = [solve_one(na[i], nb[i], *rigs, 0.3) for i in range(n)]
    assert all(r.ok for r in rows)
    R = np.stack([r.R_ab for r in rows])
    t = np.stack([r.t_ab for r in rows])
    e = np.concatenate([so3_log(P.R_ab @ np.swapaxes(R, 1, 2)), P.t_ab - t], axis=1)
    ga, gb = RigGeometry.from_rig(rigs[0]), RigGeometry.from_rig(rigs[1])
    C = pose_covariance(P.R_ab, P.t_ab, ga, gb, CameraModel(CAM), CameraModel(CAM), 0.3)
    nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(C), e)
    assert abs(np.mean(nees) - 6.0) < NEES_SIGMAS * np.sqrt(12.0 / n), np.mean(nees)


def test_shapes_options_and_the_batched_cases():
    rigs = RIGS["paper"]
    rng = np.random.default_rng(5)
    _, uv_a, uv_b = visible_problems(rng, 3, *rigs, **VIEW)
    r = solve_one(uv_a[0], uv_b[0], *rigs)
    assert r.R_ab.shape == (3, 3) and r.t_ab.shape == (3,) and r.covariance.shape == (6, 6)
    assert r.rays_a.shape == (2, 3) and r.sigma_px.shape == (2, 2) and r.quat_xyzw.shape == (4,)
    assert r.ok and r.n_hypotheses == 1 and r.sigma_position > 0 and r.sigma_rotation > 0
    # (1, 2, 2) inputs and array sigmas are the same call
    for s in (0.3, np.float64(0.3), np.full((2, 2), 0.3), np.full((1, 2, 2), 0.3), [[0.3, 0.3], [0.3, 0.3]]):
        r2 = solve_one(uv_a[:1], uv_b[:1], *rigs, s)
        np.testing.assert_array_equal(r2.t_ab, r.t_ab)
    # refine=False and the paper's closed forms are the batched path's, row 0
    for kw in (dict(refine=False), dict(method="paper"), dict(method="paper_eq26")):
        ref = solve(uv_a[:1], uv_b[:1], *rigs, **kw).row(0)
        got = solve_one(uv_a[0], uv_b[0], *rigs, **kw)
        assert got.status == ref.status
        np.testing.assert_allclose(got.t_ab, ref.t_ab, rtol=1e-12)
    with pytest.raises(ValueError, match="one pose"):
        solve_one(uv_a, uv_b, *rigs)
    with pytest.raises(ValueError, match="sigma_px"):
        solve_one(uv_a[0], uv_b[0], *rigs, sigma_px=-1.0)
    with pytest.raises(ValueError, match="sigma_px"):
        solve_one(uv_a[0], uv_b[0], *rigs, sigma_px=np.ones(3))
    cf3 = closed_form(rigs[0].camera.rays_from_pixels(uv_a), rigs[1].camera.rays_from_pixels(uv_b), *rigs)
    with pytest.raises(ValueError, match="closed_form_init"):
        solve_one(uv_a[0], uv_b[0], *rigs, closed_form_init=cf3)
    with pytest.raises(ValueError, match="one pose"):
        closed_form_one(cf3.hypotheses.t_ab, cf3.hypotheses.t_ab, *rigs)
    # row() of a batch is the same type, with negative indices
    batch = solve(uv_a, uv_b, *rigs)
    assert batch.row(-1).status == batch.status[2] and np.array_equal(batch.row(-1).t_ab, batch.t_ab[2])
    with pytest.raises(IndexError):
        batch.row(3)


def test_unrolled_kernels_are_the_loops_to_the_last_bit():
    """The 6 x 6 Cholesky kernels written out without loops (generated from the loops' structure)."""
    from markercl.solver import _vec as V

    rng = np.random.default_rng(9)
    for t in range(300):
        M = rng.normal(size=(6, 6)) * 10.0 ** rng.uniform(-3, 3, size=6)
        A = M @ M.T
        if t % 5 == 0:
            A[t % 6, t % 6] = -1.0  # not positive definite: NaN rows, as the batch gives
        a, b = A.tolist(), rng.normal(size=6).tolist()
        L = V.cholesky_list(a)
        for x, y in (
            (V.cholesky_6(a), L),
            ([V.cholesky_solve_6(L, b)], [V.cholesky_solve_list(L, b)]),
            (V.cholesky_inverse_6(L), V.cholesky_inverse_list(L)),
        ):
            np.testing.assert_array_equal(np.array(x), np.array(y))
