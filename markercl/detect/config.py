"""Every option of LED detection, selection and identification: :class:`DetectorConfig`.

One frozen dataclass for the three stages (blobs, the choice of the two LEDs,
their L/R labels), validated on construction, so that a bad option fails
where it is given, naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from typing import Any

__all__ = ["DetectorConfig", "CENTROID_METHODS", "BACKGROUND_MODELS", "IDENTIFY_RULES"]

CENTROID_METHODS = ("windowed", "weighted", "binary", "contour")
BACKGROUND_MODELS = ("auto", "constant", "plane")
IDENTIFY_RULES = ("upright", "temporal", "color")


@dataclass(frozen=True)
class DetectorConfig:
    """Every option of LED detection, selection and identification.

    Detection of blobs (:func:`markercl.detect.detect_blobs`):

    Attributes:
        threshold: fixed threshold in the image's own units (grey levels:
            0-255 for 8 bit, 0-65535 for 16 bit, 0-1 for float images);
            ``None`` (default) sets it from the histogram as
            ``background + max(k_sigma * noise, min_contrast * full_scale)``.
        k_sigma: automatic threshold, multiple of the background noise.
        min_contrast: automatic threshold, least contrast above the
            background, as a fraction of full scale.
        bit_depth: significant bits of the pixels (e.g. 12 for a 12-bit
            sensor stored in 16-bit files); ``None`` infers it: 8 for
            ``uint8``, the smallest of 10, 12, 14, 16 bits that holds the
            image's maximum for ``uint16``, 1.0 full scale for float images.
        saturation_level: pixel value at or above which a pixel counts as
            saturated (image units); ``None``: the full scale.
        block: block size (pixels) of the coarse pass.
        min_area: least number of pixels above the threshold (1-pixel
            blobs are hot pixels or noise).
        max_area: most pixels above the threshold.
        max_extent_px: most pixels across (the larger bounding-box side).
        max_elongation: largest ratio of the major to the minor standard
            deviation of the intensity distribution (not applied to
            saturated spots, which bloom along the columns); ``None`` (the
            default): no limit (a motion streak is an elongated LED; the
            choice tells a reflection from it).
        max_spot_sigma_px: largest spread (major standard deviation) of an
            LED spot, and of the minor axis of a saturated one, when
            :func:`~markercl.detect.detect_blobs` is called without a rig;
            :func:`~markercl.detect.detect_pair` allows what the rigs allow
            (:mod:`markercl.detect.limits`), at least this. Wider blobs are
            rejected and searched for sharp spots (an LED in front of a
            lamp).
        hot_pixel_fraction: a blob whose two brightest pixels hold more
            than this fraction of the light of the 3 x 3 pixels around its
            peak is a hot pixel (or two): a spot of sigma 0.5 px has 0.62
            there, one of 1 px 0.35.
        min_snr: least signal-to-noise ratio of a blob's flux in its centroid
            window (``flux / (noise sqrt(pixels))``).
        min_window_px: smallest half-size of the (square) centroid window.
        window_sigmas: the centroid window's half-size is at least this many
            standard deviations of the spot (estimated from its area above
            the threshold and its peak) and at least the component's
            half-extent.
        centroid: ``windowed`` (default; Gaussian-windowed intensity-
            weighted centroid), ``weighted`` (the plain background-subtracted
            intensity-weighted centroid), or for comparison ``binary`` (mean
            of the pixels above the threshold) or ``contour`` (moments of the
            component's outer contour polygon).
        background: local background model: ``auto`` (a plane where the
            window's border shows a significant gradient, else a
            constant), ``constant`` or ``plane``.
        full_well_e: electrons at full scale, for the shot-noise term of the
            per-blob covariance (``0`` or ``None``: no shot noise).
        min_sigma_px: floor of the per-blob centroid standard deviation
            (model error: pixel response, residual blur asymmetry).
        saturated_inflation: covariance factor for saturated spots.
        max_blobs: keep at most this many blobs (the largest flux first).

    Choice of the two LEDs (:func:`markercl.detect.choose_leds`):

    Attributes:
        distance_range_m: plausible camera-to-camera distances
            ``(min, max)`` (metres): they bound the image separation and size
            of the two LEDs of a rig, and a choice implying a distance
            outside them is not ``ok``. ``None`` (the default): the widest
            range the geometry allows (:func:`markercl.detect.limits.distance_range`).
        flux_ratio_max: largest plausible flux ratio between the two LEDs of
            one rig (soft: a penalty beyond it).
        max_candidates: candidate blobs per image that enter the pairing
            (the most LED-like first).
        max_pairs: candidate pairs per image tried against the other image.
        consistency_sigma_px: accuracy (pixels) of the geometry itself in the
            consistency test: calibration, rig measurements, synchronisation;
            added in quadrature to the blobs' own sigmas.
        chi2_max: consistency test: largest chi-square of a geometrically
            consistent hypothesis (``4 (score f / sigma)^2``, the closed
            form's RMS ray residual ``score`` over the four rays in pixels
            and in units of the combined sigma; about 2 degrees of freedom).
        min_margin: smallest score margin (log-likelihood units) between the
            best and the second-best hypothesis for the choice to be
            ``ok``; below it the status is ``ambiguous``.

    Identification of L and R (:mod:`markercl.detect.identify`):

    Attributes:
        identify: ordered rules: ``upright`` (default: the two rigs' image
            ``y`` axes agree, ``R_ab[1, 1] > 0``), ``temporal`` (continuity
            with the previous frame's labels), ``color`` (LED hues; needs
            ``led_colors``).
        upright_margin: ``upright`` is decisive only when the two
            consistent labelings' ``R_ab[1, 1]`` differ by more than twice
            this (``sin(20 deg)`` by default: a relative roll of the rigs
            within about +-70 degrees).
        led_colors: expected BGR colour of each rig's LEDs,
            ``((A.L, A.R), (B.L, B.R))``, each a BGR triple (maximum 1), for
            the ``color`` rule; ``None``: not used.
        max_motion_fraction: ``temporal``: continuity decides when every
            LED moved by less than this fraction of the LEDs' image separation
            since the prior and the swapped labels would have moved one by
            more than ``1 - max_motion_fraction`` (the two cannot be confused
            below 0.5).
        use_roi: with a prior, look first in a region around the previous
            LEDs (:func:`markercl.detect.detect_pair`).
        roi_margin_px: margin of that region.
    """

    # detection
    threshold: float | None = None
    k_sigma: float = 6.0
    min_contrast: float = 0.03
    bit_depth: int | None = None
    saturation_level: float | None = None
    block: int = 8
    min_area: int = 2
    max_area: int = 4000
    max_extent_px: int = 120
    max_elongation: float | None = None
    max_spot_sigma_px: float = 6.0
    hot_pixel_fraction: float = 0.8
    min_snr: float = 5.0
    min_window_px: int = 3
    window_sigmas: float = 3.0
    centroid: str = "windowed"
    background: str = "auto"
    full_well_e: float | None = 4000.0
    min_sigma_px: float = 0.01
    saturated_inflation: float = 4.0
    max_blobs: int = 32
    # selection
    distance_range_m: tuple | None = None
    flux_ratio_max: float = 4.0
    max_candidates: int = 8
    max_pairs: int = 8
    consistency_sigma_px: float = 0.5
    chi2_max: float = 25.0
    min_margin: float = 6.0
    # identification
    identify: tuple = ("upright",)
    upright_margin: float = 0.34
    led_colors: tuple | None = None
    max_motion_fraction: float = 0.4
    use_roi: bool = False
    roi_margin_px: float = 40.0

    def __post_init__(self) -> None:
        def pos(name, allow_zero=False):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or (v < 0 if allow_zero else v <= 0)
            ):
                raise ValueError(
                    f"DetectorConfig.{name} must be a {'non-negative' if allow_zero else 'positive'} number, got {v!r}"
                )

        if self.threshold is not None:
            pos("threshold", allow_zero=True)
        for n in (
            "k_sigma",
            "window_sigmas",
            "hot_pixel_fraction",
            "min_snr",
            "max_spot_sigma_px",
            "saturated_inflation",
            "flux_ratio_max",
            "chi2_max",
            "max_motion_fraction",
            "roi_margin_px",
            "consistency_sigma_px",
        ):
            pos(n)
        for n in ("min_contrast", "min_sigma_px", "min_margin", "upright_margin"):
            pos(n, allow_zero=True)
        if self.saturation_level is not None:
            pos("saturation_level")
        if self.full_well_e is not None:
            pos("full_well_e", allow_zero=True)
        for n in (
            "block",
            "min_window_px",
            "min_area",
            "max_area",
            "max_extent_px",
            "max_blobs",
            "max_candidates",
            "max_pairs",
        ):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"DetectorConfig.{n} must be a whole number >= 1, got {v!r}")
        if self.bit_depth is not None and self.bit_depth not in range(1, 33):
            raise ValueError(f"DetectorConfig.bit_depth must be 1..32 or None, got {self.bit_depth!r}")
        if self.centroid not in CENTROID_METHODS:
            raise ValueError(f"DetectorConfig.centroid must be one of {CENTROID_METHODS}, got {self.centroid!r}")
        if self.background not in BACKGROUND_MODELS:
            raise ValueError(f"DetectorConfig.background must be one of {BACKGROUND_MODELS}, got {self.background!r}")
        if self.max_elongation is not None:
            pos("max_elongation")
        if self.distance_range_m is not None:
            lo, hi = self.distance_range_m
            if not (0 < lo < hi):
                raise ValueError(
                    "DetectorConfig.distance_range_m must be (min, max) with 0 < min < max, "
                    f"got {self.distance_range_m!r}"
                )
            object.__setattr__(self, "distance_range_m", (float(lo), float(hi)))
        ident = (self.identify,) if isinstance(self.identify, str) else tuple(self.identify)
        for r in ident:
            if r not in IDENTIFY_RULES:
                raise ValueError(f"DetectorConfig.identify: unknown rule {r!r}; expected some of {IDENTIFY_RULES}")
        object.__setattr__(self, "identify", ident)
        if self.led_colors is not None:
            c = np.asarray(self.led_colors, dtype=np.float64)
            if c.shape != (2, 2, 3) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c.max(axis=2) <= 0):
                raise ValueError(
                    "DetectorConfig.led_colors must be ((A.L, A.R), (B.L, B.R)) BGR triples >= 0, "
                    f"got {self.led_colors!r}"
                )
            object.__setattr__(
                self,
                "led_colors",
                tuple(tuple(tuple(float(x) for x in led) for led in rig) for rig in c / c.max(axis=2, keepdims=True)),
            )
        if "color" in ident and self.led_colors is None:
            raise ValueError("DetectorConfig.identify has 'color' but led_colors is not given")

    def replace(self, **changes: Any) -> DetectorConfig:
        """A copy with ``changes`` (field names and values), validated again."""
        return replace(self, **changes)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The names of all options, in declaration order."""
        return tuple(f.name for f in fields(cls))
