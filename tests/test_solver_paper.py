"""The paper's method: frames (ours vs the paper's), and the reading of the garbled eq. 26."""

import itertools

import numpy as np
import pytest

from markercl.geometry import normalize, rotation_distance
from markercl.solver import SOLVERS, RigGeometry, closed_form
from markercl.solver import _vec as V
from markercl.solver.paper import EQ26_READING, paper_core
from markercl.solver.problems import observe, random_poses, random_problems

P_FLIP = np.diag([-1.0, -1.0, 1.0])  # X_ours = P X_paper (docs/conventions.md)


def to_paper(x):
    return x @ P_FLIP  # row vectors: (P x)^T = x^T P


@pytest.mark.parametrize("method", list(SOLVERS))
def test_solving_in_the_papers_frame_gives_the_same_pose(method):
    """Convert rays and LEDs to the paper's frame, solve there, convert back: same pose."""
    rng = np.random.default_rng(21)
    P = random_problems(rng, 300, max_offset=0.3, foot_range=(0.2, 0.8))
    ours = closed_form(P.rays_a, P.rays_b, P.rig_a, P.rig_b, method)
    ga_p = RigGeometry.from_markers(to_paper(P.rig_a.L_m), to_paper(P.rig_a.R_m))
    gb_p = RigGeometry.from_markers(to_paper(P.rig_b.L_m), to_paper(P.rig_b.R_m))
    paper = closed_form(to_paper(P.rays_a), to_paper(P.rays_b), ga_p, gb_p, method)
    np.testing.assert_allclose(P_FLIP @ paper.R_ab @ P_FLIP, ours.R_ab, atol=1e-12)
    np.testing.assert_allclose(to_paper(paper.t_ab), ours.t_ab, atol=1e-12)
    # and the paper's rig convention: L = [d_L, 0, 0], R = [-d_R, 0, 0] in its frame
    g = RigGeometry.from_markers(to_paper(np.array([-0.3, 0, 0])), to_paper(np.array([0.5, 0, 0])))
    np.testing.assert_allclose(g.L_m[0], [0.3, 0, 0])
    np.testing.assert_allclose(g.R_m[0], [-0.5, 0, 0])


def test_plane_normal_points_up_as_the_paper_says():
    """Eq. 9: n_A = C_A R_A x P_B has positive y in the paper's frame (y up), i.e. -y (up) in ours."""
    rng = np.random.default_rng(22)
    g = RigGeometry.from_markers([-0.4155, 0, 0], [0.4155, 0, 0])
    R, t = random_poses(rng, 200, (3.5, 6.5))
    n_A = np.cross(g.R_m, t)  # C_A R_A = R_A (camera at the origin)
    assert np.all(n_A[:, 1] < 0)  # ours: y down, so "up" is -y
    assert np.all(to_paper(n_A)[:, 1] > 0)  # the paper's frame: y up


def section6(rng, n, side=+1.0, which="AB", l=11.0, cone=np.radians(45)):
    """Section 6: offsets of 35% of d along +-n_A (eq. 9) at distance l."""
    dA, dB = 0.831, 0.757
    R, t = random_poses(rng, n, (l, l), cone_a=cone, cone_b=np.radians(10), roll=0.2)
    u = np.array([1.0, 0, 0])
    n_A = normalize(np.cross(u, t)) * side
    S_A = 0.35 * dA * n_A if "A" in which else np.zeros((n, 3))
    nb = np.einsum("nji,nj->ni", R, n_A)
    nb = normalize(nb - np.outer(nb @ u, u))
    S_B = 0.35 * dB * nb if "B" in which else np.zeros((n, 3))
    ga = RigGeometry.from_markers(-S_A - dA / 2 * u, -S_A + dA / 2 * u)
    gb = RigGeometry.from_markers(-S_B - dB / 2 * u, -S_B + dB / 2 * u)
    ra, rb = observe(R, t, ga, gb)
    return R, t, ra, rb, ga, gb


def _errors(R, t, ra, rb, ga, gb, correction, reading=EQ26_READING):
    cores = paper_core(
        V.soa(ra[:, 0]),
        V.soa(ra[:, 1]),
        V.soa(rb[:, 0]),
        V.soa(rb[:, 1]),
        ga,
        gb,
        correction=correction,
        reading=reading,
    )
    Rr, tt = V.mat_aos(cores[0]["R"]), V.aos(cores[0]["t"])
    return np.mean(np.linalg.norm(tt - t, axis=1)), np.mean(rotation_distance(Rr, R))


def test_eq26_reading_corrects_offsets_along_n_A():
    """The reading R_eps^B T_eps T R_eps^A R2 R1 with these signs is the one that corrects;
    the other signs of the rotations are worse (one offset at a time, and both), and the
    sign of eps_l is fixed by offsets towards the other camera."""
    rng = np.random.default_rng(23)
    for which in ("A", "B", "AB"):
        prob = section6(rng, 1500, which=which)
        pos0, rot0 = _errors(*prob, correction=False)
        pos1, rot1 = _errors(*prob, correction=True)
        assert rot1 < rot0 / 5, which
        if which != "A":  # an offset along n_A of A's camera hardly changes the distance
            assert pos1 < pos0 / 5, which
        # the rotation signs; eps_l (first) hardly matters for offsets perpendicular to T
        for reading in itertools.product((1,), (1, -1), (1, -1)):
            if reading == EQ26_READING:
                continue
            p, r = _errors(*prob, correction=True, reading=reading)
            assert p >= pos1 - 1e-3 and r >= rot1 - 1e-5, (which, reading, p, r)
    # the sign of eps_l shows with an offset towards the other camera (eqs. 19-21)
    R, t, _, _, _, _ = section6(rng, 1500)
    u = np.array([1.0, 0, 0])
    S_A = 0.35 * 0.831 * normalize(t)
    ga = RigGeometry.from_markers(-S_A - 0.4155 * u, -S_A + 0.4155 * u)
    gb = RigGeometry.from_markers([-0.3785, 0, 0], [0.3785, 0, 0])
    ra, rb = observe(R, t, ga, gb)
    pos0, _ = _errors(R, t, ra, rb, ga, gb, correction=False)
    pos1, _ = _errors(R, t, ra, rb, ga, gb, correction=True)
    pos_wrong, _ = _errors(R, t, ra, rb, ga, gb, correction=True, reading=(-1, 1, 1))
    assert pos1 < pos0 / 3 < pos_wrong


def test_eq26_angles_are_unsigned_so_the_other_side_gets_worse():
    """Offsets along -n_A: the printed eq. 26 (sin of acos >= 0) corrects the wrong way."""
    rng = np.random.default_rng(24)
    prob = section6(rng, 1500, side=-1.0, which="B")
    pos0, _ = _errors(*prob, correction=False)
    pos1, _ = _errors(*prob, correction=True)
    assert pos1 > 1.5 * pos0
    # the exact method does not care
    R, t, ra, rb, ga, gb = prob
    ex = closed_form(ra, rb, ga, gb, "exact")
    assert np.max(np.linalg.norm(ex.t_ab - t, axis=1)) < 1e-10
