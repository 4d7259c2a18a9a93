"""Camera calibration from board images (``markercl calibrate``, ``docs/calibrate.md``).

Layers: :mod:`.boards` (what is printed) -> :mod:`.detect` (corners in one
image) -> :mod:`.fit` (OpenCV calibration and its uncertainty) ->
:mod:`.report` (outliers, coverage, warnings, heat map) ->
:mod:`.calibrate` (the whole job, :func:`calibrate_images`).
"""

from markercl.calibration.boards import BOARD_KINDS, Board
from markercl.calibration.calibrate import MIN_VIEWS, NotEnoughViewsError, calibrate_detections, calibrate_images
from markercl.calibration.detect import BoardDetection, detect_board
from markercl.calibration.fit import CameraFit, FitError, fit_camera
from markercl.calibration.report import (
    CalibrationReport,
    Coverage,
    ImageResult,
    coverage_image,
    format_report,
    write_coverage_png,
)

__all__ = [
    "BOARD_KINDS",
    "Board",
    "BoardDetection",
    "CalibrationReport",
    "CameraFit",
    "Coverage",
    "FitError",
    "ImageResult",
    "MIN_VIEWS",
    "NotEnoughViewsError",
    "calibrate_detections",
    "calibrate_images",
    "coverage_image",
    "detect_board",
    "fit_camera",
    "format_report",
    "write_coverage_png",
]
