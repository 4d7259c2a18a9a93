"""The general path of the LED choice (``select._choose_general``, Python floats) against its numpy
formulation of 21f9b11 (``tests/select_reference.py``), bit for bit.

The general path computes each pair's and each hypothesis' scores on Python floats, with numpy only for
the logarithms, arc cosines and the rays' dot products (batched calls, the same bits per element) and
the compiled closed form's packed rows read whole. Every field of the selection, the one-row closed form
it carries included, must be what the numpy formulation gives on the same blobs, exactly: seeded pairs
of 2 to 8 blobs per image (the LEDs, reflections beside them, lamps, fragments, blobs cut by the border,
saturated ones, a few with non-finite measurements), with the compiled and the Python closed-form
kernel, the batched closed form (more than ``SCALAR_ROWS_MAX`` hypotheses, or forced), ``rays_from_pixels``
(more than ``FEW_PIXELS_MAX`` candidates), and the colour, temporal, ambiguous and implausible-distance
cases.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

import markercl.detect.select as select
from markercl.detect import DetectorConfig
from markercl.detect.results import Blobs
from markercl.rig import Rig
from markercl.solver import _scalar
from markercl.solver.problems import c905_like_camera, visible_problems
from tests.select_reference import choose_general_reference

CAM = c905_like_camera()
RIGS = {
    "paper": (Rig("A", CAM, L=[-0.4155, 0, 0], R=[0.4155, 0, 0]), Rig("B", CAM, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])),
    "offsets": (
        Rig("A", CAM, L=[-0.25, -0.2, 0.12], R=[0.58, -0.25, 0.05]),
        Rig("B", c905_like_camera(distortion=False), L=[-0.5, 0.26, -0.05], R=[0.25, 0.2, 0.02]),
    ),
}
COLORS = np.array([[[0.2, 0.3, 1.0], [1.0, 0.4, 0.2]], [[0.2, 1.0, 0.3], [1.0, 0.2, 0.9]]])  # [rig, L/R, bgr]


def _scene_blobs(rng, leds: np.ndarray, n_extra: int, case: int, color: np.ndarray | None) -> Blobs:
    """The two LEDs ``leds`` (2, 2) and ``n_extra`` distractors (reflections beside an LED, lamps, fragments,
    blobs anywhere), with varied shapes and flags, in a random order."""
    uv = [leds[0], leds[1]]
    flux = list(1000.0 * rng.uniform(0.8, 1.25, size=2))
    for k in range(n_extra):
        kind = (case + k) % 4
        if kind == 0:  # a reflection a few to tens of pixels from an LED, fainter
            uv.append(leds[k % 2] + rng.normal(scale=25.0, size=2))
            flux.append(1000.0 * rng.uniform(0.2, 0.9))
        elif kind == 1:  # a bright lamp anywhere
            uv.append(rng.uniform([0, 0], [1600, 1200]))
            flux.append(1000.0 * rng.uniform(1.0, 6.0))
        elif kind == 2:  # a fragment right beside an LED
            uv.append(leds[k % 2] + rng.normal(scale=1.5, size=2))
            flux.append(1000.0 * rng.uniform(0.01, 0.1))
        else:  # an LED-like blob anywhere
            uv.append(rng.uniform([0, 0], [1600, 1200]))
            flux.append(1000.0 * rng.uniform(0.7, 1.4))
    m = len(uv)
    uv, flux = np.array(uv), np.array(flux)
    sig = rng.uniform(0.02, 0.5, size=m)
    if case % 9 == 4:
        sig[rng.integers(m)] = 1.7  # a vague blob (capped in the consistency test)
    cov = np.zeros((m, 2, 2))
    cov[:, 0, 0], cov[:, 1, 1] = sig**2, (sig * rng.uniform(0.8, 1.2, size=m)) ** 2
    cov[:, 0, 1] = cov[:, 1, 0] = 0.1 * sig**2
    major = rng.uniform(0.9, 1.3, size=m) + np.where(rng.uniform(size=m) < 0.15, 6.0, 0.0)  # some wide
    minor = major / rng.uniform(1.0, 2.5, size=m)
    sat = rng.uniform(size=m) < 0.2
    edge = rng.uniform(size=m) < 0.1
    if case % 11 == 5:  # a blob with non-finite measurements (NaN spread and covariance)
        j = rng.integers(m)
        cov[j] = np.nan
        major[j] = minor[j] = np.nan
    if case % 13 == 6:
        flux[rng.integers(m)] = 0.0
    perm = rng.permutation(m)
    col = None
    if color is not None:
        col = np.vstack([color, rng.uniform(0.1, 1.0, size=(m - 2, 3))])[perm]
    return Blobs(
        uv=uv[perm],
        cov=cov[perm],
        flux=flux[perm],
        peak=np.full(m, 200.0),
        area=np.full(m, 12),
        saturated=sat[perm],
        at_edge=edge[perm],
        sigma_px=np.stack([major, minor], axis=1)[perm],
        angle=rng.uniform(0, np.pi, size=m),
        background=np.full(m, 2.0),
        bbox=np.zeros((m, 4), dtype=np.int64),
        color_bgr=col,
        stats=None,
        image_size=(1600, 1200),
    )


def _same(x, y, where: str) -> None:
    """``x`` and ``y`` are the same: arrays of the same dtype, shape and bits (NaN where NaN), floats bit for bit."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), where
        assert x.dtype == y.dtype and x.shape == y.shape, f"{where}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}"
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), f"{where}: {x} vs {y}"
            assert np.array_equal(np.signbit(x), np.signbit(y)), f"{where}: signs"
        else:
            assert np.array_equal(x, y), f"{where}: {x} vs {y}"
    elif isinstance(x, float) or isinstance(y, float):
        assert (x == y and math.copysign(1.0, x) == math.copysign(1.0, y)) or (x != x and y != y), (
            f"{where}: {x} vs {y}"
        )
    else:
        assert type(x) is type(y) and x == y, f"{where}: {x!r} vs {y!r}"


def _compare(new, ref, where: str) -> None:
    for f in select.LedSelection.__dataclass_fields__:
        if f != "closed_form":
            _same(getattr(new, f), getattr(ref, f), f"{where}: {f}")
    cn, cr = new.closed_form, ref.closed_form
    assert (cn is None) == (cr is None), where
    if cr is None:
        return
    for f in cr.__dataclass_fields__:
        if f != "hypotheses":
            _same(getattr(cn, f), getattr(cr, f), f"{where}: closed_form.{f}")
    for f in cr.hypotheses.__dataclass_fields__:
        _same(getattr(cn.hypotheses, f), getattr(cr.hypotheses, f), f"{where}: closed_form.hypotheses.{f}")


def _cases(family: str, n: int, seed: int):
    """``n`` seeded (blobs_a, blobs_b, config, prior) of rig family ``family``."""
    rigs = RIGS[family]
    rng = np.random.default_rng(seed)
    _, uv_a, uv_b = visible_problems(rng, n, *rigs, distance=(2.0, 20.0), cone_a=0.35, cone_b=0.35, roll=np.radians(60))
    configs = [
        DetectorConfig(),
        DetectorConfig(identify=("color", "upright"), led_colors=COLORS.tolist()),
        DetectorConfig(identify=("temporal", "upright")),
        DetectorConfig(distance_range_m=(0.5, 1.5)),  # every pose beyond the range
        DetectorConfig(min_margin=40.0),  # ambiguous LED choices
        DetectorConfig(max_candidates=3, max_pairs=2),
        DetectorConfig(flux_ratio_max=1.0),  # a zero flux-ratio sigma: NaN scores, as numpy divides
    ]
    prior = None
    for i in range(n):
        noise = 0.0 if i % 5 == 0 else 0.4
        a = uv_a[i] + rng.normal(scale=noise, size=(2, 2))
        b = uv_b[i] + rng.normal(scale=noise, size=(2, 2))
        extra = [(0, 1), (1, 1), (2, 0), (1, 2), (3, 3), (6, 5), (4, 1), (0, 0)][i % 8]
        cfg = configs[i % len(configs)]
        color = cfg.led_colors is not None
        ba = _scene_blobs(rng, a, extra[0], i, COLORS[1] if color else None)
        bb = _scene_blobs(rng, b, extra[1], i + 1, COLORS[0] if color else None)
        yield ba, bb, rigs, cfg, prior
        prior = select.LedSelection(status="ok", uv_a=a + 0.7, uv_b=b - 0.7)


MODES = ["compiled", "python", "batched"]
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning:tests.select_reference")  # its inf - inf, x / 0


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("family", sorted(RIGS))
def test_general_path_is_its_numpy_formulation_bit_for_bit(family, mode, monkeypatch):
    if mode == "compiled" and _scalar._load_compiled() is None:
        pytest.skip("numba not installed: the compiled kernel's rows cannot be read")
    old = _scalar.set_compiled(mode != "python")
    statuses, paths = Counter(), Counter()
    try:
        if mode == "batched":
            monkeypatch.setattr(select, "SCALAR_ROWS_MAX", 0)
        for i, (ba, bb, rigs, cfg, prior) in enumerate(_cases(family, 80, 1600 + len(family))):
            new = select._choose_general(ba, bb, *rigs, cfg, prior)
            ref = choose_general_reference(ba, bb, *rigs, cfg, prior)
            _compare(new, ref, f"{family}/{mode}, case {i} ({len(ba)}+{len(bb)} blobs)")
            statuses[ref.status] += 1
            paths["few rays" if max(ref.n_candidates) <= select.FEW_PIXELS_MAX else "rays_from_pixels"] += 1
            if ref.n_hypotheses > select.SCALAR_ROWS_MAX:
                paths["batched closed form"] += 1
    finally:
        _scalar.set_compiled(old)
    # the comparison covered what it claims to: every outcome, both ray paths, both closed-form paths
    assert {"ok", "ambiguous", "inconsistent"} <= set(statuses), statuses
    assert statuses["ok"] >= 20, statuses
    assert paths["rays_from_pixels"] >= 5 and paths["few rays"] >= 50, paths
    assert paths["batched closed form"] >= 5, paths


def test_a_changed_score_is_caught(monkeypatch):
    """The comparison fails where the pairs' scores differ at the 1e-9 level (the margin shows it)."""
    for ba, bb, rigs, cfg, prior in _cases("paper", 40, 7):
        ref = choose_general_reference(ba, bb, *rigs, cfg, prior)
        if ref.ok and ref.margin < 1e3:
            break
    else:
        pytest.fail("no case with a finite margin")
    _compare(select._choose_general(ba, bb, *rigs, cfg, prior), ref, "as is")
    pairs = select._pairs

    def nudged(*args, **kw):
        p, s, x = pairs(*args, **kw)
        return p, [v + 1e-9 * (1 + k) for k, v in enumerate(s)], x

    monkeypatch.setattr(select, "_pairs", nudged)
    with pytest.raises(AssertionError, match="margin"):
        _compare(select._choose_general(ba, bb, *rigs, cfg, prior), ref, "nudged")
