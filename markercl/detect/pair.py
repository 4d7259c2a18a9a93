"""One pair of images to labelled LEDs: both detections and the choice, with the optional ROI.

:func:`detect_pair` is the whole detection path of one frame pair. With
``config.use_roi`` and a prior (the previous frame's :class:`LedSelection`
with status ``ok``), each image is first searched only in a region around
the previous LEDs (:func:`~markercl.detect.roi.roi_around`, margin
``roi_margin_px`` or half the LED separation); if that region holds fewer
than two blobs, or the choice is not ``ok``, the whole frames are searched
again, so the ROI can only save time, never lose the LEDs. The blobs of each
image may be as large as the rigs allow there
(:func:`markercl.detect.limits.image_limits`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markercl.detect.blobs import detect_blobs
from markercl.detect.config import DetectorConfig
from markercl.detect.results import Blobs
from markercl.detect.roi import roi_around
from markercl.detect.select import LedSelection, _pair_const, choose_leds
from markercl.rig import Rig

__all__ = ["PairDetection", "detect_pair"]


@dataclass(frozen=True, eq=False)
class PairDetection:
    """Both images' blobs and the chosen LEDs of one frame pair.

    ``used_roi`` says whether the final result came from the regions of
    interest (``False``: the whole frames).
    """

    blobs_a: Blobs
    blobs_b: Blobs
    selection: LedSelection
    used_roi: bool = False

    @property
    def status(self) -> str:
        """The selection's status (``SELECT_STATUSES``)."""
        return self.selection.status


def detect_pair(
    image_a: np.ndarray,
    image_b: np.ndarray,
    rig_a: Rig,
    rig_b: Rig,
    config: DetectorConfig = DetectorConfig(),
    prior: LedSelection | None = None,
) -> PairDetection:
    """Detect, choose and label the LEDs of one pair of images.

    Args:
        image_a: rig A's image (it shows B's LEDs).
        image_b: rig B's image (it shows A's LEDs).
        rig_a, rig_b: the rigs.
        config: :class:`DetectorConfig`.
        prior: the previous frame's selection (temporal rule, ROI).

    Returns:
        :class:`PairDetection`: both images' blobs and the chosen LEDs.
    """
    usable_prior = prior is not None and getattr(prior, "status", "") == "ok"
    # the sizes the other rig's LEDs can have in each image (A's image shows B's LEDs)
    pc = _pair_const(rig_a, rig_b, config)  # distance_range and image_limits, once per rigs and config
    lim_a, lim_b = pc.limits_a, pc.limits_b
    if config.use_roi and usable_prior:
        ha, wa = image_a.shape[:2]
        hb, wb = image_b.shape[:2]
        roi_a = roi_around(prior.uv_a, (wa, ha), config.roi_margin_px)
        roi_b = roi_around(prior.uv_b, (wb, hb), config.roi_margin_px)
        if roi_a is not None and roi_b is not None:
            ba = detect_blobs(image_a, config, roi=roi_a, limits=lim_a)
            bb = detect_blobs(image_b, config, roi=roi_b, limits=lim_b)
            if len(ba) >= 2 and len(bb) >= 2:
                sel = choose_leds(ba, bb, rig_a, rig_b, config, prior=prior)
                if sel.ok:
                    return PairDetection(ba, bb, sel, used_roi=True)
    ba = detect_blobs(image_a, config, limits=lim_a)
    bb = detect_blobs(image_b, config, limits=lim_b)
    sel = choose_leds(ba, bb, rig_a, rig_b, config, prior=prior if usable_prior else None)
    return PairDetection(ba, bb, sel, used_roi=False)
