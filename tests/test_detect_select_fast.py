"""The two-blobs-per-image fast path of choose_leds against the general path, its reference.

``choose_leds`` takes ``select._choose_two_two`` when each image holds exactly two blobs; that path
must give what ``select._choose_general`` gives on the same blobs: the same status, detail, labels,
chosen blobs and margins, poses and scores to rounding (the fast path's rays come from
``rays_from_few_pixels`` and its closed form from the scalar kernel). Seeded cases cover the
ordinary choice (noise-free and noisy, any blob order, saturated and wide blobs, offset cameras,
distortion), the labelling rules (upright, ambiguous near 90 degrees of roll, colour, temporal) and
the rejections (LEDs a pixel apart, unlike fluxes, a separation no distance allows, a pose at an
implausible distance, pixels that fit no pose, a pixel outside the invertible image).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import markercl.detect.select as select
from markercl.detect import DetectorConfig, choose_leds
from markercl.detect.results import Blobs
from markercl.rig import Rig
from markercl.solver.problems import c905_like_camera, visible_problems

CAM = c905_like_camera()
PINHOLE = c905_like_camera(distortion=False)
RIGS = {
    "paper": (Rig("A", CAM, L=[-0.4155, 0, 0], R=[0.4155, 0, 0]), Rig("B", CAM, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])),
    "offsets": (
        Rig("A", CAM, L=[-0.25, -0.2, 0.12], R=[0.58, -0.25, 0.05]),
        Rig("B", PINHOLE, L=[-0.5, 0.26, -0.05], R=[0.25, 0.2, 0.02]),
    ),
}
POSE_REL = 1e-9  # the chosen closed-form pose, relative to the range (rounding of two paths)


def _blobs(
    rng, uv, *, sat=(False, False), wide=(False, False), flux=(1.0, 1.0), color=None, size=(1600, 1200), spread=None
):
    """Two blobs at ``uv`` (2, 2), with plausible shapes (major spread ``spread`` px if given), in a random
    order."""
    perm = rng.permutation(2)
    uv = np.asarray(uv, dtype=np.float64)[perm]
    sig = rng.uniform(0.02, 0.4, size=2)
    cov = np.zeros((2, 2, 2))
    cov[:, 0, 0], cov[:, 1, 1] = sig**2, (sig * rng.uniform(0.8, 1.2, size=2)) ** 2
    cov[:, 0, 1] = cov[:, 1, 0] = 0.1 * sig**2
    major = rng.uniform(0.9, 1.3, size=2) + 4.0 * np.asarray(wide, dtype=float)[perm]
    if spread is not None:
        major = np.full(2, float(spread))
    sigma_px = np.stack([major, major / rng.uniform(1.0, 1.4, size=2)], axis=1)
    return Blobs(
        uv=uv,
        cov=cov,
        flux=1000.0 * np.asarray(flux, dtype=float)[perm] * rng.uniform(0.8, 1.25, size=2),
        peak=np.full(2, 200.0),
        area=np.full(2, 12),
        saturated=np.asarray(sat, dtype=bool)[perm],
        at_edge=np.zeros(2, dtype=bool),
        sigma_px=sigma_px,
        angle=rng.uniform(0, np.pi, size=2),
        background=np.full(2, 2.0),
        bbox=np.zeros((2, 4), dtype=np.int64),
        color_bgr=None if color is None else np.asarray(color, dtype=float)[perm],
        stats=None,
        image_size=size,
    )


def _compare(fast, ref, where):
    assert fast.status == ref.status, f"{where}: {fast.status} vs {ref.status}: {ref.detail}"
    assert fast.detail == ref.detail, where
    assert fast.labels_by == ref.labels_by, where
    assert fast.n_candidates == ref.n_candidates and fast.n_hypotheses == ref.n_hypotheses, where
    for f in ("uv_a", "uv_b", "sigma_a", "sigma_b", "cov_a", "cov_b", "index_a", "index_b"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(ref, f), err_msg=f"{where}: {f}")
    assert (fast.margin == ref.margin or (math.isnan(fast.margin) and math.isnan(ref.margin))) or (
        fast.n_candidates != (2, 2) and math.isclose(fast.margin, ref.margin, rel_tol=1e-7, abs_tol=1e-9)
    ), where  # exact for two blobs per image (inf), to rounding for more (row-by-row closed forms)
    for f in ("label_margin", "chi2", "residual_px"):
        np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=1e-7, atol=1e-9, err_msg=f"{where}: {f}")
    if ref.closed_form is None:
        assert fast.closed_form is None, where
        return
    rng_m = np.linalg.norm(ref.t_ab)
    assert np.max(np.abs(fast.t_ab - ref.t_ab)) <= POSE_REL * rng_m, where
    assert np.max(np.abs(fast.R_ab - ref.R_ab)) <= POSE_REL, where
    np.testing.assert_allclose(fast.rays_a, ref.rays_a, rtol=0, atol=1e-14, err_msg=where)
    np.testing.assert_allclose(fast.rays_b, ref.rays_b, rtol=0, atol=1e-14, err_msg=where)
    cf, cr = fast.closed_form, ref.closed_form
    assert cf.n == 1 and cf.method == cr.method == "exact", where
    assert cf.status[0] == cr.status[0] and cf.detail[0] == cr.detail[0], where
    np.testing.assert_allclose(cf.t_ab, cr.t_ab, rtol=0, atol=POSE_REL * rng_m, err_msg=where)
    np.testing.assert_array_equal(cf.hypotheses.valid, cr.hypotheses.valid, err_msg=where)


def _reference(monkeypatch):
    """``select._choose_general`` with the batched closed form and ``rays_from_pixels`` throughout (the
    reference: the general path solves small batches row by row with the one-pose kernel)."""
    general = select._choose_general

    def ref(*args, **kw):
        with monkeypatch.context() as m:
            m.setattr(select, "SCALAR_ROWS_MAX", 0)
            m.setattr(select, "FEW_PIXELS_MAX", 0)
            return general(*args, **kw)

    return ref


@pytest.fixture
def counted(monkeypatch):
    """Counts the calls that reach the general path through choose_leds; the reference general path."""
    calls = []
    general = select._choose_general
    ref = _reference(monkeypatch)

    def spy(*args, **kw):
        calls.append(1)
        return general(*args, **kw)

    monkeypatch.setattr(select, "_choose_general", spy)
    return calls, ref


def _both(ba, bb, rigs, config, prior, counted, where):
    calls, general = counted
    n0 = len(calls)
    fast = choose_leds(ba, bb, *rigs, config, prior=prior)
    took_fast = len(calls) == n0
    ref = general(ba, bb, *rigs, config, prior)
    _compare(fast, ref, where)
    return fast, ref, took_fast


@pytest.mark.parametrize("family", sorted(RIGS))
def test_fast_path_is_the_general_path_on_seeded_pairs(family, counted):
    rigs = RIGS[family]
    rng = np.random.default_rng(16)
    n = 40
    _, uv_a, uv_b = visible_problems(rng, n, *rigs, distance=(2.0, 20.0), cone_a=0.35, cone_b=0.35, roll=np.radians(50))
    cfg = DetectorConfig()
    statuses, fast_taken = [], 0
    for i in range(n):
        noise = 0.0 if i % 4 == 0 else 0.3
        a = uv_a[i] + rng.normal(scale=noise, size=(2, 2))
        b = uv_b[i] + rng.normal(scale=noise, size=(2, 2))
        kw = dict(sat=(i % 5 == 1, i % 5 == 1), wide=(i % 7 == 2, False))
        ba, bb = _blobs(rng, a, **kw), _blobs(rng, b)
        fast, ref, took = _both(ba, bb, rigs, cfg, None, counted, f"{family}, pair {i}")
        statuses.append(ref.status)
        fast_taken += took
        if ref.ok:
            assert took, f"{family}, pair {i}: an ordinary choice fell back to the general path"
            assert fast.closed_form is not None
    assert statuses.count("ok") >= 0.8 * n  # the ordinary case is what is compared
    assert fast_taken >= 0.8 * n


def test_labelling_rules_ambiguous_colour_and_temporal(counted):
    rigs = RIGS["paper"]
    rng = np.random.default_rng(161)
    # relative roll near 90 degrees: the upright rule cannot decide (ambiguous, with a best guess)
    _, ua, ub = visible_problems(rng, 12, *rigs, distance=(3.0, 8.0), cone_a=0.3, cone_b=0.3, roll=np.pi)
    got = set()
    colors_ab = np.array([[[0.2, 0.3, 1.0], [1.0, 0.4, 0.2]], [[0.2, 1.0, 0.3], [1.0, 0.2, 0.9]]])  # [rig, L/R, bgr]
    color_cfg = DetectorConfig(identify=("color", "upright"), led_colors=colors_ab.tolist())
    temporal_cfg = DetectorConfig(identify=("temporal", "upright"))
    for i in range(12):
        ba, bb = _blobs(rng, ua[i]), _blobs(rng, ub[i])
        fast, ref, took = _both(ba, bb, rigs, DetectorConfig(), None, counted, f"upright {i}")
        got.add(ref.status)
        # colour: A's image shows B's LEDs (colors_ab[1]); blobs keep their colour through the shuffle
        rs = np.random.default_rng(i)
        cba = _blobs(rs, ua[i], color=colors_ab[1])
        rs = np.random.default_rng(i)
        cbb = _blobs(rs, ub[i], color=colors_ab[0])
        fast, ref, took = _both(cba, cbb, rigs, color_cfg, None, counted, f"color {i}")
        assert ref.ok and ref.labels_by == "color" and took, (i, ref.detail)
        # temporal: the previous frame's labelled LEDs a pixel away
        prior = select._choose_general(_blobs(rng, ua[i] + 0.8), _blobs(rng, ub[i] - 0.8), *rigs, temporal_cfg, None)
        if prior.has_guess:
            prior = select.LedSelection(status="ok", uv_a=prior.uv_a, uv_b=prior.uv_b)
        fast, ref, took = _both(ba, bb, rigs, temporal_cfg, prior, counted, f"temporal {i}")
        got.add(ref.labels_by)
    assert "ambiguous" in got or "none" in got
    assert "temporal" in got


def test_rejections_are_the_general_path_s(counted):
    rigs = RIGS["offsets"]
    rng = np.random.default_rng(162)
    P, ua, ub = visible_problems(rng, 10, *rigs, distance=(3.0, 10.0), cone_a=0.3, cone_b=0.3, roll=np.radians(30))
    cfg = DetectorConfig()
    seen = {}
    for i in range(10):
        a, b = ua[i].copy(), ub[i].copy()
        rng_m = float(np.linalg.norm(P.t_ab[i]))
        # the LEDs as far apart as the range allows, the pose beyond it (and its 10 % slack)
        near = DetectorConfig(distance_range_m=(0.5, rng_m / 1.3))
        cases = {
            "a pixel apart": (_blobs(rng, [a[0], a[0] + [0.7, 0.3]]), _blobs(rng, b), cfg),
            "spots overlap": (_blobs(rng, a, spread=0.6 * np.linalg.norm(a[0] - a[1])), _blobs(rng, b), cfg),
            "unlike fluxes": (_blobs(rng, a, flux=(1.0, 400.0)), _blobs(rng, b), cfg),
            "too far apart": (_blobs(rng, [a[0], a[0] + [1400.0, 1000.0]]), _blobs(rng, b), cfg),
            "separation of no distance": (
                _blobs(rng, a),
                _blobs(rng, b),
                DetectorConfig(distance_range_m=(40.0, 80.0)),
            ),
            "implausible distance": (_blobs(rng, a), _blobs(rng, b), near),
            "no pose fits": (_blobs(rng, a + rng.normal(scale=25.0, size=(2, 2))), _blobs(rng, b), cfg),
            "one image swapped": (_blobs(rng, a), _blobs(rng, b[::-1] + [[0, 40.0], [0, -40.0]]), cfg),
            "outside the image model": (_blobs(rng, [a[0], [-5e4, 3e4]]), _blobs(rng, b), cfg),
        }
        for name, (ba, bb, c) in cases.items():
            fast, ref, _ = _both(ba, bb, rigs, c, None, counted, f"{name} {i}")
            seen.setdefault(name, set()).add(ref.status)
    assert seen["a pixel apart"] == {"one_led"}
    assert seen["spots overlap"] == {"one_led"}
    assert seen["unlike fluxes"] == {"one_led"}
    assert "ok" not in seen["too far apart"]
    assert seen["separation of no distance"] == {"inconsistent"}
    assert seen["implausible distance"] == {"inconsistent"}
    assert "inconsistent" in seen["no pose fits"]  # (six of the eight coordinates fix the pose: some fit)
    assert "ok" not in seen["outside the image model"]


def test_general_path_row_by_row_is_the_batched_one(monkeypatch):
    """More than two blobs per image: the general path's one-pose closed forms (small batches) and
    few-pixel rays give the batched reference's choice, status, labels and margins (to rounding), on
    seeded pairs with distractors, a reflection beside an LED (near-ambiguous) and an unlike lamp."""
    ref = _reference(monkeypatch)
    rng = np.random.default_rng(163)
    seen = set()
    for family, rigs in sorted(RIGS.items()):
        n = 24
        _, uv_a, uv_b = visible_problems(
            rng, n, *rigs, distance=(2.0, 15.0), cone_a=0.3, cone_b=0.3, roll=np.radians(40)
        )
        for i in range(n):
            a = uv_a[i] + rng.normal(scale=0.2, size=(2, 2))
            b = uv_b[i] + rng.normal(scale=0.2, size=(2, 2))
            kind = i % 4
            extra_a = [rng.uniform([100, 100], [1500, 1100])]  # a distractor anywhere
            extra_b = [] if kind == 0 else [rng.uniform([100, 100], [1500, 1100])]
            if kind == 2:  # a reflection a few pixels from an LED, as bright: two LED sets fit about equally
                extra_a = [a[0] + rng.normal(scale=3.0, size=2)]
            if kind == 3:  # one image's LEDs swapped and shifted: no consistent set but the distractors'
                b = b[::-1] + [[0, 30.0], [0, -30.0]]
            ba = _blobs_n(rng, np.vstack([a, *extra_a]))
            bb = _blobs_n(rng, np.vstack([b, *extra_b]))
            cfg = DetectorConfig()
            fast = choose_leds(ba, bb, *rigs, cfg)
            r = ref(ba, bb, *rigs, cfg, None)
            _compare(fast, r, f"{family} {i}")
            seen.add(r.status)
    assert {"ok", "inconsistent"} <= seen
    assert "ambiguous" in seen


def _blobs_n(rng, uv):
    """Blobs at ``uv`` (M, 2) in a random order, alike in flux and shape (M >= 2)."""
    m = len(uv)
    perm = rng.permutation(m)
    sig = rng.uniform(0.05, 0.3, size=m)
    cov = np.zeros((m, 2, 2))
    cov[:, 0, 0] = cov[:, 1, 1] = sig**2
    major = rng.uniform(0.9, 1.3, size=m)
    return Blobs(
        uv=np.asarray(uv, dtype=np.float64)[perm],
        cov=cov,
        flux=1000.0 * rng.uniform(0.8, 1.25, size=m),
        peak=np.full(m, 200.0),
        area=np.full(m, 12),
        saturated=np.zeros(m, dtype=bool),
        at_edge=np.zeros(m, dtype=bool),
        sigma_px=np.stack([major, major / rng.uniform(1.0, 1.3, size=m)], axis=1),
        angle=rng.uniform(0, np.pi, size=m),
        background=np.full(m, 2.0),
        bbox=np.zeros((m, 4), dtype=np.int64),
        color_bgr=None,
        stats=None,
        image_size=(1600, 1200),
    )
