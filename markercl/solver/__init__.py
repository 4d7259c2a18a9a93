"""Mutual-bearing solvers: the pose of rig B in rig A from four LED observations.

Dugas, Giguere & Rekleitis, "6DoF Cooperative Localization for Mutually
Observing Robots" (Section 3, eqs. 1-18; Section 6, eqs. 19-26), made exact
for any rig, refined on all four observations, batched. Method, derivations,
statuses and measured accuracy/speed: ``docs/solver.md``. Frames:
``docs/conventions.md`` (OpenCV rig frames, ``X_a = R_ab X_b + t_ab``).

Public API::

    closed_form(rays_a, rays_b, rig_a, rig_b, method="exact") -> ClosedFormResult
    solve(uv_a, uv_b, rig_a, rig_b, sigma_px=0.3, refine=True) -> MutualPoseResult
    solve_one(uv_a, uv_b, rig_a, rig_b, ...) -> PoseResult    # one pose: solve(...).row(0), faster
    closed_form_one(rays_a, rays_b, rig_a, rig_b) -> ClosedFormResult  # one pose, batch of 1
    consistency_score(rays_a, rays_b, rig_a, rig_b) -> (N,) radians
    refine(R_ab, t_ab, obs_a, obs_b, geo_a, geo_b, model_a, model_b, w_a, w_b) -> RefineResult
    fisher_information(...), pose_covariance(...)       # Cramer-Rao bound
    closed_form_covariance(uv_a, uv_b, rig_a, rig_b, R_ab, t_ab, sigma)   # the closed form's own
    SOLVERS                                             # registry of the closed forms
    STATUSES                                            # status -> meaning

Everything is pure numpy and vectorised over the batch axis N (float64,
batch first); a single pair is N = 1, and ``solve_one`` / ``closed_form_one``
compute that case on Python floats (``markercl.solver.one``), several times faster.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from numpy.typing import ArrayLike

from markercl.solver.closedform import (
    METHODS,
    N_HYPOTHESES,
    ClosedFormResult,
    Hypotheses,
    closed_form,
    consistency_score,
)
from markercl.solver.crlb import closed_form_covariance, fisher_information, pose_covariance, rms_bounds
from markercl.solver.from_pixels import MutualPoseResult, PoseResult, solve
from markercl.solver.one import closed_form_one, solve_one
from markercl.solver.refinement import BearingModel, CameraModel, RefineResult, refine
from markercl.solver.rigs import RigGeometry
from markercl.solver.status import FINITE_POSE, STATUSES

if TYPE_CHECKING:
    from markercl.rig import Rig

__all__ = [
    "closed_form",
    "solve",
    "solve_one",
    "closed_form_one",
    "consistency_score",
    "refine",
    "fisher_information",
    "pose_covariance",
    "closed_form_covariance",
    "rms_bounds",
    "ClosedFormResult",
    "MutualPoseResult",
    "PoseResult",
    "Hypotheses",
    "RefineResult",
    "RigGeometry",
    "CameraModel",
    "BearingModel",
    "SOLVERS",
    "SolverInfo",
    "STATUSES",
    "FINITE_POSE",
    "METHODS",
    "N_HYPOTHESES",
]


@dataclass(frozen=True)
class SolverInfo:
    """One closed-form solver: what it consumes, what it assumes, where it comes from.

    Attributes:
        name: the ``method`` of :func:`closed_form`.
        solve: ``solve(rays_a, rays_b, rig_a, rig_b, **kw) -> ClosedFormResult``.
        data: the measurements it consumes.
        max_hypotheses: candidates per pose at most.
        exact: noise-free input of any rig is solved to machine precision.
        assumptions: what it assumes of the rigs.
        reference: paper, sections and equations.
    """

    name: str
    solve: Callable[..., ClosedFormResult]
    data: str
    max_hypotheses: int
    exact: bool
    assumptions: str
    reference: str


def _method(name: str) -> Callable[..., ClosedFormResult]:
    def f(rays_a: ArrayLike, rays_b: ArrayLike, rig_a: Rig | RigGeometry, rig_b: Rig | RigGeometry, **kw: Any):
        return closed_form(rays_a, rays_b, rig_a, rig_b, name, **kw)

    f.__name__ = f"closed_form_{name}"
    f.__doc__ = f"``closed_form(..., method={name!r})``."
    return f


SOLVERS: dict[str, SolverInfo] = {
    "exact": SolverInfo(
        "exact",
        _method("exact"),
        "4 rays (2 per camera)",
        N_HYPOTHESES,
        True,
        "none: any camera position relative to its L-R line (offsets, d_L != d_R, beyond an LED)",
        "Dugas et al. Sec. 3 eqs. 1-18 with the general triangle and the exact camera point (docs/solver.md)",
    ),
    "paper": SolverInfo(
        "paper",
        _method("paper"),
        "4 rays (2 per camera)",
        N_HYPOTHESES,
        False,
        "camera on its L-R line; linear interpolation of the camera point (eqs. 1-2)",
        "Dugas et al. Sec. 3 eqs. 1-18 (eq. 8 in the general form)",
    ),
    "paper_eq26": SolverInfo(
        "paper_eq26",
        _method("paper_eq26"),
        "4 rays (2 per camera)",
        N_HYPOTHESES,
        False,
        "as 'paper', first-order correction of camera offsets (best along +n_A)",
        "Dugas et al. Sec. 6 eqs. 19-26 (reading verified in scripts/study_offsets.py)",
    ),
}
