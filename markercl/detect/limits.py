"""What the other rig's LEDs can look like in one camera's image: sizes, separations, distances.

From the rigs alone (the LED baselines, the cameras' focal lengths and image
sizes) and ``DetectorConfig.distance_range_m``, or the widest range the
geometry allows when it is not given:

* **distances**: at the nearest, both of the other rig's LEDs still fit in
  the image (``f d / diagonal``); at the farthest, its LEDs are still
  ``MIN_SEPARATION_PX`` apart (``f d / MIN_SEPARATION_PX``): LEDs a pixel or
  two apart are one light, whatever the range (:func:`distance_range`);
* **separations** of the two LEDs in an image: at most ``f d / l_min`` (the
  rod across the line of sight at the nearest distance), at least
  ``f d cos(80 deg) / l_max`` (a rod seen almost end-on at the farthest);
* **sizes** of an LED's image: the two LED images are disjoint, so each is
  smaller than the largest separation; a spot's spread (sigma) at most a
  quarter of it (:func:`image_limits`). A lamp is told from an LED by these
  limits and by the choice (two LEDs alike, consistent across the images),
  not by a fixed width.

Convention: pixels of the raw image, metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from markercl.detect.config import DetectorConfig

if TYPE_CHECKING:
    from markercl.camera import Camera
    from markercl.rig import Rig

__all__ = ["ImageLimits", "distance_range", "image_limits", "MIN_SEPARATION_PX", "MAX_FORESHORTENING_DEG"]

MIN_SEPARATION_PX = 2.0  # two blobs closer than this are one light, not the two LEDs of a rig
MAX_FORESHORTENING_DEG = 80.0  # the rod is seen at most this far from across the line of sight
MIN_DISTANCE_M = 1e-3  # the nearest distance when the images' size is not known


@dataclass(frozen=True)
class ImageLimits:
    """The sizes and separations the other rig's two LEDs can have in one image.

    Attributes:
        max_sigma_px: largest spread (standard deviation, px) of an LED's
            image along any direction.
        max_extent_px: most pixels across an LED's blob (its bounding box's
            larger side).
        max_area: most pixels above the threshold in an LED's blob.
        separation_px: ``(min, max)`` image distance of the two LEDs, px.
        distance_range_m: ``(min, max)`` camera-to-camera distance, m.
    """

    max_sigma_px: float
    max_extent_px: int
    max_area: int
    separation_px: tuple[float, float]
    distance_range_m: tuple[float, float]


def _diagonal(camera) -> float:
    size = getattr(camera, "size", None)
    if size is None:
        return math.inf
    return math.hypot(float(size[0]), float(size[1]))


def distance_range(rig_a: Rig, rig_b: Rig, config: DetectorConfig = DetectorConfig()) -> tuple[float, float]:
    """The plausible camera-to-camera distances ``(l_min, l_max)``, metres.

    ``config.distance_range_m`` when given; else the widest range the
    geometry allows: each camera must be able to hold the other rig's two
    LEDs (``l >= f d / diagonal``) and see them at least
    ``MIN_SEPARATION_PX`` apart (``l <= f d / MIN_SEPARATION_PX``), in both
    images at once.

    Args:
        rig_a, rig_b: the rigs (A's camera sees B's baseline, and vice versa).
        config: the detection options.

    Returns:
        ``(l_min, l_max)`` with ``0 < l_min < l_max``.
    """
    if config.distance_range_m is not None:
        return config.distance_range_m
    lo, hi = 0.0, math.inf
    for cam, d in ((rig_a.camera, rig_b.baseline), (rig_b.camera, rig_a.baseline)):
        f = 0.5 * (cam.fx + cam.fy)
        lo = max(lo, f * d / _diagonal(cam))
        hi = min(hi, f * d / MIN_SEPARATION_PX)
    lo = max(lo, MIN_DISTANCE_M)  # a camera without an image size: only the LEDs' separation bounds it
    if not hi > lo:  # a degenerate rig (no baseline): nothing can be said
        return (MIN_DISTANCE_M, 1e6)
    return (lo, hi)


def image_limits(camera: Camera, baseline: float, l_range: tuple[float, float], config: DetectorConfig) -> ImageLimits:
    """The sizes and separations of a rig's LEDs of ``baseline`` in ``camera``'s image, from ``l_range``.

    The configured blob limits (``max_spot_sigma_px``, ``max_extent_px``,
    ``max_area``) are the floor: the rig may allow larger LED images (a
    near rig, a big diffuser), never smaller ones.

    Args:
        camera: the camera that takes the image (``fx``, ``fy``, ``size``).
        baseline: the observed rig's LED baseline, metres.
        l_range: ``(l_min, l_max)`` camera-to-camera distances, metres.
        config: the detection options.

    Returns:
        :class:`ImageLimits`.
    """
    l_min, l_max = l_range
    f = 0.5 * (camera.fx + camera.fy)
    sep_max = min(f * baseline / l_min, _diagonal(camera))
    sep_min = f * baseline * math.cos(math.radians(MAX_FORESHORTENING_DEG)) / l_max
    return ImageLimits(
        max_sigma_px=max(float(config.max_spot_sigma_px), 0.25 * sep_max),
        max_extent_px=int(max(config.max_extent_px, math.ceil(sep_max))),
        max_area=int(max(config.max_area, math.ceil(0.25 * math.pi * sep_max * sep_max))),
        separation_px=(max(sep_min, MIN_SEPARATION_PX), sep_max),
        distance_range_m=(float(l_min), float(l_max)),
    )


def config_limits(config: DetectorConfig) -> ImageLimits:
    """The blob limits of ``config`` alone (:func:`~markercl.detect.detect_blobs` without a rig)."""
    lo, hi = config.distance_range_m if config.distance_range_m is not None else (0.0, math.inf)
    return ImageLimits(
        max_sigma_px=float(config.max_spot_sigma_px),
        max_extent_px=int(config.max_extent_px),
        max_area=int(config.max_area),
        separation_px=(MIN_SEPARATION_PX, math.inf),
        distance_range_m=(lo, hi),
    )
