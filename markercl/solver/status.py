"""Per-pose status strings of the mutual-bearing solvers.

Every row of a batch gets exactly one status. Rows whose status is in
:data:`FINITE_POSE` carry a finite pose; all others carry NaN poses, so a NaN
pose never comes with ``"ok"`` and an ``"ok"`` pose is never NaN.
"""

from __future__ import annotations

__all__ = ["STATUSES", "FINITE_POSE", "OK"]

OK = "ok"

#: status -> meaning (also the table in ``docs/solver.md``)
STATUSES: dict[str, str] = {
    "ok": "a pose; every check passed",
    "ill_conditioned": "a pose, but the geometry makes it unreliable: B seen almost along A's rod "
    "(sharp beta, |beta| above max_beta) in the closed form, or, after refinement, a "
    "predicted position std above max_rel_sigma of the range",
    "not_converged": "a pose (the last refinement iterate), but the refinement did not meet its "
    "tolerance within max_iter iterations",
    "inconsistent": "a pose (the best fit), but the four LED observations do not fit one pose: RMS "
    "residual above max_residual_px (wrong LED or L/R labels, wrong rig geometry or "
    "calibration, unsynchronised images)",
    "invalid_input": "no pose: a pixel or ray is not finite (e.g. outside the part of the image the "
    "camera model can invert), or a given centroid lies outside the image",
    "degenerate": "no pose: the two LED images of one camera (nearly) coincide (angle between the rays "
    "below min_separation), so the pair does not determine a pose",
    "behind_camera": "no pose: every candidate puts an LED behind a camera (along the opposite of its measured ray)",
    "no_solution": "no pose: the distance equation has no positive root, or the exact camera-point "
    "iteration did not converge, for every candidate",
}

#: statuses whose rows carry a finite pose
FINITE_POSE = frozenset({"ok", "ill_conditioned", "not_converged", "inconsistent"})
