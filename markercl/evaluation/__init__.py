"""Evaluation against motion-capture ground truth (``markercl evaluate``, ``docs/evaluation.md``).

The layers: :mod:`.association` (estimates <-> mocap samples in time, clock
offset), :mod:`.alignment` (``T_ab(t) = X M(t) Y``: handeye, umeyama, icp,
none; save/load), :mod:`.metrics` (errors and statistics), :mod:`.plots`
(matplotlib, optional) and :mod:`.pipeline` (the one function that does the
whole job, and the writer of its outputs). Importing this package pulls in
neither OpenCV nor matplotlib; they are imported where used.
"""

from markercl.evaluation.alignment import (
    Alignment,
    fit_handeye,
    fit_icp,
    fit_umeyama,
    identity_alignment,
    load_alignment,
    save_alignment,
    umeyama,
)
from markercl.evaluation.association import Association, TimeOffsetEstimate, associate, estimate_time_offset
from markercl.evaluation.metrics import ErrorStats, error_stats
from markercl.evaluation.pipeline import EvaluationResult, evaluate, evaluate_files, write_evaluation

__all__ = [
    "Alignment",
    "Association",
    "ErrorStats",
    "EvaluationResult",
    "TimeOffsetEstimate",
    "associate",
    "error_stats",
    "estimate_time_offset",
    "evaluate",
    "evaluate_files",
    "fit_handeye",
    "fit_icp",
    "fit_umeyama",
    "identity_alignment",
    "load_alignment",
    "save_alignment",
    "umeyama",
    "write_evaluation",
]
