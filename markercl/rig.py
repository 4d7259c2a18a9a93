"""A rig: one camera and two LED markers, ``L`` and ``R``, on a rod.

Convention (``docs/conventions.md``): the rig frame is its camera's OpenCV
frame (x right, y down, z forward, origin at the centre of projection),
metres. ``L`` is the LED on the rig's own left as seen from behind the camera
looking forward (negative x for a rod along the camera's x axis), ``R`` on its
right.

Dugas et al. (Section 3) place the camera on the L-R line, at ``d_L`` from
``L`` and ``d_R`` from ``R``; Section 6 studies a camera offset from that
line. Here the camera may sit anywhere: the *foot point* ``F`` is the point
of the L-R line nearest the camera centre, ``d_L`` and ``d_R`` are the signed
distances of ``F`` from ``L`` and ``R`` along the rod (both positive when
``F`` lies between the LEDs), and the *offset* ``C - F`` is the vector from
the line to the camera centre (zero for a collinear rig). The paper's
``S_i`` in eqs. 19-25 points the other way, ``S_i = F - C``
(``docs/solver.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markercl.camera import Camera

__all__ = ["Rig"]


@dataclass(frozen=True, eq=False)
class Rig:
    """A rig: one camera and the positions of its two LEDs in the camera frame.

    Attributes:
        name: a label (``"A"``, ``"B"``), for messages and logs.
        camera: the calibrated :class:`~markercl.camera.Camera`.
        L, R: (3,) LED positions in metres, read-only float64 arrays.

    Raises:
        ValueError: ``L`` or ``R`` is not a finite 3-vector, or they coincide.

    Convention:
        The rig frame is the camera's OpenCV frame, metres; ``L`` is the rig's
        own left LED (``docs/conventions.md``, "The rig frame").
    """

    name: str
    camera: Camera
    L: np.ndarray
    R: np.ndarray

    def __post_init__(self) -> None:
        L = np.array(self.L, dtype=np.float64).reshape(-1)
        R = np.array(self.R, dtype=np.float64).reshape(-1)
        if L.shape != (3,) or R.shape != (3,):
            raise ValueError("L and R must be 3-vectors")
        if not (np.all(np.isfinite(L)) and np.all(np.isfinite(R))):
            raise ValueError("L and R must be finite")
        if np.linalg.norm(R - L) <= 1e-9:
            raise ValueError("L and R coincide: the rig needs two distinct LEDs")
        L.setflags(write=False)
        R.setflags(write=False)
        object.__setattr__(self, "L", L)
        object.__setattr__(self, "R", R)

    @property
    def markers(self) -> np.ndarray:
        """``(2, 3)``: rows ``L``, ``R``."""
        return np.stack([self.L, self.R])

    @property
    def baseline(self) -> float:
        """The paper's ``d``: distance between the LEDs (metres)."""
        return float(np.linalg.norm(self.R - self.L))

    @property
    def axis(self) -> np.ndarray:
        """Unit vector from ``L`` to ``R``."""
        return (self.R - self.L) / self.baseline

    @property
    def foot_point(self) -> np.ndarray:
        """Point of the L-R line nearest the camera centre (the origin)."""
        u = self.axis
        return self.L + np.dot(-self.L, u) * u

    @property
    def d_L(self) -> float:
        """Signed distance from ``L`` to the foot point along the rod (the paper's ``d_L``)."""
        return float(np.dot(self.foot_point - self.L, self.axis))

    @property
    def d_R(self) -> float:
        """Signed distance from the foot point to ``R`` along the rod (the paper's ``d_R``)."""
        return float(np.dot(self.R - self.foot_point, self.axis))

    @property
    def offset(self) -> np.ndarray:
        """``C - F``: the camera centre's offset from the L-R line (Section 6's ``S_i`` is its negative)."""
        return -self.foot_point

    @property
    def is_collinear(self) -> bool:
        """True when the camera centre lies on the L-R line (to 1e-9 of the baseline)."""
        return bool(np.linalg.norm(self.offset) <= 1e-9 * self.baseline)

    def __repr__(self) -> str:
        return (
            f"Rig({self.name}: L={self.L.tolist()}, R={self.R.tolist()}, d={self.baseline:.4f} m, "
            f"d_L={self.d_L:.4f}, d_R={self.d_R:.4f}, offset={(np.round(self.offset, 4) + 0.0).tolist()}, "
            f"camera={self.camera!r})"
        )
