"""Why each blob of a frame pair was taken or left: the report behind ``markercl detect --explain``.

:func:`explain_pair` runs :func:`~markercl.detect.detect_pair` on one pair of
images and lists, for each image, the limits the rigs allow there, every
accepted blob (centroid, sigma, flux, spread, saturated), every rejected
candidate with the reason and the number that decided it (what to change:
``--threshold``, ``--distance-range``, the exposure), and the choice.
"""

from __future__ import annotations

import numpy as np

from markercl.detect.config import DetectorConfig
from markercl.detect.limits import distance_range, image_limits
from markercl.detect.pair import PairDetection, detect_pair
from markercl.rig import Rig

__all__ = ["explain_pair", "explain_lines"]

MAX_SMALL_LISTED = 10  # more components too small than this are counted, not listed


def explain_pair(
    image_a: np.ndarray, image_b: np.ndarray, rig_a: Rig, rig_b: Rig, config: DetectorConfig = DetectorConfig()
) -> tuple[PairDetection, list[str]]:
    """Detect one frame pair and say why each blob was taken or left.

    Args:
        image_a: rig A's image (it shows B's LEDs).
        image_b: rig B's image (it shows A's LEDs).
        rig_a, rig_b: the rigs.
        config: the detection options.

    Returns:
        ``(detection, lines)``: the :class:`~markercl.detect.pair.PairDetection` and the report's lines.
    """
    det = detect_pair(image_a, image_b, rig_a, rig_b, config)
    return det, explain_lines(det, rig_a, rig_b, config)


def explain_lines(det: PairDetection, rig_a: Rig, rig_b: Rig, config: DetectorConfig = DetectorConfig()) -> list[str]:
    """The report of :func:`explain_pair` for a detection already made (one line each).

    Args:
        det: the pair's detection.
        rig_a, rig_b: the rigs.
        config: the detection options it was made with.

    Returns:
        the lines, without newlines.
    """
    l_range = distance_range(rig_a, rig_b, config)
    out = [
        f"distance range: {l_range[0]:.3g}-{l_range[1]:.3g} m"
        + (" (--distance-range)" if config.distance_range_m is not None else " (the widest the rigs allow)")
    ]
    sel = det.selection
    for which, blobs, cam, other, chosen in (
        ("A", det.blobs_a, rig_a.camera, rig_b, sel.index_a),
        ("B", det.blobs_b, rig_b.camera, rig_a, sel.index_b),
    ):
        lim = image_limits(cam, other.baseline, l_range, config)
        st = blobs.stats
        out.append(f"image {which} (shows {'B' if which == 'A' else 'A'}'s LEDs):")
        if st is not None:
            out.append(
                f"  background {st.background:.4g}, noise {st.noise:.3g}, threshold {st.threshold:.4g}, "
                f"saturation {st.saturation_level:.4g}"
            )
        out.append(
            f"  LEDs allowed: spread up to {lim.max_sigma_px:.3g} px, {lim.max_extent_px} px across, "
            f"{lim.separation_px[0]:.3g}-{lim.separation_px[1]:.4g} px apart"
        )
        out.append(f"  {len(blobs)} blob(s):")
        for k in range(len(blobs)):
            mark = ""
            if k in np.asarray(chosen).tolist():
                mark = "  <- " + "LR"[int(np.flatnonzero(np.asarray(chosen) == k)[0])]
            out.append(
                f"    #{k} ({blobs.uv[k, 0]:.2f}, {blobs.uv[k, 1]:.2f}) sigma {blobs.sigma[k]:.3f} px, flux "
                f"{blobs.flux[k]:.4g}, spread {blobs.sigma_px[k, 0]:.2f} x {blobs.sigma_px[k, 1]:.2f} px"
                + (", saturated" if blobs.saturated[k] else "")
                + (", cut by the border" if blobs.at_edge[k] else "")
                + mark
            )
        lines = blobs.rejections()
        noise = sum(1 for r in blobs.rejected_reason if r == "too_small")
        many = noise > MAX_SMALL_LISTED
        shown = [line for line, r in zip(lines, blobs.rejected_reason) if r != "too_small" or not many]
        note = f" ({noise} too small, not listed: noise or hot pixels)" if many else ""
        out.append(f"  {len(lines)} rejected{note}:")
        out.extend(f"    {line}" for line in shown)
    out.append(f"choice: {sel.status}" + (f": {sel.detail}" if sel.detail else ""))
    return out
