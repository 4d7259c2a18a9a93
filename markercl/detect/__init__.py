"""LED detection: blobs with sub-pixel centroids, the choice of the two LEDs, their L/R labels.

Public API (``docs/detection.md``)::

    detect_blobs(image, config=DetectorConfig(), roi=None) -> Blobs
    choose_leds(blobs_a, blobs_b, rig_a, rig_b, config=DetectorConfig(), prior=None) -> LedSelection
    detect_pair(image_a, image_b, rig_a, rig_b, config=DetectorConfig(), prior=None) -> PairDetection
    detect_dataset(ds, out, config=DetectorConfig(), ...) -> DetectSummary   # markercl detect
    Roi, roi_around(uv_px, image_size, margin_px)

Modules, in the order of the stages: ``config`` (the options), ``stats`` (background, noise,
threshold), ``windows`` (where the bright pixels are), ``segment`` (components and the filters),
``centroid`` with ``background`` and ``moments`` (sub-pixel centroids and covariances), ``results``
(``Blobs``), ``blobs`` (``detect_blobs``, running the stages), then ``select`` and ``identify`` (the
two LEDs and their labels), ``pair`` (both images), ``roi`` and ``run`` (``markercl detect``).

This layer talks to OpenCV (imported lazily, inside the functions that use it).
"""

from markercl.detect.blobs import detect_blobs
from markercl.detect.config import BACKGROUND_MODELS, CENTROID_METHODS, DetectorConfig
from markercl.detect.identify import LABELINGS, NAMED_COLORS_BGR, LabelDecision, identify_labels, parse_led_colors
from markercl.detect.pair import PairDetection, detect_pair
from markercl.detect.results import REJECT_REASONS, Blobs
from markercl.detect.roi import Roi, roi_around
from markercl.detect.run import DETECT_COLUMNS, DetectSummary, detect_dataset
from markercl.detect.select import SELECT_STATUSES, LedSelection, choose_leds
from markercl.detect.stats import ImageStats, image_statistics

__all__ = [
    "DetectorConfig",
    "Blobs",
    "ImageStats",
    "detect_blobs",
    "image_statistics",
    "Roi",
    "roi_around",
    "LedSelection",
    "choose_leds",
    "SELECT_STATUSES",
    "LabelDecision",
    "identify_labels",
    "LABELINGS",
    "parse_led_colors",
    "NAMED_COLORS_BGR",
    "PairDetection",
    "detect_pair",
    "detect_dataset",
    "DetectSummary",
    "DETECT_COLUMNS",
    "CENTROID_METHODS",
    "BACKGROUND_MODELS",
    "REJECT_REASONS",
]
