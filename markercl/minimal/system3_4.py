"""Systems 3 ``{d12, b1; d34, b3}`` and 4 ``{d12, b1; d34, b4}``: not isolated, a circle of poses.

Table I counts six constraints for both, yet they never have isolated
solutions (found here; the paper defers both to its technical report [24]).
Distance and bearing at one step fix a whole point:

* the first step gives robot 2's starting point in frame {1}: ``p = d12 b1``
  (in frame {2} it is the origin);
* System 3 (``d34``, ``b3`` at the second step): robot 2's second position,
  ``{}^1p_3 + d34 b3`` in frame {1} and ``{}^2p_4`` in frame {2};
* System 4 (``d34``, ``b4``): robot 1's second position, ``{}^1p_3`` in frame
  {1} and ``{}^2p_4 + d34 b4`` in frame {2} (eq. 3 with the bearing of robot 2).

Two points known in both frames leave the rotation about the line through
them free: ``C v = a`` with ``a``, ``v`` known (System 3: ``a = {}^1p_3 +
d34 b3 - p``, ``v = {}^2p_4``; System 4: ``a = {}^1p_3 - p``, ``v = {}^2p_4 +
d34 b4``) holds for ``C = Rot(a, theta) C0`` and every ``theta``, and the six
constraints contain one redundancy, ``|a| = |v|``. The Jacobian of the six
measurement equations has rank 5 at every pose and for all data
(``tests/test_minimal_systems.py`` checks it), so no solver can return an
isolated pose, and for noisy data (``|a| != |v|``) no pose satisfies all six
measurements. The solver reports status ``underdetermined`` and the family
(:class:`~markercl.minimal.result.PoseFamily`: position ``p``, rotation
``Rot(a, theta) C0``), which holds the truth; one more measurement at any
step (RANSAC, least squares) fixes ``theta``.
"""

from __future__ import annotations

import numpy as np

from markercl.geometry import rotation_aligning
from markercl.minimal._base import check_base_form
from markercl.minimal.equations import base_data
from markercl.minimal.problem import Problem
from markercl.minimal.result import PoseFamily, SolverResult

__all__ = ["system3", "system4"]


def _solve(problem: Problem, system: int) -> SolverResult:
    check_base_form(problem, system)
    data = base_data(problem)
    if not data.finite():
        return SolverResult(system, "invalid_input")
    p = data.d[0] * data.u[0]
    if system == 3:
        a = data.s[1] + data.d[1] * data.u[1] - p
        v = data.q[1]
    else:
        a = data.s[1] - p
        v = data.q[1] + data.d[1] * data.w[1]
    na, nv = float(np.linalg.norm(a)), float(np.linalg.norm(v))
    details = {"p": p, "a": a, "v": v, "inconsistency": na - nv}
    if not (na > 1e-12 * data.scale and nv > 1e-12 * data.scale):
        # both points coincide: the rotation is not constrained at all
        return SolverResult(system, "underdetermined", (), {**details, "free_rotation": "all"})
    C0 = rotation_aligning(v, a)
    fam = PoseFamily(C0, p.copy(), a / na, p.copy(), na - nv)
    return SolverResult(system, "underdetermined", (), details, fam)


def system3(problem: Problem) -> SolverResult:
    """System 3 ``{d12, b1; d34, b3}`` in base form: the circle of poses it determines (status ``underdetermined``)."""
    return _solve(problem, 3)


def system4(problem: Problem) -> SolverResult:
    """System 4 ``{d12, b1; d34, b4}`` in base form: the circle of poses it determines (status ``underdetermined``)."""
    return _solve(problem, 4)
