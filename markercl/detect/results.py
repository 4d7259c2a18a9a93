"""What detection returns: :class:`Blobs`, the candidate LED blobs of one image.

Arrays batch first (``M`` blobs), float64 unless stated; pixels raw, OpenCV
origin at the centre of the top-left pixel (``docs/conventions.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from markercl.detect.roi import Roi
from markercl.detect.stats import ImageStats

__all__ = ["Blobs", "REJECT_REASONS", "hue_from_bgr"]

REJECT_REASONS = (
    "too_small",
    "too_sharp",
    "too_large",
    "too_wide",
    "elongated",
    "compound",
    "fragment",
    "no_signal",
    "too_many",
)


@dataclass(frozen=True, eq=False)
class Blobs:
    """All candidate blobs of one image (``M`` of them), accepted by the filters.

    Attributes:
        uv: ``(M, 2)`` centroids, raw pixels (OpenCV origin, full image even
            when detected in a region of interest).
        cov: ``(M, 2, 2)`` centroid covariance, px^2.
        flux: ``(M,)`` background-subtracted integrated signal, image units
            x pixels (for colour images: in units of the blob's strongest
            channel).
        peak: ``(M,)`` largest background-subtracted pixel value.
        area: ``(M,)`` pixels above the threshold.
        saturated: ``(M,)`` a pixel is at the saturation level.
        at_edge: ``(M,)`` the centroid window was cut by the image (or
            region of interest) border: the centroid may be biased.
        sigma_px: ``(M, 2)`` major and minor standard deviation of the
            intensity distribution, px.
        angle: ``(M,)`` direction of the major axis, radians from ``u``
            towards ``v``.
        background: ``(M,)`` local background level at the centroid.
        bbox: ``(M, 4)`` int ``x0, y0, x1, y1`` half-open bounds of the
            pixels above the threshold.
        color_bgr: ``(M, 3)`` relative colour (maximum 1) for colour images,
            else ``None``.
        stats: the :class:`ImageStats` of the image.
        image_size: ``(width, height)`` of the full image.
        roi: the region searched (``None``: the whole image).
        rejected_uv: ``(K, 2)`` rough positions of rejected candidates.
        rejected_reason: ``K`` reasons (``REJECT_REASONS``).
        rejected_detail: ``K`` lines, each with the number that decided the
            rejection and the limit it was held against (what to change).
    """

    uv: np.ndarray
    cov: np.ndarray
    flux: np.ndarray
    peak: np.ndarray
    area: np.ndarray
    saturated: np.ndarray
    at_edge: np.ndarray
    sigma_px: np.ndarray
    angle: np.ndarray
    background: np.ndarray
    bbox: np.ndarray
    color_bgr: np.ndarray | None
    stats: ImageStats | None
    image_size: tuple
    roi: Roi | None = None
    rejected_uv: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    rejected_reason: tuple = ()
    rejected_detail: tuple = ()

    def __len__(self) -> int:
        return int(self.uv.shape[0])

    @property
    def sigma(self) -> np.ndarray:
        """``(M,)`` isotropic centroid standard deviation ``sqrt(trace(cov) / 2)``, px."""
        return np.sqrt(0.5 * (self.cov[:, 0, 0] + self.cov[:, 1, 1]))

    @property
    def elongation(self) -> np.ndarray:
        """``(M,)`` ratio of major to minor intensity standard deviation (>= 1)."""
        return self.sigma_px[:, 0] / np.maximum(self.sigma_px[:, 1], 1e-12)

    @property
    def hue_deg(self) -> np.ndarray | None:
        """``(M,)`` hue in degrees (0 red, 120 green, 240 blue), or ``None`` for grey images."""
        if self.color_bgr is None:
            return None
        return hue_from_bgr(self.color_bgr)

    def subset(self, index: np.ndarray | list[int]) -> Blobs:
        """The blobs at ``index`` (integer array or boolean mask), same image and rejections."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        kw = {}
        for f in (
            "uv",
            "cov",
            "flux",
            "peak",
            "area",
            "saturated",
            "at_edge",
            "sigma_px",
            "angle",
            "background",
            "bbox",
        ):
            kw[f] = getattr(self, f)[idx]
        kw["color_bgr"] = None if self.color_bgr is None else self.color_bgr[idx]
        return replace(self, **kw)

    @classmethod
    def empty(
        cls,
        image_size: tuple[int, int],
        stats: ImageStats | None = None,
        roi: Roi | None = None,
        rejected_uv: np.ndarray | None = None,
        rejected_reason: tuple = (),
        color: bool = False,
        rejected_detail: tuple = (),
    ) -> Blobs:
        """No blobs (an image without light above the threshold), with the image's statistics."""
        return cls(
            uv=np.zeros((0, 2)),
            cov=np.zeros((0, 2, 2)),
            flux=np.zeros(0),
            peak=np.zeros(0),
            area=np.zeros(0, dtype=np.int64),
            saturated=np.zeros(0, dtype=bool),
            at_edge=np.zeros(0, dtype=bool),
            sigma_px=np.zeros((0, 2)),
            angle=np.zeros(0),
            background=np.zeros(0),
            bbox=np.zeros((0, 4), dtype=np.int64),
            color_bgr=np.zeros((0, 3)) if color else None,
            stats=stats,
            image_size=tuple(image_size),
            roi=roi,
            rejected_uv=np.zeros((0, 2)) if rejected_uv is None else rejected_uv,
            rejected_reason=tuple(rejected_reason),
            rejected_detail=tuple(rejected_detail),
        )

    def rejections(self, near: np.ndarray | None = None, radius_px: float = 50.0) -> list[str]:
        """One line per rejected candidate, ``(u, v) reason: detail``, optionally only those within
        ``radius_px`` of a pixel of ``near`` ``(K, 2)`` (e.g. where the LEDs were expected).

        Args:
            near: pixels ``(K, 2)`` to look around, or ``None`` for all.
            radius_px: the radius around them.

        Returns:
            the lines, in the order the candidates were rejected.
        """
        out = []
        for k, (u, v) in enumerate(self.rejected_uv.tolist()):
            if near is not None:
                pts = np.asarray(near, dtype=np.float64).reshape(-1, 2)
                if not np.any(np.hypot(pts[:, 0] - u, pts[:, 1] - v) <= radius_px):
                    continue
            detail = self.rejected_detail[k] if k < len(self.rejected_detail) else ""
            out.append(f"({u:.1f}, {v:.1f}) {self.rejected_reason[k]}" + (f": {detail}" if detail else ""))
        return out


def hue_from_bgr(bgr: np.ndarray) -> np.ndarray:
    """Hue in degrees ``[0, 360)`` of BGR colours (HSV hue; 0 for greys).

    Args:
        bgr: ``(..., 3)`` BGR colours (any scale).

    Returns:
        ``(...)`` hues, degrees: 0 red, 120 green, 240 blue.
    """
    c = np.asarray(bgr, dtype=np.float64)
    b, g, r = c[..., 0], c[..., 1], c[..., 2]
    mx = c.max(axis=-1)
    mn = c.min(axis=-1)
    d = np.where(mx - mn > 0, mx - mn, 1.0)
    h = np.where(mx == r, ((g - b) / d) % 6.0, np.where(mx == g, (b - r) / d + 2.0, (r - g) / d + 4.0))
    return np.where(mx - mn > 0, 60.0 * h, 0.0) % 360.0
