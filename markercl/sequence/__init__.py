"""Sequences: the relative trajectory smoothed over time (``markercl solve --sequence``, docs/sequence.md).

Every image is a measurement at its own time (rig A's and rig B's cameras need not be
synchronised); the unknown is the relative trajectory ``T_ab(t)`` with a constant-velocity motion
model; every LED pixel is used, also when a frame shows fewer than four; a fixed-lag smoother
keeps time and memory per frame bounded.

* :mod:`.model`: the motion prior and the LED pixel model, with their Jacobians;
* :mod:`.gtsam_smoother`: the fixed-lag smoother on GTSAM's iSAM2 (the default; optional
  package ``gtsam``), :mod:`.smoother`: the same on ``scipy.optimize.least_squares`` (sparse
  Jacobian; slower, no extra package);
* :mod:`.noise`: the motion prior's strength from the data;
* :mod:`.stage`: tracks, labels of lone LEDs, the output rows.
"""

from markercl.sequence.smoother import FixedLagSmoother, Observation, SmoothedNode
from markercl.sequence.stage import DEFAULT_MOTION_NOISE, SequenceOptions, SequenceStage, SequenceSummary

__all__ = [
    "SequenceOptions",
    "SequenceStage",
    "SequenceSummary",
    "DEFAULT_MOTION_NOISE",
    "FixedLagSmoother",
    "Observation",
    "SmoothedNode",
]
