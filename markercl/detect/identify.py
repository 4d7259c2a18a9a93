"""Which LED is L and which is R: the labelings of one chosen set of four blobs.

Given two blobs in A's image (B's LEDs) and two in B's image (A's LEDs),
there are four labelings ``(A's order, B's order)``. Each gets the
closed-form pose of the mutual-bearing solver and its consistency
(``chi2``, see :mod:`markercl.detect.select`):

* swapping the labels in **one** image gives a geometrically inconsistent
  pair of pairs (the other rig's rod appears turned by 180 degrees in one
  image only): ``chi2`` far above the noise, rejected;
* swapping them in **both** images gives a valid pose turned by about 180
  degrees about the line of sight (exactly valid for rigs with the camera
  midway on the rod; rigs with ``d_L != d_R`` or offset cameras may make it
  inconsistent too, which then decides: ``labels_by = "consistency"``).

Between the remaining (consistent) labelings the rules of
``DetectorConfig.identify`` decide, in order, the first decisive one wins:

``upright`` (default)
    Both rigs stand roughly upright: their cameras' ``y`` axes (down in
    each image) agree, ``R_ab[1, 1] = y_a . (R_ab y_b) > 0``. The
    180-degree twin has ``R_ab[1, 1]`` of the opposite sign (for a
    line of sight near horizontal). Decisive when the two differ by more
    than ``2 * upright_margin`` (default margin ``sin(20 deg)``): a
    relative roll of the rigs within about +-70 degrees; between 70 and
    110 degrees the labels are ``ambiguous``; beyond 110 degrees the rigs
    are not "upright" and the rule gives the wrong labels (use ``color``
    or ``temporal``). For rigs facing each other this is the familiar rule
    "in A's image B's L is the blob on the right (larger ``u``), and in
    B's image A's L is on the right".
``color``
    LEDs of distinct hues (``led_colors``, colour images): the labeling
    whose measured blob colours match the expected ones. Decisive when the
    colour costs differ by more than ``min_margin``.
``temporal``
    Continuity with the previous frame's labelled LEDs (``prior``): the
    labeling with the smallest displacement, decisive when every LED moved
    less than ``max_motion_fraction`` (0.4) of its image separation and
    the other labeling would have moved one by more than
    ``1 - max_motion_fraction``. Continuity only carries labels forward:
    the first frame's labels come from the next rule.

If no rule is decisive the labels are the upright rule's guess and the
status is ``ambiguous``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["LabelDecision", "identify_labels", "LABELINGS", "NAMED_COLORS_BGR", "parse_led_colors"]

#: colour names of ``--led-colors`` (BGR, maximum 1): the LED's dominant hue
NAMED_COLORS_BGR = {
    "white": (1.0, 1.0, 1.0),
    "red": (0.0, 0.0, 1.0),
    "green": (0.0, 1.0, 0.0),
    "blue": (1.0, 0.0, 0.0),
    "yellow": (0.0, 1.0, 1.0),
    "cyan": (1.0, 1.0, 0.0),
    "magenta": (1.0, 0.0, 1.0),
}


def parse_led_colors(spec: str) -> tuple:
    """LED colours ``((A.L, A.R), (B.L, B.R))`` BGR from ``"red,green"`` (L, R of both rigs),
    ``"red,green,blue,yellow"`` (A.L, A.R, B.L, B.R) or ``"distinct"`` (L red, R green); each item a
    name of :data:`NAMED_COLORS_BGR` or ``B/G/R`` numbers.

    Args:
        spec: the colours, comma-separated.

    Returns:
        ``((A.L, A.R), (B.L, B.R))``, each a BGR triple (maximum 1).

    Raises:
        ValueError: an unknown colour or a wrong count (the message says what is accepted).
    """
    items = [x.strip().lower() for x in str(spec).split(",") if x.strip()]
    if items == ["distinct"]:
        items = ["red", "green"]
    if len(items) == 2:
        items = items * 2
    if len(items) != 4:
        raise ValueError(f"expected 2 colours (L,R) or 4 (A.L,A.R,B.L,B.R), got {spec!r}")
    out = []
    for it in items:
        if it in NAMED_COLORS_BGR:
            out.append(NAMED_COLORS_BGR[it])
            continue
        try:
            bgr = tuple(float(v) for v in it.split("/"))
        except ValueError:
            bgr = ()
        if len(bgr) != 3 or min(bgr) < 0 or max(bgr) <= 0:
            raise ValueError(f"unknown colour {it!r}: use {', '.join(NAMED_COLORS_BGR)} or B/G/R numbers")
        out.append(tuple(c / max(bgr) for c in bgr))
    return ((out[0], out[1]), (out[2], out[3]))


#: the four labelings of one LED set: (swap A's pair, swap B's pair)
LABELINGS = ((False, False), (True, False), (False, True), (True, True))


@dataclass(frozen=True)
class LabelDecision:
    """The chosen labeling of one LED set.

    Attributes:
        labeling: index into :data:`LABELINGS`.
        labels_by: ``consistency``, ``upright``, ``color``, ``temporal``,
            or ``none`` (ambiguous).
        ambiguous: no rule was decisive.
        margin: the deciding rule's margin (its own units: chi-square/2 for
            ``consistency``, ``R_ab[1, 1]`` difference for ``upright``,
            log-likelihood for ``color`` and ``temporal``).
        detail: one line for the output.
    """

    labeling: int
    labels_by: str
    ambiguous: bool
    margin: float
    detail: str = ""


def _r11(R_ab) -> list[float]:
    """``R_ab[k][1, 1]`` of each labeling, ``-inf`` where its pose is not finite."""
    return [float(R[1, 1]) if np.all(np.isfinite(R)) else -math.inf for R in R_ab]


def _upright(r11: list[float], cand: list[int], margin: float):
    """The upright rule on ``r11`` (:func:`_r11`), on Python floats: ``np.argsort`` of a few
    elements is stable, as ``sorted`` is."""
    s = [r11[k] for k in cand]
    order = sorted(range(len(s)), key=lambda i: -s[i])
    best = cand[order[0]]
    gap = s[order[0]] - s[order[1]] if len(cand) > 1 else math.inf
    return (
        best,
        gap,
        gap > 2.0 * margin,
        f"R_ab[1,1] = {s[order[0]]:+.3f} vs {s[order[1]]:+.3f}" if len(cand) > 1 else "",
    )


def _color(cost: np.ndarray, cand: list[int], min_margin: float):
    c = np.array([cost[k] for k in cand])
    order = np.argsort(c)
    best = cand[int(order[0])]
    gap = float(c[order[1]] - c[order[0]]) if len(cand) > 1 else math.inf
    return best, gap, gap > min_margin, f"colour cost {c[order[0]]:.2f} vs {c[order[1]]:.2f}" if len(cand) > 1 else ""


def _temporal(disp: np.ndarray, sep: np.ndarray, cand: list[int], frac: float):
    """disp (4, 4): per labeling, displacement (px) of each of the 4 LEDs; sep (4,) their image separation."""
    worst = np.array([np.max(disp[k] / sep) for k in cand])
    order = np.argsort(worst)
    best = cand[int(order[0])]
    ok = worst[order[0]] < frac and (len(cand) == 1 or worst[order[1]] > 1.0 - frac)
    gap = float(worst[order[1]] - worst[order[0]]) if len(cand) > 1 else math.inf
    return (
        best,
        gap,
        bool(ok),
        f"moved {worst[order[0]]:.2f} of the separation (other labels {worst[order[1]]:.2f})" if len(cand) > 1 else "",
    )


def identify_labels(
    chi2: np.ndarray,
    R_ab: np.ndarray,
    rules: tuple,
    *,
    chi2_max: float,
    min_margin: float,
    upright_margin: float,
    color_cost: np.ndarray | None = None,
    displacement: np.ndarray | None = None,
    separation: np.ndarray | None = None,
    max_motion_fraction: float = 0.4,
) -> LabelDecision:
    """Choose among the four labelings of one LED set (module docstring).

    Args:
        chi2: ``(4,)`` consistency of each labeling (:data:`LABELINGS` order).
        R_ab: ``(4, 3, 3)`` each labeling's closed-form pose (NaN if none).
        rules: ``DetectorConfig.identify``.
        color_cost: ``(4,)`` colour mismatch (log-likelihood units), or ``None``.
        displacement: ``(4, 4)`` per labeling the distance (px) of each LED
            (A's L, A's R in B's image ... in the order of ``separation``)
            from the previous frame's, or ``None``.
        separation: ``(4,)`` the image separation (px) that each
            displacement is compared with.
        chi2_max, min_margin, upright_margin, max_motion_fraction: the
            :class:`~markercl.detect.config.DetectorConfig` fields of those
            names.

    Returns:
        :class:`LabelDecision`: the labeling, what decided it, and whether
        it stays ambiguous.
    """
    return _decide(
        [float(c) for c in np.asarray(chi2, dtype=np.float64).tolist()],
        _r11(R_ab),
        rules,
        chi2_max=chi2_max,
        min_margin=min_margin,
        upright_margin=upright_margin,
        color_cost=color_cost,
        displacement=displacement,
        separation=separation,
        max_motion_fraction=max_motion_fraction,
    )


def _decide(
    chi2: list[float],
    r11: list[float],
    rules: tuple,
    *,
    chi2_max: float,
    min_margin: float,
    upright_margin: float,
    color_cost: np.ndarray | None = None,
    displacement: np.ndarray | None = None,
    separation: np.ndarray | None = None,
    max_motion_fraction: float = 0.4,
) -> LabelDecision:
    """:func:`identify_labels` on Python floats: ``chi2`` (4 floats), ``r11`` (:func:`_r11`)."""
    chi2 = [c if math.isfinite(c) else math.inf for c in chi2]
    best_chi2 = min(chi2)
    # labelings about as consistent as the best one (within 2 * min_margin of chi-square)
    cand = [k for k in range(4) if chi2[k] <= best_chi2 + 2.0 * min_margin and chi2[k] <= chi2_max]
    if not cand:
        cand = [chi2.index(best_chi2)]  # np.argmin: the first
    if len(cand) == 1:
        others = sorted(chi2)[1]
        gap = 0.5 * (others - chi2[cand[0]]) if math.isfinite(chi2[cand[0]]) else math.nan
        return LabelDecision(cand[0], "consistency", False, gap, "the other labelings are inconsistent")
    guess = None
    for rule in rules:
        if rule == "upright":
            best, gap, decisive, why = _upright(r11, cand, upright_margin)
        elif rule == "color" and color_cost is not None:
            best, gap, decisive, why = _color(color_cost, cand, min_margin)
        elif rule == "temporal" and displacement is not None and separation is not None:
            best, gap, decisive, why = _temporal(displacement, separation, cand, max_motion_fraction)
        else:
            continue
        if guess is None:
            guess = best
        if decisive:
            return LabelDecision(best, rule, False, gap, why)
    u = _upright(r11, cand, upright_margin)
    if guess is None or "upright" not in rules:
        guess = u[0]
    return LabelDecision(guess, "none", True, 0.0, "no rule decides the L/R labels (" + u[3] + ")")
