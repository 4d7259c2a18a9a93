"""Regions of interest: where to look for the LEDs in the next frame.

A region of interest is a rectangle of pixels, half-open ``[x0, x1) x [y0, y1)``
in integer pixel indices (column ``x`` = ``u``, row ``y`` = ``v``; pixel
``(i, j)`` is centred on ``(u, v) = (j, i)``, ``docs/conventions.md``).

:func:`roi_around` builds one around the LEDs chosen in the previous frame;
:func:`markercl.detect.detect_blobs` accepts it and reports blob coordinates
in the full image. When the ROI holds fewer than two LEDs the caller looks at
the whole frame again (``markercl.detect.detect_with_prior`` does this).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Roi", "roi_around"]


@dataclass(frozen=True)
class Roi:
    """A rectangle of pixels ``[x0, x1) x [y0, y1)`` (integer indices, half-open)."""

    x0: int
    y0: int
    x1: int
    y1: int

    def __post_init__(self):
        for k in ("x0", "y0", "x1", "y1"):
            v = getattr(self, k)
            if isinstance(v, bool) or int(v) != v:
                raise ValueError(f"Roi.{k} must be an integer, got {v!r}")
            object.__setattr__(self, k, int(v))
        if self.x1 <= self.x0 or self.y1 <= self.y0:
            raise ValueError(f"empty Roi {self}")

    @property
    def width(self) -> int:
        """Columns, ``x1 - x0``."""
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        """Rows, ``y1 - y0``."""
        return self.y1 - self.y0

    def clip(self, width: int, height: int) -> Roi | None:
        """This rectangle cut to an image of ``width x height``; ``None`` if nothing is left."""
        x0, y0 = max(self.x0, 0), max(self.y0, 0)
        x1, y1 = min(self.x1, int(width)), min(self.y1, int(height))
        if x1 <= x0 or y1 <= y0:
            return None
        return Roi(x0, y0, x1, y1)

    def contains(self, uv_px: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: pixels ``(N, 2)`` inside the rectangle."""
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
        return (
            (uv[:, 0] >= self.x0 - 0.5)
            & (uv[:, 0] < self.x1 - 0.5)
            & (uv[:, 1] >= self.y0 - 0.5)
            & (uv[:, 1] < self.y1 - 0.5)
        )


def roi_around(
    uv_px: np.ndarray, image_size: tuple[int, int], margin_px: float = 40.0, margin_fraction: float = 0.5
) -> Roi | None:
    """The rectangle around pixels ``(K, 2)`` (NaN rows ignored), grown by a margin.

    The margin is ``max(margin_px, margin_fraction * extent)`` where
    ``extent`` is the larger side of the pixels' bounding box, so that the
    LEDs may move by a fraction of their separation between frames.

    Args:
        uv_px: ``(K, 2)`` pixels (the previous frame's LEDs in one image).
        image_size: ``(width, height)``.
        margin_px: least margin, pixels.
        margin_fraction: margin as a fraction of the pixels' extent, if larger.

    Returns:
        the clipped :class:`Roi`, or ``None`` when no pixel is finite.
    """
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if uv.shape[0] == 0:
        return None
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    m = max(float(margin_px), float(margin_fraction) * float(np.max(hi - lo)))
    w, h = int(image_size[0]), int(image_size[1])
    roi = Roi(
        int(math.floor(lo[0] - m)),
        int(math.floor(lo[1] - m)),
        int(math.ceil(hi[0] + m)) + 1,
        int(math.ceil(hi[1] + m)) + 1,
    )
    return roi.clip(w, h)
