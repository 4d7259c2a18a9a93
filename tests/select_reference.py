"""The general path of the LED choice as it was at 21f9b11, in numpy throughout: the reference that
``tests/test_select_general_fast.py`` compares ``markercl.detect.select._choose_general`` (Python floats,
numpy only for its batched logarithms, arc cosines and einsum) with, bit for bit.

Verbatim but for the module prefix of the names it takes from :mod:`markercl.detect.select`
(``SCALAR_ROWS_MAX`` and ``FEW_PIXELS_MAX`` are read there, so that a test's monkeypatch reaches both).
"""

from __future__ import annotations

import math

import numpy as np

import markercl.detect.select as select
from markercl.detect.config import DetectorConfig
from markercl.detect.identify import LABELINGS
from markercl.detect.limits import MAX_FORESHORTENING_DEG, MIN_SEPARATION_PX
from markercl.detect.results import Blobs
from markercl.rig import Rig


def _unary(blobs: Blobs) -> np.ndarray:
    """(M,) log-likelihood that a blob is an LED, from its own shape (<= 0): mildly against elongated
    unsaturated blobs (a motion streak is an elongated LED; that the two LEDs of a rig are alike is the
    pair's term), strongly against blobs cut by the image border."""
    el = blobs.elongation
    shape = np.where(blobs.saturated, 0.0, -0.5 * np.log(np.maximum(el, 1.0)) ** 2)
    return shape - 4.0 * blobs.at_edge


def _candidates(blobs: Blobs, unary: np.ndarray, k: int, config: DetectorConfig) -> np.ndarray:
    """Indices of the ``k`` most LED-like blobs: compact ones (spread within ``max_spot_sigma_px``) before
    wider ones (a lamp, or a clipped LED very near: the rigs allow them, they must not crowd the compact
    ones out), bright and well-shaped first in each group."""
    key = np.log(np.maximum(blobs.flux, 1e-300)) + unary
    wide = np.where(blobs.saturated, blobs.sigma_px[:, 1], blobs.sigma_px[:, 0]) > config.max_spot_sigma_px
    return np.lexsort((-key, wide))[:k]


def _pairs(
    blobs: Blobs,
    idx: np.ndarray,
    rays: np.ndarray,
    unary: np.ndarray,
    baseline: float,
    l_range: tuple[float, float],
    config: DetectorConfig,
    k: int,
):
    """The best ``k`` unordered pairs of candidates of one image: ``(P, 2)`` blob indices, ``(P,)`` scores,
    and the number of pairs the hard rules excluded (``(too close, too unlike, wrong angle)``).

    Hard rules, each a physical impossibility for the two LEDs of one rig: the two blobs closer than the
    sum of their spreads or than ``MIN_SEPARATION_PX`` (one light: LEDs a pixel apart, a fragment), a
    flux ratio beyond ``flux_ratio_max ** 2`` (the LEDs of a rig are alike; a fragment of a bloomed or
    compressed LED carries a few percent of its light), an angle apart that the other rig's baseline
    cannot subtend from ``l_range``. Soft scores: the flux ratio, the sizes and the elongations alike.
    """
    m = idx.size
    if m < 2:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0), (0, 0, 0)
    ii, jj = np.triu_indices(m, 1)
    bi, bj = idx[ii], idx[jj]
    with np.errstate(invalid="ignore"):
        ang = np.arccos(np.clip(np.einsum("pk,pk->p", rays[ii], rays[jj]), -1.0, 1.0))
    l_min, l_max = l_range
    a_max = 2.0 * math.atan(baseline / (2.0 * l_min))
    a_min = baseline * math.cos(math.radians(MAX_FORESHORTENING_DEG)) / l_max
    sep = np.linalg.norm(blobs.uv[bi] - blobs.uv[bj], axis=1)
    apart = (sep >= MIN_SEPARATION_PX) & (sep >= blobs.sigma_px[bi, 0] + blobs.sigma_px[bj, 0])
    lr = np.log(np.maximum(blobs.flux[bi], 1e-300) / np.maximum(blobs.flux[bj], 1e-300))
    alike = np.abs(lr) <= 2.0 * math.log(config.flux_ratio_max)
    angle_ok = np.isfinite(ang) & (ang <= a_max) & (ang >= a_min)
    ok = apart & alike & angle_ok
    excluded = (int(np.sum(~apart)), int(np.sum(apart & ~alike)), int(np.sum(apart & alike & ~angle_ok)))
    s_flux = math.log(config.flux_ratio_max) / 2.0
    any_sat = blobs.saturated[bi] | blobs.saturated[bj]
    size = np.log(np.maximum(blobs.sigma_px[bi, 0], 1e-3) / np.maximum(blobs.sigma_px[bj, 0], 1e-3))
    el = np.log(np.maximum(blobs.elongation[bi], 1.0) / np.maximum(blobs.elongation[bj], 1.0))
    shape = np.where(any_sat, 0.0, 0.5 * (size / 0.4) ** 2 + 0.5 * (el / 0.35) ** 2)
    score = -0.5 * (lr / s_flux) ** 2 - shape + unary[bi] + unary[bj]
    keep = np.flatnonzero(ok)
    keep = keep[np.argsort(-score[keep], kind="stable")[:k]]
    return np.stack([bi[keep], bj[keep]], axis=1), score[keep], excluded


def choose_general_reference(
    blobs_a: Blobs,
    blobs_b: Blobs,
    rig_a: Rig,
    rig_b: Rig,
    config: DetectorConfig,
    prior: select.LedSelection | None,
) -> select.LedSelection:
    """``select._choose_general`` of 21f9b11 (numpy throughout): the reference of the Python-float path."""
    from markercl.solver import closed_form

    ua, ub = _unary(blobs_a), _unary(blobs_b)
    ca = _candidates(blobs_a, ua, config.max_candidates, config)
    cb = _candidates(blobs_b, ub, config.max_candidates, config)
    pc = select._pair_const(rig_a, rig_b, config)
    l_range = pc.l_range
    rays_a_all = np.full((len(blobs_a), 3), np.nan)
    rays_b_all = np.full((len(blobs_b), 3), np.nan)
    rays_a_all[ca] = select._rays(rig_a.camera, blobs_a.uv[ca])
    rays_b_all[cb] = select._rays(rig_b.camera, blobs_b.uv[cb])
    ca = ca[np.all(np.isfinite(rays_a_all[ca]), axis=1)]
    cb = cb[np.all(np.isfinite(rays_b_all[cb]), axis=1)]
    for c, which in ((ca, "A"), (cb, "B")):
        if c.size < 2:
            return select.LedSelection(
                status="leds_not_found" if c.size == 0 else "one_led",
                n_candidates=(ca.size, cb.size),
                detail=f"{c.size} blob(s) of {which}'s image inside the part of the image the camera model can invert",
            )
    # A's image shows B's rod (baseline of B), B's image shows A's
    pa, sa, xa = _pairs(blobs_a, ca, rays_a_all[ca], ua, rig_b.baseline, l_range, config, config.max_pairs)
    pb, sb, xb = _pairs(blobs_b, cb, rays_b_all[cb], ub, rig_a.baseline, l_range, config, config.max_pairs)
    nc = (int(ca.size), int(cb.size))
    if len(pa) == 0 or len(pb) == 0:
        which, blobs, (close, unlike, angle) = ("A", blobs_a, xa) if len(pa) == 0 else ("B", blobs_b, xb)
        return select.LedSelection(
            status="one_led" if angle == 0 and (close or unlike) else "inconsistent",
            n_candidates=nc,
            detail=f"no two blobs of {which}'s image can be the other rig's two LEDs: {close} pair(s) are one "
            f"light (closer than their spreads or {MIN_SEPARATION_PX:g} px), {unlike} differ more than "
            f"{config.flux_ratio_max**2:g} x in flux, {angle} are not as far apart as its LEDs can be from "
            f"{l_range[0]:.3g}-{l_range[1]:.3g} m" + select._rejected_detail(blobs, which),
        )
    # every (pair in A, pair in B, labeling): rows ordered set-major, labeling-minor
    P, Q = len(pa), len(pb)
    ia = np.repeat(np.arange(P), Q)
    ib = np.tile(np.arange(Q), P)
    idx_a = np.empty((P * Q, 4, 2), dtype=np.int64)  # [set, labeling, L/R] blob indices
    idx_b = np.empty((P * Q, 4, 2), dtype=np.int64)
    for k, (swap_a, swap_b) in enumerate(LABELINGS):
        idx_a[:, k] = pa[ia][:, ::-1] if swap_a else pa[ia]
        idx_b[:, k] = pb[ib][:, ::-1] if swap_b else pb[ib]
    fa = idx_a.reshape(-1, 2)
    fb = idx_b.reshape(-1, 2)
    cf = None
    if len(fa) <= select.SCALAR_ROWS_MAX:
        cf = _closed_form_rows(rays_a_all[fa], rays_b_all[fb], pc)
    if cf is None:
        cf = closed_form(rays_a_all[fa], rays_b_all[fb], rig_a, rig_b)
    score = np.where(np.isfinite(cf.score), cf.score, np.inf)
    has_pose = np.all(np.isfinite(cf.R_ab), axis=(1, 2))
    score = np.where(has_pose, score, np.inf)
    # the distance each pose implies: outside the plausible range (10 % of slack for the noise), not a choice
    dist = np.linalg.norm(cf.t_ab, axis=1)
    plausible = (dist >= l_range[0] / (1.0 + select.RANGE_SLACK)) & (dist <= l_range[1] * (1.0 + select.RANGE_SLACK))
    implausible_best = float(dist[int(np.argmin(score))]) if np.any(np.isfinite(score)) else math.nan
    score = np.where(plausible, score, np.inf)
    f_mean = pc.f_mean
    # the blobs' own sigmas, capped: a vague blob must not make any hypothesis look consistent
    sa2 = np.minimum(blobs_a.sigma, select.MAX_BLOB_SIGMA_PX) ** 2
    sb2 = np.minimum(blobs_b.sigma, select.MAX_BLOB_SIGMA_PX) ** 2
    var_blob = 0.25 * sa2[fa].sum(axis=1) + 0.25 * sb2[fb].sum(axis=1)
    sig2 = var_blob + config.consistency_sigma_px**2
    chi2 = 4.0 * (score * f_mean) ** 2 / sig2
    loglik = -0.5 * chi2 + (sa[ia] + sb[ib]).repeat(4)
    L = loglik.reshape(P * Q, 4)
    chi2_4 = chi2.reshape(P * Q, 4)
    set_best = np.max(L, axis=1)
    order = np.argsort(-set_best, kind="stable")
    s0 = int(order[0])
    margin = float(set_best[s0] - set_best[order[1]]) if order.size > 1 else math.inf
    if not np.isfinite(set_best[s0]):
        margin = math.nan
    decision = select._identify(s0, chi2_4, cf, idx_a, idx_b, blobs_a, blobs_b, config, prior)
    k = decision.labeling
    row = s0 * 4 + k
    i_a, i_b = idx_a[s0, k], idx_b[s0, k]
    best_chi2 = float(chi2_4[s0, k])
    status, detail = "ok", decision.detail
    if not best_chi2 <= config.chi2_max:
        status = "inconsistent"
        if np.isfinite(best_chi2):
            detail = (
                f"best choice of LEDs leaves {score[row] * f_mean:.3g} px RMS (chi2 {best_chi2:.3g} > "
                f"{config.chi2_max:g})"
                + select._rejected_detail(blobs_a, "A", 2)
                + select._rejected_detail(blobs_b, "B", 2)
            )
        elif not np.any(plausible & has_pose):
            detail = (
                f"every choice of LEDs implies a distance outside {l_range[0]:.3g}-{l_range[1]:.3g} m "
                f"(the most consistent: {implausible_best:.3g} m)"
            )
        else:
            detail = "no choice of LEDs has a mutual-bearing pose"
    elif margin < config.min_margin:
        other = int(order[1])
        status = "ambiguous"
        detail = (
            f"two LED choices fit about equally well (margin {margin:.2f} < {config.min_margin:g}): blobs "
            f"A{pa[s0 // Q].tolist()} B{pb[s0 % Q].tolist()} vs A{pa[other // Q].tolist()} "
            f"B{pb[other % Q].tolist()}"
        )
    elif decision.ambiguous:
        status = "ambiguous"
    got = status in ("ok", "ambiguous")
    return select.LedSelection(
        status=status,
        detail=detail,
        uv_a=blobs_a.uv[i_a] if got else select._NAN22.copy(),
        uv_b=blobs_b.uv[i_b] if got else select._NAN22.copy(),
        sigma_a=blobs_a.sigma[i_a] if got else np.full(2, np.nan),
        sigma_b=blobs_b.sigma[i_b] if got else np.full(2, np.nan),
        cov_a=blobs_a.cov[i_a] if got else np.full((2, 2, 2), np.nan),
        cov_b=blobs_b.cov[i_b] if got else np.full((2, 2, 2), np.nan),
        index_a=i_a.copy() if got else np.full(2, -1),
        index_b=i_b.copy() if got else np.full(2, -1),
        labels_by=decision.labels_by if got else "",
        margin=margin,
        label_margin=float(decision.margin),
        chi2=best_chi2,
        residual_px=float(score[row] * f_mean),
        R_ab=np.array(cf.R_ab[row]) if got else np.full((3, 3), np.nan),
        t_ab=np.array(cf.t_ab[row]) if got else np.full(3, np.nan),
        n_candidates=nc,
        n_hypotheses=int(P * Q * 4),
        rays_a=rays_a_all[i_a] if got else np.full((2, 3), np.nan),
        rays_b=rays_b_all[i_b] if got else np.full((2, 3), np.nan),
        closed_form=cf.take(np.array([row])) if got else None,
    )


class _RowsClosedForm:
    """The fields of a batched :class:`~markercl.solver.ClosedFormResult` that :func:`_choose_general`
    reads (``score``, ``R_ab``, ``t_ab``, ``take`` of one row), from one-pose closed forms."""

    def __init__(self, outs: list):
        from markercl.solver.one import _NAN3, _NAN9

        self.outs = outs
        score, R, t = [], [], []
        for st, _, _, _, cands in outs:
            c = cands[0]
            finite = st in ("ok", "ill_conditioned")  # one._closed_form_result
            score.append(c.score if finite else math.inf)
            R.append(c.R if finite and c.R is not None else _NAN9)
            t.append(c.t if finite and c.t is not None else _NAN3)
        self.score = np.array(score)
        self.R_ab = np.array(R).reshape(-1, 3, 3)
        self.t_ab = np.array(t).reshape(-1, 3)

    def take(self, rows: np.ndarray):
        from markercl.solver.one import _closed_form_result

        (row,) = rows.tolist()
        return _closed_form_result(*self.outs[row])


def _closed_form_rows(rays_a: np.ndarray, rays_b: np.ndarray, pc) -> _RowsClosedForm | None:
    """The exact closed form of each row of ``rays_a``, ``rays_b`` ``(n, 2, 3)`` by the one-pose kernel
    (:func:`markercl.solver.closed_form_one`'s: the batched result to rounding); None where the kernel
    cannot divide through (degenerate rows: the caller's batched call then says what they are)."""
    from markercl.solver import _scalar as S
    from markercl.solver.closedform import MAX_BETA_RAD, MAX_ITER, MIN_SEPARATION_RAD, TOL

    ga, gb = pc.const_a.geometry, pc.const_b.geometry
    try:  # compiled in one call when numba is installed, else row by row: the same numbers
        outs = S.closed_forms(rays_a.tolist(), rays_b.tolist(), ga, gb, MIN_SEPARATION_RAD, MAX_BETA_RAD, MAX_ITER, TOL)
    except (ArithmeticError, ValueError):
        return None
    return _RowsClosedForm(outs)
