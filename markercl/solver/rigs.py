"""Rig geometry as the solvers use it: LED positions and the derived lengths.

:class:`RigGeometry` is what :class:`markercl.rig.Rig` says about the LEDs,
in arrays, so that one call can also solve N problems whose rigs differ (the
Section 6 study gives every configuration its own camera offset). Shapes: a
rig shared by the whole batch has batch size 1 and broadcasts.

Convention (``docs/conventions.md``): the rig frame is the camera's OpenCV
frame; ``L``, ``R`` are the LEDs in metres; ``u`` the unit rod axis from
``L`` to ``R``; ``F`` the foot point (the point of the L-R line nearest the
camera centre); ``d_L``, ``d_R`` the signed distances ``L -> F`` and
``F -> R`` along ``u``; ``S = C - F = -F`` the camera offset from the rod
(Section 6's ``S_i``). ``L = F - d_L u`` and ``R = F + d_R u``.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from markercl.solver import _vec as V

if TYPE_CHECKING:
    from markercl.rig import Rig

__all__ = ["RigGeometry", "as_geometry"]


@dataclass(frozen=True, eq=False)
class RigGeometry:
    """LED geometry of one rig, or of one rig per problem.

    Build it with :meth:`from_rig` or :meth:`from_markers`. Attributes are
    component arrays (``(3, M)`` vectors, ``(M,)`` scalars, ``M`` = 1 or the
    batch size) for the solvers' inner loops; :attr:`L_m`, :attr:`R_m` give
    the batch-first ``(M, 3)`` markers back.
    """

    L: np.ndarray  # (3, M)
    R: np.ndarray  # (3, M)
    u: np.ndarray  # (3, M) unit rod axis L -> R
    F: np.ndarray  # (3, M) foot point
    S: np.ndarray  # (3, M) offset C - F
    d: np.ndarray  # (M,) baseline
    d_L: np.ndarray  # (M,)
    d_R: np.ndarray  # (M,)
    collinear: bool  # every camera of the batch on its L-R line (|S| <= 1e-12 d)

    @property
    def size(self) -> int:
        """``M``: 1 for a rig shared by the batch, else the batch size."""
        return int(self.d.shape[0])

    @property
    def L_m(self) -> np.ndarray:
        """(M, 3) the ``L`` LEDs, batch first."""
        return V.aos(self.L)

    @property
    def R_m(self) -> np.ndarray:
        """(M, 3) the ``R`` LEDs, batch first."""
        return V.aos(self.R)

    @classmethod
    def from_markers(cls, L: ArrayLike, R: ArrayLike) -> RigGeometry:
        """The geometry of rigs with given LED positions.

        Args:
            L, R: (3,) or (M, 3) LED positions each, metres, camera frame.

        Returns:
            The geometry, batch size M (1 for (3,) inputs).

        Raises:
            ValueError: wrong shapes, non-finite positions, or ``L`` and ``R`` within 1e-9 m.
        """
        L = np.atleast_2d(np.asarray(L, dtype=np.float64))
        R = np.atleast_2d(np.asarray(R, dtype=np.float64))
        if L.shape[-1] != 3 or R.shape[-1] != 3 or L.ndim != 2 or R.ndim != 2:
            raise ValueError(f"L and R must be (3,) or (M, 3); got {L.shape} and {R.shape}")
        L, R = np.broadcast_arrays(L, R)
        if not (np.all(np.isfinite(L)) and np.all(np.isfinite(R))):
            raise ValueError("L and R must be finite")
        Lc, Rc = V.soa(L), V.soa(R)
        d = V.norm(Rc - Lc)
        if np.any(d <= 1e-9):
            raise ValueError("L and R coincide: a rig needs two distinct LEDs")
        u = (Rc - Lc) / d
        F = Lc - V.dot(Lc, u) * u
        S = -F
        d_L = V.dot(F - Lc, u)
        d_R = V.dot(Rc - F, u)
        collinear = bool(np.all(V.norm(S) <= 1e-12 * d))
        if collinear:
            S = np.zeros_like(S)
        return cls(L=Lc, R=Rc, u=u, F=F, S=S, d=d, d_L=d_L, d_R=d_R, collinear=collinear)

    @classmethod
    def from_rig(cls, rig: Rig) -> RigGeometry:
        """The geometry of a :class:`markercl.rig.Rig`, batch size 1 (cached per rig object: rigs are immutable)."""
        try:
            return _CACHE[rig]
        except (KeyError, TypeError):
            pass
        g = cls.from_markers(rig.L, rig.R)
        try:
            _CACHE[rig] = g
        except TypeError:  # not weak-referenceable: no cache
            pass
        return g

    def take(self, idx: ArrayLike | slice) -> RigGeometry:
        """The geometry of some batch rows (itself for a shared rig).

        Args:
            idx: an index array, boolean mask or slice of the batch axis.
        """
        if self.size == 1:
            return self
        return RigGeometry(
            L=self.L[:, idx],
            R=self.R[:, idx],
            u=self.u[:, idx],
            F=self.F[:, idx],
            S=self.S[:, idx],
            d=self.d[idx],
            d_L=self.d_L[idx],
            d_R=self.d_R[idx],
            collinear=self.collinear,
        )


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def as_geometry(rig: Rig | RigGeometry, n: int, name: str) -> RigGeometry:
    """A :class:`RigGeometry` from a ``Rig`` or ``RigGeometry``, checked against a batch size.

    Args:
        rig: the rig or its geometry.
        n: the batch size it must serve (geometry size 1 or ``n``).
        name: the argument's name, for the error message.

    Raises:
        ValueError: the geometry holds another number of rigs.
    """
    g = rig if isinstance(rig, RigGeometry) else RigGeometry.from_rig(rig)
    if g.size not in (1, n):
        raise ValueError(f"{name}: geometry for {g.size} problems, but the batch has {n}")
    return g
