"""The rotation family fixed by a pair of mutual bearings, Section IV-C, eqs. 7-21.

Shared by Systems 1, 2 (:mod:`.system1`, :mod:`.system2`) and 5
(:mod:`.system5`). Notation of the paper, all vectors in the robots' initial
frames (``b1`` in {1}, ``b2`` in {2}).

The mutual bearings give ``b1 + C b2 = 0`` (eq. 7), which fixes two of the
three degrees of freedom of ``C``. With the basis (Fig. 3)::

    e1 = -b1,   e2 = (b2 x e1) / |b2 x e1|,   e3 = e1 x e2,   E = [e1 e2 e3]

every solution of eq. 7 is ``C = E Rx(alpha) Ry(beta) Rz(gamma) E^T`` (eq. 9,
written in the basis E; the paper assumes E = I "without loss of
generality"). Eq. 12, ``s_gamma b_2x = 0``, gives ``gamma = 0, beta = beta0``
or ``gamma = pi, beta = pi - beta0`` (eq. 13) with ``c_beta0 = b2.e1``,
``s_beta0 = b2.e3``; eq. 21 shows that the second branch gives the same
rotations as the first. This module therefore works on the first branch,
``C(alpha) = E Rx(alpha) Ry(beta0) E^T`` (:func:`rotation_family`), and keeps
the second (:func:`rotation_euler`) for the test of eq. 21.

Singular configurations, reported and never divided by:

* ``b_2x = 0`` (b1 perpendicular to b2): eq. 12 holds for every gamma, so
  the paper cannot fix gamma. ``beta0 = atan2(b2.e3, b2.e1)`` is still
  defined and, with ``b2 = +-e3``, ``Ry(beta0) Rz(gamma) = Rx(+-gamma)
  Ry(beta0)``: gamma merges into alpha and the family above is still
  complete. The status ``b2x_zero`` is reported and the solutions returned.
* ``b2`` parallel to ``b1`` (``b2 x e1 = 0``): any unit ``e2`` perpendicular
  to ``e1`` parametrises the same family; one is chosen.
* eq. 14 with ``l1 = l2 = 0``: eq. 8 does not involve alpha (``alpha_free``).
* ``Delta^2 < 0`` in eq. 15: no real alpha (``delta_negative``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "MutualBasis",
    "mutual_basis",
    "rotation_family",
    "rotation_euler",
    "solve_alpha_linear",
    "B2X_ZERO_TOL",
    "cross3",
]

#: |b_2x| below which the configuration is reported as the singular b_2x = 0 of eq. 12.
B2X_ZERO_TOL = 1e-9
_PARALLEL_TOL = 1e-12


def cross3(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Cross product of two (3,) vectors (np.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rx(c, s):
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(c, s):
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(c, s):
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class MutualBasis:
    """The basis ``E`` and angle ``beta0`` of eqs. 9-13 for one pair ``(b1, b2)``.

    Attributes: ``E (3, 3)`` (columns e1, e2, e3), ``beta0``, ``b2x`` (= b2.e1),
    ``b2z`` (= b2.e3), ``Ry0 = Ry(beta0)``, ``b2x_zero`` (the singular flag).
    """

    __slots__ = ("E", "beta0", "b2x", "b2z", "Ry0", "b2x_zero", "parallel")

    def __init__(self, E: np.ndarray, beta0: float, b2x: float, b2z: float, parallel: bool):
        self.E = E
        self.beta0 = beta0
        self.b2x = b2x
        self.b2z = b2z
        self.Ry0 = _ry(math.cos(beta0), math.sin(beta0))
        self.b2x_zero = abs(b2x) < B2X_ZERO_TOL
        self.parallel = parallel

    def as_dict(self) -> dict:
        """``E``, ``beta0``, ``b2x``, ``b2z`` by name (for the solvers' ``details``)."""
        return {"E": self.E, "beta0": self.beta0, "b2x": self.b2x, "b2z": self.b2z}


def mutual_basis(b1: ArrayLike, b2: ArrayLike) -> MutualBasis:
    """Eqs. 9-13: ``E = [e1 e2 e3]`` from ``b1`` (frame {1}) and ``b2`` (frame {2}), unit (3,)."""
    e1 = -np.asarray(b1, dtype=np.float64)
    b2 = np.asarray(b2, dtype=np.float64)
    c = cross3(b2, e1)
    n = float(np.linalg.norm(c))
    parallel = n < _PARALLEL_TOL
    if parallel:  # any axis perpendicular to e1 parametrises the same family
        helper = np.array([1.0, 0.0, 0.0]) if abs(e1[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        c = cross3(e1, helper)
        n = float(np.linalg.norm(c))
    e2 = c / n
    e3 = cross3(e1, e2)
    E = np.column_stack([e1, e2, e3])
    b2x = float(b2 @ e1)
    b2z = float(b2 @ e3)
    return MutualBasis(E, math.atan2(b2z, b2x), b2x, b2z, parallel)


def rotation_family(basis: MutualBasis, c_alpha: float, s_alpha: float) -> np.ndarray:
    """``C = E Rx(alpha) Ry(beta0) E^T`` (eq. 9 with gamma = 0, beta = beta0). ``-> (3, 3)``."""
    return basis.E @ _rx(c_alpha, s_alpha) @ basis.Ry0 @ basis.E.T


def rotation_euler(basis: MutualBasis, alpha: float, beta: float, gamma: float) -> np.ndarray:
    """``C = E Rx(alpha) Ry(beta) Rz(gamma) E^T``: eq. 9 for any branch of eq. 13."""
    return (
        basis.E
        @ _rx(math.cos(alpha), math.sin(alpha))
        @ _ry(math.cos(beta), math.sin(beta))
        @ _rz(math.cos(gamma), math.sin(gamma))
        @ basis.E.T
    )


def solve_alpha_linear(basis: MutualBasis, v: ArrayLike, q: ArrayLike, a: float) -> tuple[str, list, dict]:
    """Solve ``v^T C(alpha) q + a = 0`` (eq. 8) for alpha: eqs. 14-16.

    ``v``, ``q``: (3,) vectors (the paper's ``v`` and ``{}^2p_4``); ``a`` scalar.
    Writes eq. 8 as ``l1 c_alpha + l2 s_alpha + l3 = 0`` (eq. 14) and
    intersects that line with the unit circle.

    The paper substitutes ``c_alpha = -(l2 s_alpha + l3) / l1`` (eq. 14),
    which divides by ``l1``; its discriminant is ``Delta^2 = m1^2 - 4 m0 m2
    = 4 l1^2 (l1^2 + l2^2 - l3^2)``. The same two roots (eqs. 15-16) are
    written here without the division::

        (c, s) = (-l1 l3 -+ l2 r, -l2 l3 +- l1 r) / m0,   r = sqrt(m0 - l3^2),  m0 = l1^2 + l2^2

    Returns ``(status, roots, details)``: status ``"ok"``, ``"alpha_free"``
    (``m0 = 0``) or ``"delta_negative"`` (``m0 < l3^2``, i.e. ``Delta^2 < 0``);
    ``roots`` a list of ``(c_alpha, s_alpha)``, two (equal when ``Delta = 0``).
    """
    v1 = basis.E.T @ np.asarray(v, dtype=np.float64)
    q1 = basis.Ry0 @ (basis.E.T @ np.asarray(q, dtype=np.float64))  # the paper's 2p4'
    l1 = v1[1] * q1[1] + v1[2] * q1[2]
    l2 = v1[2] * q1[1] - v1[1] * q1[2]
    l3 = v1[0] * q1[0] + a
    m0 = l1 * l1 + l2 * l2
    details = {
        "l1": l1,
        "l2": l2,
        "l3": l3,
        "m0": m0,
        "m1": 2 * l2 * l3,
        "m2": l3 * l3 - l1 * l1,
        "Delta2": 4 * l1 * l1 * (m0 - l3 * l3),
        "p4_prime": q1,
        "v_E": v1,
    }
    scale = float(np.linalg.norm(v1) * np.linalg.norm(q1))
    if not m0 > (1e-12 * scale) ** 2:
        return "alpha_free", [], details
    disc = m0 - l3 * l3
    # a tangent line (Delta = 0) computed with rounding error: keep the double root
    if disc < 0 and disc >= -8 * np.finfo(float).eps * (m0 + l3 * l3):
        disc = 0.0
    if disc < 0:
        return "delta_negative", [], details
    r = math.sqrt(disc)
    roots = [((-l1 * l3 - l2 * r) / m0, (-l2 * l3 + l1 * r) / m0), ((-l1 * l3 + l2 * r) / m0, (-l2 * l3 - l1 * r) / m0)]
    return "ok", roots, details
