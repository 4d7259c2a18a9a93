"""Choosing the two LEDs in each image of a pair, and their L/R labels.

:func:`choose_leds` takes all the blobs of A's image (rig B's LEDs and
whatever else is bright) and of B's image, and returns the four labelled
LED pixels, or a status that says why not. It uses everything known:

1. **Each blob** (unary): not cut by the image border, mildly against
   elongation (a streak is an LED too); the brightest are the candidates
   (``max_candidates`` per image), compact ones before wide ones (lamps).
2. **Each pair in one image**: the two LEDs of one rig are alike (flux
   ratio, a soft penalty ``-1/2 (ln ratio / sigma)^2`` with
   ``sigma = ln(flux_ratio_max) / 2``; spot size likewise), and their
   angular separation is what the other rig's baseline ``d`` can subtend
   from a plausible distance (``distance_range_m``, or the widest range the
   rigs allow: :func:`markercl.detect.limits.distance_range`): between
   ``d cos(80 deg) / l_max`` and ``2 atan(d / (2 l_min))``. Two blobs closer
   than their spreads or 2 px (one light), or 16 x unlike in flux (a
   fragment), are never a pair. The best ``max_pairs`` pairs of each image go
   on.
3. **The pair of pairs**: for every pair in A's image, every pair in B's
   and each of the four labelings, the exact closed form of the
   mutual-bearing solver (:func:`markercl.solver.closed_form`, one batched
   call) gives a pose and the RMS angle ``score`` between the four
   measured rays and the rays that pose predicts. The minimal construction
   uses six of the eight ray coordinates, so a right choice scores at the
   noise level and a wrong one (a reflection, a lamp, a swapped label in one
   image) far above it. ``chi2 = 4 (score f / sigma)^2`` with ``f`` the
   mean focal length and ``sigma`` the blobs' mean centroid sigma combined
   with ``consistency_sigma_px`` (each blob's sigma capped at
   ``MAX_BLOB_SIGMA_PX``, so that a vague blob cannot make a hypothesis
   look consistent). A pose that puts the cameras outside the distance range
   is no choice (no confident pose at an implausible distance).

The log-likelihood of a hypothesis is ``-chi2 / 2`` plus the two pairs'
scores. The LED set (two blobs per image) with the best labeling wins; its
**margin** is the log-likelihood gap to the best other LED set. Then the
labels are decided among the set's consistent labelings by
:func:`markercl.detect.identify.identify_labels` (upright prior by default,
colour and temporal continuity as options).

Statuses of :class:`LedSelection` (``SELECT_STATUSES``):

=================  ===========================================================
``ok``             four labelled LEDs, consistent, unambiguous
``leds_not_found`` an image has no usable blob
``one_led``        an image has exactly one usable blob (the other LED hidden,
                   out of view, or both merged into one blob: ``leds_merged``)
``leds_merged``    an image has one elongated blob: the two LEDs too close
``inconsistent``   no choice of two blobs per image admits a mutual-bearing
                   solution at the noise level (a hidden LED replaced by a
                   reflection, wrong calibration or rig geometry, images not
                   taken at the same instant)
``ambiguous``      two LED choices fit about equally well (margin below
                   ``min_margin``), or no identification rule decides the
                   labels; ``uv_a``/``uv_b`` hold the best guess
=================  ===========================================================
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from markercl.detect.config import DetectorConfig
from markercl.detect.identify import LABELINGS, LabelDecision, identify_labels
from markercl.detect.limits import MAX_FORESHORTENING_DEG, MIN_SEPARATION_PX, distance_range, image_limits
from markercl.detect.results import Blobs
from markercl.rig import Rig

__all__ = ["LedSelection", "choose_leds", "SELECT_STATUSES"]

SELECT_STATUSES = {
    "ok": "four labelled LEDs, consistent, unambiguous",
    "leds_not_found": "an image has no usable blob",
    "one_led": "an image has exactly one usable blob (the other LED hidden or out of view)",
    "leds_merged": "an image has one elongated blob: the other rig's two LEDs too close to separate",
    "inconsistent": "no choice of two blobs per image admits a mutual-bearing solution at the noise level",
    "ambiguous": "two LED choices, or the two L/R labelings, fit about equally well (best guess given)",
}

_NAN22 = np.full((2, 2), np.nan)
MAX_BLOB_SIGMA_PX = 1.0  # cap of a blob's sigma in the consistency test
RANGE_SLACK = 0.1  # a pose may imply a distance this fraction beyond distance_range_m (noise)


def _rejected_detail(blobs: Blobs, which: str, k: int = 3) -> str:
    """``"; rejected in A's image: (u, v) reason: detail, ..."``: the first ``k`` rejected candidates that
    were measured (not the noise pixels rejected as too small), with the numbers that decided."""
    lines = [
        line
        for line, reason in zip(blobs.rejections(), blobs.rejected_reason)
        if reason not in ("too_small", "too_many", "no_signal")
    ]
    if not lines:
        return ""
    more = f" and {len(lines) - k} more" if len(lines) > k else ""
    return f"; rejected in {which}'s image: " + "; ".join(lines[:k]) + more


@dataclass(frozen=True, eq=False)
class LedSelection:
    """The chosen, labelled LEDs of one pair of images.

    Attributes:
        status, detail: see ``SELECT_STATUSES``; ``detail`` is one line.
        uv_a: ``(2, 2)`` A's image of ``[B's L, B's R]``, raw pixels (NaN
            where there is no choice).
        uv_b: ``(2, 2)`` B's image of ``[A's L, A's R]``.
        sigma_a, sigma_b: ``(2,)`` centroid standard deviation (px) of each.
        cov_a, cov_b: ``(2, 2, 2)`` centroid covariances (px^2).
        index_a, index_b: ``(2,)`` int, the chosen blobs (``[L, R]``) in
            ``blobs_a`` / ``blobs_b``; ``-1`` where none.
        labels_by: what decided the labels (``consistency``, ``upright``,
            ``color``, ``temporal``; ``none`` if ambiguous; ``""`` without
            a choice).
        margin: log-likelihood gap between the chosen LED set and the best
            other one (``inf`` when there is no other).
        label_margin: the deciding rule's margin (see
            :class:`~markercl.detect.identify.LabelDecision`).
        chi2: consistency of the chosen hypothesis (``chi2_max`` is the limit).
        residual_px: the closed form's RMS ray residual, in pixels.
        R_ab, t_ab: ``(3, 3)``, ``(3,)`` the chosen hypothesis' closed-form
            pose (NaN without one): a starting point, not refined.
        n_candidates: ``(blobs considered in A, in B)``.
        n_hypotheses: hypotheses tested (LED sets x 4 labelings).
        rays_a, rays_b: ``(2, 3)`` the unit rays of ``uv_a`` / ``uv_b`` (NaN
            without a choice).
        closed_form: the one-row :class:`markercl.solver.ClosedFormResult`
            (method ``"exact"``) of the chosen hypothesis, or ``None``; with
            ``rays_a``/``rays_b`` it lets :func:`markercl.solver.solve` skip
            the undistortion and the closed form it would repeat
            (``closed_form_init=``, ``rays=``).
    """

    status: str
    detail: str = ""
    uv_a: np.ndarray = field(default_factory=lambda: _NAN22.copy())
    uv_b: np.ndarray = field(default_factory=lambda: _NAN22.copy())
    sigma_a: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    sigma_b: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    cov_a: np.ndarray = field(default_factory=lambda: np.full((2, 2, 2), np.nan))
    cov_b: np.ndarray = field(default_factory=lambda: np.full((2, 2, 2), np.nan))
    index_a: np.ndarray = field(default_factory=lambda: np.full(2, -1))
    index_b: np.ndarray = field(default_factory=lambda: np.full(2, -1))
    labels_by: str = ""
    margin: float = math.nan
    label_margin: float = math.nan
    chi2: float = math.nan
    residual_px: float = math.nan
    R_ab: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))
    t_ab: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    n_candidates: tuple = (0, 0)
    n_hypotheses: int = 0
    rays_a: np.ndarray = field(default_factory=lambda: np.full((2, 3), np.nan))
    rays_b: np.ndarray = field(default_factory=lambda: np.full((2, 3), np.nan))
    closed_form: object | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """The status is ``ok``."""
        return self.status == "ok"

    @property
    def has_guess(self) -> bool:
        """Four pixels are given (``ok`` or ``ambiguous``)."""
        return bool(np.all(np.isfinite(self.uv_a)) and np.all(np.isfinite(self.uv_b)))

    @property
    def uv(self) -> np.ndarray:
        """``(2, 2, 2)`` ``[camera A/B, marker L/R, u/v]`` (the centroids CSV layout)."""
        return np.stack([self.uv_a, self.uv_b])

    @property
    def sigma(self) -> np.ndarray:
        """``(2, 2)`` ``[camera A/B, marker L/R]`` centroid sigma (px), the solver's ``sigma_px`` layout."""
        return np.stack([self.sigma_a, self.sigma_b])


# ------------------------------------------------------------------ scores
class _Image(NamedTuple):
    """What the general path reads of one image's blobs, as Python lists (one ``tolist`` each)."""

    uv: list  # (M,) [u, v]
    flux: list
    sp: list  # (M,) [major, minor] spread sigma_px
    sat: list
    el: list  # Blobs.elongation
    sigma: list  # Blobs.sigma
    unary: list  # _unary


def _image(blobs: Blobs) -> tuple[_Image, list]:
    """The blobs of one image as :class:`_Image`, and the ``(M,)`` key of :func:`_candidates`."""
    sp = blobs.sigma_px.tolist()
    flux = blobs.flux.tolist()
    el = [s0 / max(s1, 1e-12) for s0, s1 in sp]  # Blobs.elongation: major / max(minor, 1e-12)
    m = len(el)
    # one np.log (not math.log: numpy's may differ in the last place on some CPUs) for _unary and the key
    lg = np.log([max(e, 1.0) for e in el] + [max(f, 1e-300) for f in flux]).tolist()
    sat = blobs.saturated.tolist()
    unary = _unary(lg[:m], sat, blobs.at_edge.tolist())
    key = [a + u for a, u in zip(lg[m:], unary)]
    return _Image(blobs.uv.tolist(), flux, sp, sat, el, blobs.sigma.tolist(), unary), key


def _unary(log_el: list, saturated: list, at_edge: list) -> list:
    """(M,) log-likelihood that a blob is an LED, from its own shape (<= 0): mildly against elongated
    unsaturated blobs (a motion streak is an elongated LED; that the two LEDs of a rig are alike is the
    pair's term), strongly against blobs cut by the image border. ``log_el``: ``ln max(elongation, 1)``."""
    return [(0.0 if s else -0.5 * (g * g)) - 4.0 * e for g, s, e in zip(log_el, saturated, at_edge)]


def _nan_last(x: float) -> tuple:
    """A sort key that orders floats as ``np.argsort`` does: ascending, NaN last (stable among NaN)."""
    return (True, 0.0) if x != x else (False, x)


def _candidates(img: _Image, key: list, k: int, config: DetectorConfig) -> list:
    """Indices of the ``k`` most LED-like blobs: compact ones (spread within ``max_spot_sigma_px``) before
    wider ones (a lamp, or a clipped LED very near: the rigs allow them, they must not crowd the compact
    ones out), bright and well-shaped first in each group (``key``: log flux + unary).

    The order of ``np.lexsort((-key, wide))``: stable, NaN keys last in their group."""
    big = config.max_spot_sigma_px
    wide = [(s[1] if t else s[0]) > big for s, t in zip(img.sp, img.sat)]
    return sorted(range(len(key)), key=lambda i: (wide[i], *_nan_last(-key[i])))[:k]


_TRIU: dict = {}  # m -> np.triu_indices(m, 1)


def _pairs(
    img: _Image,
    idx: list,
    rays: np.ndarray,
    baseline: float,
    l_range: tuple[float, float],
    config: DetectorConfig,
    k: int,
) -> tuple[list, list, tuple[int, int, int]]:
    """The best ``k`` unordered pairs of candidates ``idx`` of one image (``rays`` ``(m, 3)`` theirs):
    the pairs' blob indices ``[(i, j), ...]``, their scores, and the number of pairs the hard rules
    excluded (``(too close, too unlike, wrong angle)``).

    Hard rules, each a physical impossibility for the two LEDs of one rig: the two blobs closer than the
    sum of their spreads or than ``MIN_SEPARATION_PX`` (one light: LEDs a pixel apart, a fragment), a
    flux ratio beyond ``flux_ratio_max ** 2`` (the LEDs of a rig are alike; a fragment of a bloomed or
    compressed LED carries a few percent of its light), an angle apart that the other rig's baseline
    cannot subtend from ``l_range``. Soft scores: the flux ratio, the sizes and the elongations alike.

    Python floats, but the rays' dot products from one ``np.einsum`` of the same shapes as before
    (its sums of three products are not Python's left-to-right sums: they differ in the last place
    for some rows, and with the batch's length) and the logarithms and arc cosines from one ``np.log``
    and one ``np.arccos`` (numpy's may differ from :mod:`math`'s on some CPUs): the same numbers as the
    batched arithmetic, bit for bit.
    """
    m = len(idx)
    if m < 2:
        return [], [], (0, 0, 0)
    tri = _TRIU.get(m)
    if tri is None:
        tri = _TRIU[m] = (*np.triu_indices(m, 1), [(a, b) for a in range(m) for b in range(a + 1, m)])
    ii, jj, ab = tri
    # np.clip's NaN and signed zeros are min/max's: the rays are finite, the clamp only trims rounding
    ang = np.arccos([min(max(c, -1.0), 1.0) for c in np.einsum("pk,pk->p", rays[ii], rays[jj]).tolist()]).tolist()
    l_min, l_max = l_range
    a_max = 2.0 * math.atan(baseline / (2.0 * l_min))
    a_min = baseline * math.cos(math.radians(MAX_FORESHORTENING_DEG)) / l_max
    uv, flux, sp, el, sat, un = img.uv, img.flux, img.sp, img.el, img.sat, img.unary
    args = []
    for a, b in ab:
        i, j = idx[a], idx[b]
        args.append(max(flux[i], 1e-300) / max(flux[j], 1e-300))
        args.append(max(sp[i][0], 1e-3) / max(sp[j][0], 1e-3))
        args.append(max(el[i], 1.0) / max(el[j], 1.0))
    lg = np.log(args).tolist()
    ratio_max = 2.0 * math.log(config.flux_ratio_max)
    s_flux = math.log(config.flux_ratio_max) / 2.0
    close = unlike = angle = 0
    keep, score = [], []
    for p, (a, b) in enumerate(ab):
        i, j = idx[a], idx[b]
        du, dv = uv[i][0] - uv[j][0], uv[i][1] - uv[j][1]
        sep = math.sqrt(du * du + dv * dv)
        lr, size, e = lg[3 * p], lg[3 * p + 1], lg[3 * p + 2]
        if not (sep >= MIN_SEPARATION_PX and sep >= sp[i][0] + sp[j][0]):
            close += 1
        elif not abs(lr) <= ratio_max:
            unlike += 1
        elif not (math.isfinite(ang[p]) and ang[p] <= a_max and ang[p] >= a_min):
            angle += 1
        else:
            x, y = size / 0.4, e / 0.35
            q = lr / s_flux if s_flux != 0.0 else _np_div(lr, s_flux)  # flux_ratio_max 1: NaN, as numpy
            shape = 0.0 if sat[i] or sat[j] else 0.5 * (x * x) + 0.5 * (y * y)
            keep.append((i, j))
            score.append(-0.5 * (q * q) - shape + un[i] + un[j])
    order = sorted(range(len(keep)), key=lambda p: _nan_last(-score[p]))[:k]  # np.argsort(kind="stable")
    return [keep[p] for p in order], [score[p] for p in order], (close, unlike, angle)


def _color_cost(blobs: Blobs, index: np.ndarray, expected: np.ndarray) -> float:
    """Mismatch of two blobs' colours with the expected ``[L, R]`` colours (log-likelihood units)."""
    if blobs.color_bgr is None:
        return 0.0
    c = blobs.color_bgr[index]
    c = c / np.maximum(np.linalg.norm(c, axis=1, keepdims=True), 1e-12)
    e = expected / np.maximum(np.linalg.norm(expected, axis=1, keepdims=True), 1e-12)
    return float(0.5 * np.sum((c - e) ** 2) / 0.15**2)


def _single(blobs: Blobs, which: str) -> tuple[str, str]:
    """``(status, detail)`` when an image has fewer than two blobs, else ``("", "")``."""
    if len(blobs) == 0:
        st = getattr(blobs, "stats", None)
        if st is not None and st.threshold >= st.saturation_level:
            return "leds_not_found", (
                f"no usable blob in {which}'s image: the threshold {st.threshold:g} is at or "
                f"above the image's saturation level {st.saturation_level:g}"
            )
        return "leds_not_found", f"no usable blob in {which}'s image" + _rejected_detail(blobs, which)
    if len(blobs) == 1:
        el = float(blobs.elongation[0])
        if el > 1.6 and not blobs.saturated[0]:
            return "leds_merged", (
                f"one elongated blob in {which}'s image (elongation {el:.2f}): the LEDs merge, or one is hidden"
                + _rejected_detail(blobs, which)
            )
        return "one_led", f"one usable blob in {which}'s image" + _rejected_detail(blobs, which)
    return "", ""


# ------------------------------------------------------------------ main
def choose_leds(
    blobs_a: Blobs,
    blobs_b: Blobs,
    rig_a: Rig,
    rig_b: Rig,
    config: DetectorConfig = DetectorConfig(),
    prior: LedSelection | None = None,
) -> LedSelection:
    """The two LEDs of each image and their labels (module docstring).

    Args:
        blobs_a: all blobs of rig A's image (it shows rig B's LEDs).
        blobs_b: all blobs of rig B's image (it shows rig A's LEDs).
        rig_a, rig_b: the rigs (cameras and LED positions).
        config: :class:`~markercl.detect.blobs.DetectorConfig` (selection
            and identification fields).
        prior: the previous frame's selection (used by the ``temporal`` rule
            when its status was ``ok``).

    Returns:
        :class:`LedSelection`; ``uv_a`` is A's image of ``[B's L, B's R]``,
        ``uv_b`` B's image of ``[A's L, A's R]``.
    """
    nc = (len(blobs_a), len(blobs_b))
    for blobs, which in ((blobs_a, "A"), (blobs_b, "B")):
        st, why = _single(blobs, which)
        if st:
            other = _single(blobs_b if which == "A" else blobs_a, "B" if which == "A" else "A")
            if other[0]:
                why += "; " + other[1]
            return LedSelection(status=st, detail=why, n_candidates=nc)
    if nc == (2, 2) and config.max_candidates >= 2 and config.max_pairs >= 1:
        sel = _choose_two_two(blobs_a, blobs_b, rig_a, rig_b, config, prior)
        if sel is not None:
            return sel
    return _choose_general(blobs_a, blobs_b, rig_a, rig_b, config, prior)


def _choose_general(
    blobs_a: Blobs,
    blobs_b: Blobs,
    rig_a: Rig,
    rig_b: Rig,
    config: DetectorConfig,
    prior: LedSelection | None,
) -> LedSelection:
    """:func:`choose_leds` for any number of blobs (two or more in each image): every pair of pairs
    solved by the exact closed form (one compiled call, or one batched call for many). The reference
    of :func:`_choose_two_two`.

    The arithmetic per hypothesis is on Python floats; the logarithms, arc cosines and the rays' dot
    products are numpy's batched calls, so that the numbers are the batched numpy arithmetic's
    bit for bit (``tests/test_select_general_fast.py`` checks it against that formulation)."""
    pc = _pair_const(rig_a, rig_b, config)
    l_range = pc.l_range
    img_a, key_a = _image(blobs_a)
    img_b, key_b = _image(blobs_b)
    ca = _candidates(img_a, key_a, config.max_candidates, config)
    cb = _candidates(img_b, key_b, config.max_candidates, config)
    ray_a = _finite_rays(rig_a.camera, blobs_a, ca)  # {blob index: ray} of the candidates it can invert
    ray_b = _finite_rays(rig_b.camera, blobs_b, cb)
    ca = [i for i in ca if i in ray_a]
    cb = [i for i in cb if i in ray_b]
    for c, which in ((ca, "A"), (cb, "B")):
        if len(c) < 2:
            return LedSelection(
                status="leds_not_found" if len(c) == 0 else "one_led",
                n_candidates=(len(ca), len(cb)),
                detail=f"{len(c)} blob(s) of {which}'s image inside the part of the image the camera model can invert",
            )
    # A's image shows B's rod (baseline of B), B's image shows A's
    arr_a = np.array([ray_a[i] for i in ca])
    arr_b = np.array([ray_b[i] for i in cb])
    pa, sa, xa = _pairs(img_a, ca, arr_a, pc.const_b.baseline, l_range, config, config.max_pairs)
    pb, sb, xb = _pairs(img_b, cb, arr_b, pc.const_a.baseline, l_range, config, config.max_pairs)
    nc = (len(ca), len(cb))
    if not pa or not pb:
        which, blobs, (close, unlike, angle) = ("A", blobs_a, xa) if not pa else ("B", blobs_b, xb)
        return LedSelection(
            status="one_led" if angle == 0 and (close or unlike) else "inconsistent",
            n_candidates=nc,
            detail=f"no two blobs of {which}'s image can be the other rig's two LEDs: {close} pair(s) are one "
            f"light (closer than their spreads or {MIN_SEPARATION_PX:g} px), {unlike} differ more than "
            f"{config.flux_ratio_max**2:g} x in flux, {angle} are not as far apart as its LEDs can be from "
            f"{l_range[0]:.3g}-{l_range[1]:.3g} m" + _rejected_detail(blobs, which),
        )
    # every (pair in A, pair in B, labeling): rows ordered set-major, labeling-minor
    P, Q = len(pa), len(pb)
    labels = [
        [((a[::-1] if swap_a else a), (b[::-1] if swap_b else b)) for swap_a, swap_b in LABELINGS]
        for a in pa
        for b in pb
    ]  # [set][labeling] = ((A's L, A's R), (B's L, B's R)) blob indices
    rows = [lab for set_labels in labels for lab in set_labels]
    # each row's two rays, (n, 2, 3), by indexing the candidates' rays (faster than arrays of nested lists)
    pos_a, pos_b = {i: p for p, i in enumerate(ca)}, {i: p for p, i in enumerate(cb)}
    rows_a = arr_a[np.array([pos_a[i] for ab, _ in rows for i in ab])].reshape(-1, 2, 3)
    rows_b = arr_b[np.array([pos_b[i] for _, ab in rows for i in ab])].reshape(-1, 2, 3)
    cf = _closed_form_rows(rows_a, rows_b, pc) if len(rows) <= SCALAR_ROWS_MAX else None
    if cf is None:
        cf = _BatchRows(rows_a, rows_b, rig_a, rig_b)
    f_mean = pc.f_mean
    lo, hi = l_range[0] / (1.0 + RANGE_SLACK), l_range[1] * (1.0 + RANGE_SLACK)
    # the blobs' own sigmas, capped: a vague blob must not make any hypothesis look consistent
    sa2 = [x * x for x in (min(s, MAX_BLOB_SIGMA_PX) for s in img_a.sigma)]
    sb2 = [x * x for x in (min(s, MAX_BLOB_SIGMA_PX) for s in img_b.sigma)]
    cs2 = config.consistency_sigma_px**2
    # the same for the four labelings of a set (a sum of two is the same either way round)
    sig2 = [0.25 * (sa2[i] + sa2[j]) + 0.25 * (sb2[u] + sb2[w]) + cs2 for ((i, j), (u, w)), *_ in labels]
    # per hypothesis, on Python floats (numpy's per-call cost exceeds the arithmetic of a few dozen rows)
    score, chi2, r11, pose = [], [], [], []
    best_any, implausible_best, any_plausible = math.inf, math.nan, False
    for r, v in enumerate(cf.rows):  # v: a packed row (_PackedRows)
        R, sc = v[3:12], v[18]
        has_pose = (v[0] == 0.0 or v[0] == 1.0) and v[19] != 0.0 and all(map(math.isfinite, R))
        if has_pose:
            # the distance the pose implies: outside the plausible range (10 % of slack for the noise), not a choice
            dist = math.sqrt(v[12] * v[12] + v[13] * v[13] + v[14] * v[14])  # np.linalg.norm
            plausible = lo <= dist <= hi
            any_plausible = any_plausible or plausible
            if not math.isfinite(sc):
                sc = math.inf
            elif sc < best_any:  # np.argmin of the scores: the first of the least finite one
                best_any, implausible_best = sc, dist
            if not plausible:
                sc = math.inf
        else:
            sc = math.inf
        score.append(sc)
        pose.append(has_pose)
        x = sc * f_mean
        g = sig2[r >> 2]
        chi2.append(4.0 * (x * x) / g if g > 0.0 else _np_div(4.0 * (x * x), g))
        r11.append(R[4] if has_pose else -math.inf)  # identify._r11
    set_best = []
    for s in range(P * Q):
        pair_score = sa[s // Q] + sb[s % Q]
        L = [-0.5 * c + pair_score for c in chi2[4 * s : 4 * s + 4]]
        set_best.append(math.nan if any(v != v for v in L) else max(L))  # np.max: NaN wins
    order = sorted(range(P * Q), key=lambda s: _nan_last(-set_best[s]))  # np.argsort(kind="stable")
    s0 = order[0]
    margin = set_best[s0] - set_best[order[1]] if len(order) > 1 else math.inf
    if not math.isfinite(set_best[s0]):
        margin = math.nan
    rs = slice(4 * s0, 4 * s0 + 4)
    R4 = [cf.rows[r][3:12] if pose[r] else _NAN9 for r in range(rs.start, rs.stop)]  # NaN without a pose
    decision = _identify_two(chi2[rs], r11[rs], R4, labels[s0], blobs_a, blobs_b, config, prior)
    k = decision.labeling
    row = s0 * 4 + k
    ia, ib = labels[s0][k]
    best_chi2 = chi2[row]
    status, detail = "ok", decision.detail
    if not best_chi2 <= config.chi2_max:
        status = "inconsistent"
        if math.isfinite(best_chi2):
            detail = (
                f"best choice of LEDs leaves {score[row] * f_mean:.3g} px RMS (chi2 {best_chi2:.3g} > "
                f"{config.chi2_max:g})" + _rejected_detail(blobs_a, "A", 2) + _rejected_detail(blobs_b, "B", 2)
            )
        elif not any_plausible:
            detail = (
                f"every choice of LEDs implies a distance outside {l_range[0]:.3g}-{l_range[1]:.3g} m "
                f"(the most consistent: {implausible_best:.3g} m)"
            )
        else:
            detail = "no choice of LEDs has a mutual-bearing pose"
    elif margin < config.min_margin:
        other = order[1]
        status = "ambiguous"
        detail = (
            f"two LED choices fit about equally well (margin {margin:.2f} < {config.min_margin:g}): blobs "
            f"A{list(pa[s0 // Q])} B{list(pb[s0 % Q])} vs A{list(pa[other // Q])} B{list(pb[other % Q])}"
        )
    elif decision.ambiguous:
        status = "ambiguous"
    if status not in ("ok", "ambiguous"):
        return LedSelection(
            status=status,
            detail=detail,
            margin=margin,
            label_margin=float(decision.margin),
            chi2=best_chi2,
            residual_px=score[row] * f_mean,
            n_candidates=nc,
            n_hypotheses=P * Q * 4,
        )
    i_a, i_b = np.array(ia, dtype=np.int64), np.array(ib, dtype=np.int64)
    return LedSelection(
        status=status,
        detail=detail,
        uv_a=blobs_a.uv[i_a],
        uv_b=blobs_b.uv[i_b],
        sigma_a=np.array([img_a.sigma[x] for x in ia]),
        sigma_b=np.array([img_b.sigma[x] for x in ib]),
        cov_a=blobs_a.cov[i_a],
        cov_b=blobs_b.cov[i_b],
        index_a=i_a,
        index_b=i_b,
        labels_by=decision.labels_by,
        margin=margin,
        label_margin=float(decision.margin),
        chi2=best_chi2,
        residual_px=score[row] * f_mean,
        R_ab=np.array(cf.rows[row][3:12]).reshape(3, 3),
        t_ab=np.array(cf.rows[row][12:15]),
        n_candidates=nc,
        n_hypotheses=P * Q * 4,
        rays_a=np.array([ray_a[x] for x in ia]),
        rays_b=np.array([ray_b[x] for x in ib]),
        closed_form=cf.take(row),
    )


def _np_div(a: float, b: float) -> float:
    """``a / b`` as numpy divides (``inf`` or NaN by zero, no exception)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.float64(a) / np.float64(b))


#: hypotheses (LED sets x 4 labelings) up to which the general path solves each with the one-pose
#: closed form (:func:`_closed_form_rows`) instead of one batched call: below about 40 rows the
#: scalar kernel is faster (numpy's cost per call dominates a small batch). 0: always batched.
SCALAR_ROWS_MAX = 40
#: candidates per image up to which their rays come from ``rays_from_few_pixels``
FEW_PIXELS_MAX = 4


def _rays(camera, uv: np.ndarray) -> np.ndarray:
    """``(k, 3)`` unit rays of ``(k, 2)`` pixels: :meth:`~markercl.camera.Camera.rays_from_few_pixels`
    for a few (the same rays to a few units in the last place), else ``rays_from_pixels``."""
    if len(uv) <= FEW_PIXELS_MAX:
        return camera.rays_from_few_pixels(uv)
    return camera.rays_from_pixels(uv)


def _finite_rays(camera, blobs: Blobs, idx: list) -> dict:
    """``{blob index: [x, y, z]}``: the unit ray of each blob ``idx`` whose ray is finite (the pixel
    inside the part of the image the camera model can invert), by :func:`_rays`."""
    rays = _rays(camera, blobs.uv[idx]).tolist()
    return {i: r for i, r in zip(idx, rays) if all(map(math.isfinite, r))}


_NAN9 = [math.nan] * 9


class _PackedRows:
    """The closed forms of :func:`_choose_general`'s rows from the compiled kernel's packed rows
    (:func:`markercl.solver._scalar.closed_form_packed`).

    ``rows``: per row its first 20 packed values as a list: the status code (``_scalar.STATUS``), the
    two separations, then the best candidate's ``R`` (9), ``t`` (3), camera point (3), score and
    ``valid`` flag (``_scalar._candidate``'s layout); :meth:`take` the one-row
    :class:`~markercl.solver.ClosedFormResult` of a row (unpacked as the one-pose solver unpacks it).
    """

    def __init__(self, packed: np.ndarray):
        self.packed = packed
        self.rows = packed[:, :20].tolist()

    def take(self, row: int):
        from markercl.solver import _scalar as S
        from markercl.solver.closedform import MAX_BETA_RAD, MIN_SEPARATION_RAD
        from markercl.solver.one import _closed_form_result

        return _closed_form_result(*S.unpack_row(self.packed[row].tolist(), MIN_SEPARATION_RAD, MAX_BETA_RAD))


def _row(code: float, R, t, score: float) -> list:
    """A row in :class:`_PackedRows`' layout (``valid`` where ``R`` is given; NaN for what is not read)."""
    nan = math.nan
    if R is None:
        return [code, nan, nan, *_NAN9, nan, nan, nan, nan, nan, nan, score, 0.0]
    return [code, nan, nan, *R, *t, nan, nan, nan, score, 1.0]


class _RowsClosedForm:
    """:class:`_PackedRows` from the Python kernel's one-pose closed forms
    (:func:`markercl.solver._scalar.closed_form_one` of each row)."""

    def __init__(self, outs: list):
        from markercl.solver._scalar import STATUS

        self.outs = outs
        self.rows = [_row(float(STATUS.index(st)), c[0].R, c[0].t, c[0].score) for st, _, _, _, c in outs]

    def take(self, row: int):
        from markercl.solver.one import _closed_form_result

        return _closed_form_result(*self.outs[row])


class _BatchRows:
    """:class:`_PackedRows` from one batched :func:`markercl.solver.closed_form` (many rows, or rows
    the one-pose kernel cannot divide through: the batched call says what they are). Its ``R_ab`` is
    NaN where a row has no pose: the code ``0`` here, the finiteness of ``R`` decides."""

    def __init__(self, rays_a: np.ndarray, rays_b: np.ndarray, rig_a: Rig, rig_b: Rig):
        from markercl.solver import closed_form

        self.cf = closed_form(rays_a, rays_b, rig_a, rig_b)
        R, t = self.cf.R_ab.reshape(-1, 9).tolist(), self.cf.t_ab.tolist()
        self.rows = [_row(0.0, r, tt, sc) for r, tt, sc in zip(R, t, self.cf.score.tolist())]

    def take(self, row: int):
        return self.cf.take(np.array([row]))


def _closed_form_rows(
    rays_a: np.ndarray | list, rays_b: np.ndarray | list, pc: _PairConst
) -> _PackedRows | _RowsClosedForm | None:
    """The exact closed form of each row of ``rays_a``, ``rays_b`` (``(n, 2, 3)``, an array or nested
    lists) by the one-pose kernel
    (:func:`markercl.solver.closed_form_one`'s: the batched result to rounding), compiled in one call
    when numba is installed, else row by row (the same numbers); None where the kernel cannot divide
    through (degenerate rows: the caller's batched call then says what they are)."""
    from markercl.solver import _scalar as S
    from markercl.solver.closedform import MAX_BETA_RAD, MAX_ITER, MIN_SEPARATION_RAD, TOL

    ga, gb = pc.const_a.geometry, pc.const_b.geometry
    args = (ga, gb, MIN_SEPARATION_RAD, MAX_BETA_RAD, MAX_ITER, TOL)
    try:
        packed = S.closed_form_packed(rays_a, rays_b, *args)
        if packed is not None:
            return _PackedRows(packed)
        rows = zip(*(r.tolist() if isinstance(r, np.ndarray) else r for r in (rays_a, rays_b)))
        return _RowsClosedForm([S.closed_form_one(ra, rb, *args) for ra, rb in rows])
    except (ArithmeticError, ValueError):
        return None


def _identify(s0, chi2_4, cf, idx_a, idx_b, blobs_a, blobs_b, config, prior) -> LabelDecision:
    """The labels of LED set ``s0`` (:func:`markercl.detect.identify.identify_labels`)."""
    rows = s0 * 4 + np.arange(4)
    color_cost = None
    if config.led_colors is not None and blobs_a.color_bgr is not None and blobs_b.color_bgr is not None:
        exp = np.asarray(config.led_colors, dtype=np.float64)  # [rig A/B, L/R, bgr]
        # A's image shows B's LEDs, B's image A's
        color_cost = np.array(
            [_color_cost(blobs_a, idx_a[s0, k], exp[1]) + _color_cost(blobs_b, idx_b[s0, k], exp[0]) for k in range(4)]
        )
    disp = sep = None
    if prior is not None and getattr(prior, "status", "") == "ok" and "temporal" in config.identify:
        pa_uv, pb_uv = np.asarray(prior.uv_a), np.asarray(prior.uv_b)
        disp = np.empty((4, 4))
        for k in range(4):
            ua, ub = blobs_a.uv[idx_a[s0, k]], blobs_b.uv[idx_b[s0, k]]
            disp[k, :2] = np.linalg.norm(ua - pa_uv, axis=1)
            disp[k, 2:] = np.linalg.norm(ub - pb_uv, axis=1)
        ua, ub = blobs_a.uv[idx_a[s0, 0]], blobs_b.uv[idx_b[s0, 0]]
        sa, sb = float(np.linalg.norm(ua[0] - ua[1])), float(np.linalg.norm(ub[0] - ub[1]))
        sep = np.array([sa, sa, sb, sb])
    return identify_labels(
        chi2_4[s0],
        cf.R_ab[rows],
        config.identify,
        chi2_max=config.chi2_max,
        min_margin=config.min_margin,
        upright_margin=config.upright_margin,
        color_cost=color_cost,
        displacement=disp,
        separation=sep,
        max_motion_fraction=config.max_motion_fraction,
    )


# ------------------------------------------------------------------ constants of the rigs
class _RigConst(NamedTuple):
    """What the selection reads of one rig, as Python floats (see :func:`_rig_const`)."""

    L: list
    R: list
    camera: object
    baseline: float  # Rig.baseline
    geometry: object  # markercl.solver._scalar.Rig1 of RigGeometry.from_markers(L, R)


_RIG_CONST: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _rig_const(rig: Rig) -> _RigConst:
    """The floats of ``rig`` the selection needs, computed once per rig object: cached on the object's
    identity and used only while its camera is the same object and its LED positions the same values
    (a rig is immutable, but its arrays could be made writeable again)."""
    c = _RIG_CONST.get(rig)
    L, R = rig.L.tolist(), rig.R.tolist()
    if c is not None and c.camera is rig.camera and c.L == L and c.R == R:
        return c
    from markercl.solver import _scalar as S
    from markercl.solver.rigs import RigGeometry

    c = _RigConst(L, R, rig.camera, rig.baseline, S.rig_floats(RigGeometry.from_markers(rig.L, rig.R)))
    try:
        _RIG_CONST[rig] = c
    except TypeError:  # not weak-referenceable: no cache
        pass
    return c


class _PairConst(NamedTuple):
    """What detection and selection derive from two rigs and a configuration alone."""

    const_a: _RigConst
    const_b: _RigConst
    config: DetectorConfig
    l_range: tuple  # distance_range(rig_a, rig_b, config)
    f_mean: float  # mean focal length of the two cameras
    limits_a: object  # image_limits of A's image (it shows B's LEDs)
    limits_b: object


_PAIR_CONST: list = []  # the last few _PairConst (strong references: an identity is not reused while held)
_PAIR_CONST_SIZE = 4


def _pair_const(rig_a: Rig, rig_b: Rig, config: DetectorConfig) -> _PairConst:
    """:class:`_PairConst` of two rigs and a configuration (``DetectorConfig`` is frozen), cached."""
    ca, cb = _rig_const(rig_a), _rig_const(rig_b)
    for pc in _PAIR_CONST:
        if pc.config is config and pc.const_a is ca and pc.const_b is cb:
            return pc
    cam_a, cam_b = rig_a.camera, rig_b.camera
    l_range = distance_range(rig_a, rig_b, config)
    pc = _PairConst(
        ca,
        cb,
        config,
        l_range,
        0.25 * (cam_a.fx + cam_a.fy + cam_b.fx + cam_b.fy),
        image_limits(cam_a, cb.baseline, l_range, config),
        image_limits(cam_b, ca.baseline, l_range, config),
    )
    _PAIR_CONST.insert(0, pc)
    del _PAIR_CONST[_PAIR_CONST_SIZE:]
    return pc


# ------------------------------------------------------------------ two blobs in each image
def _choose_two_two(
    blobs_a: Blobs,
    blobs_b: Blobs,
    rig_a: Rig,
    rig_b: Rig,
    config: DetectorConfig,
    prior: LedSelection | None,
) -> LedSelection | None:
    """:func:`_choose_general` when each image holds exactly two blobs (the common case), on Python
    floats: one LED set, its four labelings solved by the one-pose closed form
    (:func:`markercl.solver.closed_form_one`'s kernel), the same tests in the same order.

    The same choice, status, labels and fields as :func:`_choose_general` (poses, scores and rays
    to rounding: the rays come from :meth:`markercl.camera.Camera.rays_from_few_pixels`, the closed
    form from the scalar kernel). Returns ``None`` where the answer is not an LED choice (a ray
    outside the invertible image, the pair excluded by a hard rule, no consistent labeling, a pose
    at an implausible distance, degenerate input the scalar kernel cannot divide through): the
    general path then says why, with its full detail.
    """
    pc = _pair_const(rig_a, rig_b, config)
    l_min, l_max = pc.l_range
    order, rays, sig = [], [], []  # per image: blob indices in _candidates' order, rays by blob, sigmas
    ratio_max = 2.0 * math.log(config.flux_ratio_max)
    max_spot = config.max_spot_sigma_px
    cos_fore = math.cos(math.radians(MAX_FORESHORTENING_DEG))
    for blobs, cam, baseline in (
        (blobs_a, rig_a.camera, pc.const_b.baseline),
        (blobs_b, rig_b.camera, pc.const_a.baseline),
    ):
        (f0, f1), (s0, s1), (e0, e1) = blobs.flux.tolist(), blobs.saturated.tolist(), blobs.at_edge.tolist()
        sp0, sp1 = blobs.sigma_px.tolist()
        uv = blobs.uv.tolist()
        # _unary and _candidates' key (Blobs.elongation: major / max(minor, 1e-12))
        k0 = math.log(max(f0, 1e-300)) + (
            (0.0 if s0 else -0.5 * math.log(max(sp0[0] / max(sp0[1], 1e-12), 1.0)) ** 2) - 4.0 * e0
        )
        k1 = math.log(max(f1, 1e-300)) + (
            (0.0 if s1 else -0.5 * math.log(max(sp1[0] / max(sp1[1], 1e-12), 1.0)) ** 2) - 4.0 * e1
        )
        if not (math.isfinite(k0) and math.isfinite(k1)):
            return None
        w0 = (sp0[1] if s0 else sp0[0]) > max_spot
        w1 = (sp1[1] if s1 else sp1[0]) > max_spot
        if w0 > w1 or (w0 == w1 and k1 > k0):  # np.lexsort((-key, wide))
            i, j, fi, fj, spi, spj = 1, 0, f1, f0, sp1, sp0
        else:
            i, j, fi, fj, spi, spj = 0, 1, f0, f1, sp0, sp1
        r = cam.rays_from_few_pixels([uv[i], uv[j]]).tolist()
        (x0, y0, z0), (x1, y1, z1) = r
        if not math.isfinite(x0 + y0 + z0 + x1 + y1 + z1):
            return None
        # _pairs' hard rules for the one pair (i, j)
        ang = math.acos(min(max(x0 * x1 + y0 * y1 + z0 * z1, -1.0), 1.0))
        a_max = 2.0 * math.atan(baseline / (2.0 * l_min))
        a_min = baseline * cos_fore / l_max
        du, dv = uv[i][0] - uv[j][0], uv[i][1] - uv[j][1]
        sep = math.sqrt(du * du + dv * dv)
        lr = math.log(max(fi, 1e-300) / max(fj, 1e-300))
        if not (sep >= MIN_SEPARATION_PX and sep >= spi[0] + spj[0] and abs(lr) <= ratio_max and a_min <= ang <= a_max):
            return None
        order.append((i, j))
        rays.append({i: r[0], j: r[1]})
        cv0, cv1 = blobs.cov.tolist()
        sig.append((math.sqrt(0.5 * (cv0[0][0] + cv0[1][1])), math.sqrt(0.5 * (cv1[0][0] + cv1[1][1]))))  # Blobs.sigma
    pa, pb = order
    f_mean = pc.f_mean
    sa2 = [min(x, MAX_BLOB_SIGMA_PX) ** 2 for x in sig[0]]
    sb2 = [min(x, MAX_BLOB_SIGMA_PX) ** 2 for x in sig[1]]
    sig2 = 0.25 * (sa2[0] + sa2[1]) + 0.25 * (sb2[0] + sb2[1]) + config.consistency_sigma_px**2
    lo, hi = l_min / (1.0 + RANGE_SLACK), l_max * (1.0 + RANGE_SLACK)
    labels = [((pa[::-1] if sa else pa), (pb[::-1] if sb else pb)) for sa, sb in LABELINGS]
    # the four labelings in one call (compiled when numba is installed, else row by row: the same numbers)
    cf = _closed_form_rows(
        [[rays[0][ia[0]], rays[0][ia[1]]] for ia, _ in labels],
        [[rays[1][ib[0]], rays[1][ib[1]]] for _, ib in labels],
        pc,
    )
    if cf is None:
        return None
    score, chi2, r11, R_all = [], [], [], []
    for v in cf.rows:  # a packed row (_PackedRows): the status code, then the best candidate at 3
        sc = math.inf
        if v[0] == 0.0 or v[0] == 1.0:  # ok, ill_conditioned: a pose (closed_form's R_ab/t_ab are NaN otherwise)
            R = v[3:12]
            R_all.append(R)
            r11.append(R[4] if math.isfinite(sum(R)) else -math.inf)  # identify._r11
            dist = math.sqrt(v[12] * v[12] + v[13] * v[13] + v[14] * v[14])
            if math.isfinite(v[18]) and lo <= dist <= hi:  # outside the plausible range: no choice
                sc = v[18]
        else:
            R_all.append((math.nan,) * 9)
            r11.append(-math.inf)
        score.append(sc)
        chi2.append(4.0 * (sc * f_mean) ** 2 / sig2)
    if not min(chi2) <= config.chi2_max:
        return None  # inconsistent, or no plausible pose: the general path's detail
    decision = _identify_two(chi2, r11, R_all, labels, blobs_a, blobs_b, config, prior)
    k = decision.labeling
    if not chi2[k] <= config.chi2_max:
        return None
    (ia, ib) = labels[k]
    i_a, i_b = np.array(ia, dtype=np.int64), np.array(ib, dtype=np.int64)
    cf = cf.take(k)
    return LedSelection(
        status="ambiguous" if decision.ambiguous else "ok",
        detail=decision.detail,
        uv_a=blobs_a.uv[i_a],
        uv_b=blobs_b.uv[i_b],
        sigma_a=np.array([sig[0][x] for x in ia]),
        sigma_b=np.array([sig[1][x] for x in ib]),
        cov_a=blobs_a.cov[i_a],
        cov_b=blobs_b.cov[i_b],
        index_a=i_a,
        index_b=i_b,
        labels_by=decision.labels_by,
        margin=math.inf,
        label_margin=float(decision.margin),
        chi2=chi2[k],
        residual_px=score[k] * f_mean,
        R_ab=cf.R_ab[0].copy(),
        t_ab=cf.t_ab[0].copy(),
        n_candidates=(2, 2),
        n_hypotheses=4,
        rays_a=np.array([rays[0][x] for x in ia]),
        rays_b=np.array([rays[1][x] for x in ib]),
        closed_form=cf,
    )


def _identify_two(chi2, r11, R_all, labels, blobs_a, blobs_b, config, prior) -> LabelDecision:
    """:func:`_identify` of the one LED set of :func:`_choose_two_two`: ``chi2`` and ``r11``
    (:func:`markercl.detect.identify._r11`) 4 floats, ``R_all`` the 4 poses (9 floats each),
    ``labels`` per labeling the blob indices ``([L, R] in A, [L, R] in B)``."""
    from markercl.detect.identify import _decide

    color = config.led_colors is not None and blobs_a.color_bgr is not None and blobs_b.color_bgr is not None
    temporal = prior is not None and getattr(prior, "status", "") == "ok" and "temporal" in config.identify
    if color or temporal:  # the rarer rules: the general path's arrays
        idx = np.array(labels, dtype=np.int64)  # (4 labelings, A/B, L/R)
        poses = _Poses(np.array(R_all).reshape(4, 3, 3))
        return _identify(0, np.array([chi2]), poses, idx[None, :, 0], idx[None, :, 1], blobs_a, blobs_b, config, prior)
    return _decide(
        chi2,
        r11,
        config.identify,
        chi2_max=config.chi2_max,
        min_margin=config.min_margin,
        upright_margin=config.upright_margin,
        max_motion_fraction=config.max_motion_fraction,
    )


@dataclass(frozen=True)
class _Poses:
    """The ``R_ab`` of the four labelings, where :func:`_identify` reads a closed form's."""

    R_ab: np.ndarray
