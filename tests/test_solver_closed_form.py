"""Closed-form mutual-bearing solvers, tested generically (PoseLib style) over the registry.

Random seeded noise-free problems: the ground truth is among the returned
candidates (exact solvers: to near machine precision, for any rig), every
candidate satisfies the equations that define it, degenerate inputs get a
status and never an "ok" NaN.
"""

import zlib

import numpy as np
import pytest

from markercl.geometry import rotation_about_axis, rotation_distance
from markercl.solver import FINITE_POSE, SOLVERS, STATUSES, RigGeometry, closed_form, consistency_score
from markercl.solver import _vec as V
from markercl.solver.closedform import distance_roots
from markercl.solver.paper import eq8, general_triangle
from markercl.solver.problems import observe, random_poses, random_problems
from tests.tolerances import CLOSED_FORM_EXACT, CONSTRAINT_EXACT

PAPER_A = RigGeometry.from_markers([-0.4155, 0, 0], [0.4155, 0, 0])
PAPER_B = RigGeometry.from_markers([-0.3785, 0, 0], [0.3785, 0, 0])

# rig families: (name, random_problems keyword arguments)
FAMILIES = [
    ("paper_rigs", dict()),
    ("asymmetric", dict(foot_range=(0.15, 0.85))),
    ("offsets35", dict(max_offset=0.35)),
    ("offsets_asym_tilted", dict(max_offset=0.35, foot_range=(0.15, 0.85), axis_tilt=0.6)),
    ("beyond_an_led", dict(foot_range=(-0.4, 1.4), max_offset=0.2)),
    ("far", dict(distance=(6.5, 30.0), max_offset=0.35, foot_range=(0.15, 0.85))),
    ("close", dict(distance=(1.5, 3.5), max_offset=0.35, foot_range=(0.15, 0.85))),
]


def pose_errors(hyp, R_true, t_true):
    """(N, H) position and rotation errors of every candidate (inf where invalid)."""
    et = np.linalg.norm(hyp.t_ab - t_true[:, None], axis=-1)
    er = rotation_distance(hyp.R_ab, R_true[:, None])
    return np.where(hyp.valid, et, np.inf), np.where(hyp.valid, er, np.inf)


def check_result_invariants(res, n):
    """Shapes, statuses, and NaN exactly where there is no pose."""
    assert res.R_ab.shape == (n, 3, 3) and res.t_ab.shape == (n, 3)
    assert res.status.shape == (n,) and res.detail.shape == (n,)
    assert set(res.status) <= set(STATUSES)
    finite = np.isin(res.status, list(FINITE_POSE))
    assert np.all(np.isfinite(res.t_ab[finite])) and np.all(np.isfinite(res.R_ab[finite]))
    assert np.all(np.isnan(res.t_ab[~finite])) and np.all(np.isnan(res.R_ab[~finite]))
    h = res.hypotheses
    assert h.R_ab.shape[:2] == h.valid.shape == h.score.shape
    assert np.all(np.isfinite(h.t_ab[h.valid])) and np.all(np.isnan(h.t_ab[~h.valid]))
    # best first
    assert np.all(h.score[:, :-1] <= h.score[:, 1:])
    assert np.all(h.valid[finite, 0])


@pytest.mark.parametrize("family,kw", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_exact_solvers_recover_the_truth(family, kw):
    # a seed from the family's name that is the same in every process (hash() of a str is not)
    rng = np.random.default_rng(zlib.crc32(family.encode()))
    P = random_problems(rng, 1500, **kw)
    for name, info in SOLVERS.items():
        if not info.exact:
            continue
        res = info.solve(P.rays_a, P.rays_b, P.rig_a, P.rig_b)
        check_result_invariants(res, P.n)
        assert np.all(res.status == "ok"), (name, np.unique(res.status))
        et, er = pose_errors(res.hypotheses, P.R_ab, P.t_ab)
        # the truth is among the candidates ...
        found = np.min(np.maximum(et / CLOSED_FORM_EXACT, er / CLOSED_FORM_EXACT), axis=1)
        assert np.all(found < 1), (name, family, np.max(np.min(et, axis=1)), np.max(np.min(er, axis=1)))
        # ... and it is the best-scored one
        assert np.all(et[:, 0] < CLOSED_FORM_EXACT) and np.all(er[:, 0] < CLOSED_FORM_EXACT)
        assert np.all(res.score < 1e-12)


def test_inexact_solvers_are_close_on_the_rigs_they_assume():
    """The paper's method (camera midway on the rod) is off only by its camera-point approximation."""
    rng = np.random.default_rng(11)
    R, t = random_poses(rng, 2000, (9.5, 10.5), cone_b=np.radians(10), roll=0.3)
    ra, rb = observe(R, t, PAPER_A, PAPER_B)
    for name, info in SOLVERS.items():
        res = info.solve(ra, rb, PAPER_A, PAPER_B)
        check_result_invariants(res, len(t))
        assert np.all(res.status == "ok")
        et, er = pose_errors(res.hypotheses, R, t)
        # Section 3 quotes 0.57 cm and 0.05 deg of extra mean error at about 10 m
        assert np.mean(et[:, 0]) < 0.01 and np.degrees(np.mean(er[:, 0])) < 0.1, name
        if info.exact:
            assert np.max(et[:, 0]) < CLOSED_FORM_EXACT
        else:
            assert np.mean(et[:, 0]) > 1e-4, "the linear interpolation of eqs. 1-2 has a visible cost"


@pytest.mark.parametrize("method", list(SOLVERS))
def test_every_candidate_satisfies_its_equations(method):
    """Each method's defining equations hold for every candidate it returns.

    exact: B's two rays are reproduced, C_B lies on the camera-point ray that
    the candidate's own depths give (eq. 1 without approximation), and A's
    rod subtends alpha at C_B. paper: C1 (C_B along the linearly interpolated
    camera point, eq. 1, at the eq.-8 distance), C2 (R n_B = n_A, eqs. 9-10)
    and C3 (R c_B = -c_A with the interpolated camera point of eq. 2).
    """
    rng = np.random.default_rng(5)
    exact = SOLVERS[method].exact
    P = random_problems(rng, 800, max_offset=0.35 if exact else 0.0, foot_range=(-0.3, 1.3))
    res = closed_form(P.rays_a, P.rays_b, P.rig_a, P.rig_b, method)
    h = res.hypotheses
    assert np.any(h.count == 2), "this family has rows with two candidates"
    ga, gb = P.rig_a, P.rig_b
    b1, b2 = V.soa(P.rays_b[:, 0]), V.soa(P.rays_b[:, 1])
    a1, a2 = V.soa(P.rays_a[:, 0]), V.soa(P.rays_a[:, 1])
    alpha = V.vec_angle(b1, b2)
    n_checked = 0
    for k in range(h.valid.shape[1]):
        v = h.valid[:, k]
        n_checked += v.sum()
        R = V.mat_soa(np.where(v[:, None, None], h.R_ab[:, k], np.eye(3)))
        t = V.soa(np.where(v[:, None], h.t_ab[:, k], 1.0))
        c = V.unit(t)
        if exact:
            for X, b in ((ga.L, b1), (ga.R, b2)):
                assert np.all(V.chord_angle(V.unit(V.matTvec(R, X - t)), b)[v] < CONSTRAINT_EXACT)
            lam1 = V.dot(a1, V.matvec(R, gb.L) + t)
            lam2 = V.dot(a2, V.matvec(R, gb.R) + t)
            cp = V.unit((gb.d_R * lam1 * a1 + gb.d_L * lam2 * a2) / gb.d + V.matvec(R, gb.S))
            assert np.all(V.chord_angle(c, cp)[v] < CONSTRAINT_EXACT)
            assert np.all(np.abs(V.vec_angle(ga.L - t, ga.R - t) - alpha)[v] < CONSTRAINT_EXACT)
        elif method == "paper":
            c_a = V.unit(a2 / a2[2] + gb.d_R / gb.d * (a1 / a1[2] - a2 / a2[2]))
            c_b = V.unit(b2 / b2[2] + ga.d_R / ga.d * (b1 / b1[2] - b2 / b2[2]))
            assert np.all(V.chord_angle(c, c_a)[v] < CONSTRAINT_EXACT)  # C1: direction
            l = general_triangle(alpha, np.arcsin(V.dot(c_a, ga.u)), ga.d_L, ga.d_R)[k]
            assert np.all(np.abs(V.norm(t) - l)[v] < CONSTRAINT_EXACT * l[v])  # C1: distance
            n_A = V.unit(V.cross(ga.u, c_a))
            n_B = V.unit(V.cross(b1, b2))
            assert np.all(V.chord_angle(V.matvec(R, n_B), n_A)[v] < CONSTRAINT_EXACT)  # C2
            assert np.all(V.chord_angle(V.matvec(R, c_b), -c_a)[v] < CONSTRAINT_EXACT)  # C3
        else:  # paper_eq26 on collinear rigs: the correction is the identity
            ref = closed_form(P.rays_a, P.rays_b, P.rig_a, P.rig_b, "paper").hypotheses
            np.testing.assert_allclose(h.t_ab[v, k], ref.t_ab[v, k], rtol=0, atol=1e-15)
    assert n_checked > 800


def test_general_triangle_is_eq8_for_a_camera_midway_and_solves_the_triangle():
    rng = np.random.default_rng(2)
    alpha = rng.uniform(0.02, 2.5, 1000)
    beta = rng.uniform(-1.4, 1.4, 1000)
    d = rng.uniform(0.2, 1.5, 1000)
    big, small = general_triangle(alpha, beta, d / 2, d / 2)
    np.testing.assert_allclose(big, eq8(alpha, beta, d), rtol=1e-12)
    assert np.all(small < 0)
    # general d_L != d_R: put C_B at the root and measure alpha again
    dL = rng.uniform(-0.3, 1.2, 1000) * d
    dR = d - dL
    big, small = general_triangle(alpha, beta, dL, dR)
    for l in (big, small):
        ok = l > 0
        C = np.stack([l * np.sin(beta), l * np.cos(beta)])  # x along the rod (towards R), y off it
        L = np.stack([-dL, 0 * dL])
        Rr = np.stack([dR, 0 * dR])
        u, w = L - C, Rr - C
        got = np.arctan2(np.abs(u[0] * w[1] - u[1] * w[0]), np.sum(u * w, axis=0))
        np.testing.assert_allclose(got[ok], alpha[ok], rtol=1e-9, atol=1e-12)
    assert np.any(small > 0), "a camera beyond an LED admits a second root"


def test_distance_equation_matches_general_triangle():
    """The exact method's circle equation and the paper-style triangle are the same equation."""
    rng = np.random.default_rng(8)
    g = RigGeometry.from_markers([-0.2, 0, 0], [0.6, 0, 0])
    c = V.soa(np.stack([np.sin(b := rng.uniform(-1.3, 1.3, 500)), np.zeros(500), np.cos(b)], axis=1))
    alpha = rng.uniform(0.05, 2.0, 500)
    got, _ = distance_roots(c, 1 / np.tan(alpha), g)
    want, _ = general_triangle(alpha, b, g.d_L, g.d_R)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_batch_equals_loop_and_single_pair_shapes():
    rng = np.random.default_rng(4)
    P = random_problems(rng, 40, max_offset=0.3, foot_range=(0.2, 0.8))
    batch = closed_form(P.rays_a, P.rays_b, P.rig_a, P.rig_b)
    for i in range(P.n):
        gi_a = RigGeometry.from_markers(P.rig_a.L_m[i], P.rig_a.R_m[i])
        gi_b = RigGeometry.from_markers(P.rig_b.L_m[i], P.rig_b.R_m[i])
        one = closed_form(P.rays_a[i], P.rays_b[i], gi_a, gi_b)  # (2, 3) inputs: N = 1
        assert one.R_ab.shape == (1, 3, 3) and one.status.shape == (1,)
        np.testing.assert_allclose(one.t_ab[0], batch.t_ab[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(one.R_ab[0], batch.R_ab[i], rtol=0, atol=1e-15)


def test_degenerate_inputs_get_a_status_never_an_ok_nan():
    rng = np.random.default_rng(9)
    R, t = random_poses(rng, 8, (3.5, 6.5))
    ra, rb = observe(R, t, PAPER_A, PAPER_B)
    cases = {}
    x = ra.copy()
    x[0, 1] = x[0, 0]
    cases["coincident LED images in A"] = (x, rb, "degenerate")
    y = rb.copy()
    y[0, 1] = y[0, 0] + 1e-5
    cases["LED images 1e-5 rad apart in B"] = (ra, y, "degenerate")
    x = ra.copy()
    x[0, 0] = np.nan
    cases["NaN ray"] = (x, rb, "invalid_input")
    x = ra.copy()
    x[0, 0] = 0.0
    cases["zero ray"] = (x, rb, "invalid_input")
    far = observe(R[:1], t[:1] / np.linalg.norm(t[:1]) * 2000.0, PAPER_A, PAPER_B)
    cases["rigs 2 km apart (rays nearly parallel)"] = (*far, "degenerate")
    # sharp beta: B at 87 degrees off the normal of A's rod, facing A; the rod is turned 50 deg
    # about y so that B is still in front of A's camera (the paper's method needs that)
    rod = np.array([np.cos(np.radians(50)), 0.0, np.sin(np.radians(50))])
    g_tilt = RigGeometry.from_markers(-0.4155 * rod, 0.4155 * rod)
    normal = np.array([-rod[2], 0.0, rod[0]])
    tt = 5.0 * (np.cos(np.radians(87)) * normal + np.sin(np.radians(87)) * rod)[None]
    z = -tt[0] / 5.0
    xx = np.cross([0.0, 1.0, 0.0], z)
    xx /= np.linalg.norm(xx)
    Rs = np.stack([xx, np.cross(z, xx), z], axis=1)[None]
    sharp = observe(Rs, tt, g_tilt, PAPER_B)
    assert np.all(sharp[0][..., 2] > 0)
    for method in SOLVERS:
        for what, (a, b, want) in cases.items():
            res = closed_form(a[:1], b[:1], PAPER_A, PAPER_B, method)
            check_result_invariants(res, 1)
            assert res.status[0] == want, (method, what, res.status[0], res.detail[0])
            assert res.detail[0] != ""
        res = closed_form(*sharp, g_tilt, PAPER_B, method)
        assert res.status[0] == "ill_conditioned", (method, res.detail[0])
        assert np.all(np.isfinite(res.t_ab))
    # the sharp-beta pose is still right for the exact method
    res = closed_form(*sharp, g_tilt, PAPER_B)
    assert np.linalg.norm(res.t_ab[0] - tt[0]) < CLOSED_FORM_EXACT


def test_inconsistent_random_rays_never_give_nan_with_ok():
    rng = np.random.default_rng(10)
    ra = rng.normal(size=(3000, 2, 3))
    ra[..., 2] = np.abs(ra[..., 2]) + 2
    rb = rng.normal(size=(3000, 2, 3))
    rb[..., 2] = np.abs(rb[..., 2]) + 2
    for method in SOLVERS:
        res = closed_form(ra, rb, PAPER_A, PAPER_B, method)
        check_result_invariants(res, 3000)
    res = closed_form(ra, rb, PAPER_A, PAPER_B)
    assert {"behind_camera", "no_solution"} & set(res.status), "random rays include impossible geometry"
    assert np.median(res.score[res.ok]) > 1e-2, "and fit badly where a candidate exists"


def test_consistency_score_separates_label_swaps():
    """One image's labels swapped: far off; both swapped: B turned ~180 deg about the line of sight."""
    rng = np.random.default_rng(12)
    R, t = random_poses(rng, 500, (3.5, 6.5), roll=0.5)
    ra, rb = observe(R, t, PAPER_A, PAPER_B)
    right = consistency_score(ra, rb, PAPER_A, PAPER_B)
    one_a = consistency_score(ra[:, ::-1], rb, PAPER_A, PAPER_B)
    one_b = consistency_score(ra, rb[:, ::-1], PAPER_A, PAPER_B)
    assert np.all(right < 1e-12)
    # 0.3 px at f = 1300 px is 2.3e-4 rad: a swap in one image is hundreds of sigmas away
    assert np.all(one_a > 0.03) and np.all(one_b > 0.03)
    both = closed_form(ra[:, ::-1], rb[:, ::-1], PAPER_A, PAPER_B)
    assert np.all(both.status == "ok")
    flipped = rotation_about_axis(t, np.pi) @ R
    assert np.degrees(np.max(rotation_distance(both.R_ab, flipped))) < 3.0
    assert np.max(np.linalg.norm(both.t_ab - t, axis=1)) < 0.1
    # for these symmetric rigs the swapped pose fits almost as well as the truth would with noise
    assert np.median(both.score) < 2.3e-4


def test_methods_and_shapes_are_checked():
    with pytest.raises(ValueError, match="method"):
        closed_form(np.ones((1, 2, 3)), np.ones((1, 2, 3)), PAPER_A, PAPER_B, "nope")
    with pytest.raises(ValueError, match=r"\(N, 2, 3\)"):
        closed_form(np.ones((4, 3)), np.ones((1, 2, 3)), PAPER_A, PAPER_B)
    with pytest.raises(ValueError, match="rows"):
        closed_form(np.ones((2, 2, 3)), np.ones((3, 2, 3)), PAPER_A, PAPER_B)


def test_dot_product_iteration_has_the_same_fixed_point_as_the_vector_one():
    """Collinear rigs take the scalar form of the camera-point iteration; with noise it must
    converge to the same candidate as the 3-vector form (it is the same map, re-expressed)."""
    from markercl.solver.closedform import exact_core

    rng = np.random.default_rng(13)
    P = random_problems(rng, 2000, foot_range=(-0.3, 1.3))
    ra = P.rays_a + rng.normal(scale=3e-4, size=P.rays_a.shape)
    rb = P.rays_b + rng.normal(scale=3e-4, size=P.rays_b.shape)
    ra /= np.linalg.norm(ra, axis=-1, keepdims=True)
    rb /= np.linalg.norm(rb, axis=-1, keepdims=True)
    args = (V.soa(ra[:, 0]), V.soa(ra[:, 1]), V.soa(rb[:, 0]), V.soa(rb[:, 1]), P.rig_a, P.rig_b)
    with np.errstate(invalid="ignore", divide="ignore"):
        fast = exact_core(*args)
        slow = exact_core(*args, vector=True)
    for f, s in zip(fast, slow):
        np.testing.assert_array_equal(f["ok"], s["ok"])
        ok = f["ok"]
        assert ok.sum() > 100
        np.testing.assert_allclose(f["t"][:, ok], s["t"][:, ok], rtol=0, atol=1e-12)
        np.testing.assert_allclose(f["R"][..., ok], s["R"][..., ok], rtol=0, atol=1e-12)
