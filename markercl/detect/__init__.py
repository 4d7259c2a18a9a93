"""LED detection: blobs with sub-pixel centroids, the choice of the two LEDs, their L/R labels.

Public API (``docs/detection.md``)::

    detect_blobs(image, config=DetectorConfig(), roi=None) -> Blobs
    Roi, roi_around(uv_px, image_size, margin_px)

This layer talks to OpenCV (imported lazily, inside the functions that use it).
"""

from markercl.detect.blobs import (BACKGROUND_MODELS, CENTROID_METHODS, REJECT_REASONS, Blobs, DetectorConfig,
                                   ImageStats, detect_blobs, image_statistics)
from markercl.detect.roi import Roi, roi_around

__all__ = ["DetectorConfig", "Blobs", "ImageStats", "detect_blobs", "image_statistics", "Roi", "roi_around",
           "CENTROID_METHODS", "BACKGROUND_MODELS", "REJECT_REASONS"]
