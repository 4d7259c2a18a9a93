"""Systems 6 ``{d12, b1; b3; d56}`` and 7 ``{d12, b1; b4; d56}``: closed forms, four solutions each.

Zhou & Roumeliotis, Table I (the paper defers both to its technical report
[24]; the derivation below is ours, in the paper's notation and with its
eqs. 2-3 as the pattern). Both start like System 1: ``d12`` and ``b1`` at the
first step give the position, ``p = d12 b1``. Then one bearing at a second
step fixes one direction of ``C``, and a distance at a third step the angle
about it:

* **System 6** (robot 1's bearing ``b3`` at the second step): the loop of
  eq. 3 gives ``C 2p4 = d34 b3 + 1p3 - p =: a(d34)``. A rotation keeps lengths,
  ``|a(d34)| = |2p4|``: a quadratic in ``d34``,
  ``d34^2 + 2 d34 b3^T (1p3 - p) + |1p3 - p|^2 - |2p4|^2 = 0`` (two roots).
* **System 7** (robot 2's bearing ``b4``, frame {2}, at the second step):
  ``p + C 2p4 - 1p3 = -d34 C b4`` gives ``C (2p4 + d34 b4) = 1p3 - p =: a``;
  ``|2p4 + d34 b4| = |a|`` is a quadratic in ``d34`` (two roots).

For each root, ``C`` maps a known vector ``v`` (``2p4``, resp. ``2p4 + d34 b4``)
onto a known ``a``: ``C = Rot(a, theta) C0`` with ``C0`` any rotation taking
``v`` to ``a`` and ``theta`` free. The distance at the third step, eq. 2 with
``1p5, 2p6``: ``2 g^T C 2p6 = d56^2 - |g|^2 - |2p6|^2``, ``g = p - 1p5``, is
linear in ``(c_theta, s_theta)`` (Rodrigues' formula), ``l1 c + l2 s + l3 = 0``
as eq. 14, and meets the unit circle in two points (eqs. 15-16). Hence at
most 2 x 2 = 4 real solutions; ``scripts/zr_monodromy.py`` finds 4 complex
solutions for generic data, as the construction says.

A solution is feasible when ``d34 > 0`` (the bearing points the measured
way). Singular configurations (statuses): ``2p4 = 0`` in System 6 or ``a = 0``
in System 7 (the second step does not constrain ``C``), and ``l1 = l2 = 0``
(the third step does not involve ``theta``, e.g. ``g`` parallel to the axis
``a`` and ``2p6`` to ``v``): ``rotation_free``; both quadratics or every line
missing the circle: ``no_real_root``.
"""

from __future__ import annotations

import math

import numpy as np

from markercl.geometry import rotation_aligning
from markercl.minimal._base import check_base_form
from markercl.minimal.equations import BaseData, base_data, finalize
from markercl.minimal.problem import Problem
from markercl.minimal.result import SolverResult

__all__ = ["solve_rotation_about", "line_circle", "system6", "system7"]

_TINY = 1e-12


def line_circle(l1: float, l2: float, l3: float) -> tuple[str, list[tuple[float, float]]]:
    """Solve ``l1 c + l2 s + l3 = 0`` on ``c^2 + s^2 = 1`` (eqs. 14-16 without dividing by ``l1``).

    Returns:
        ``(status, roots)``: ``"ok"`` with two ``(c, s)`` (equal when tangent),
        ``"rotation_free"`` when ``l1 = l2 = 0``, ``"no_real_root"`` when the
        line misses the circle.
    """
    m0 = l1 * l1 + l2 * l2
    if not m0 > (_TINY * max(1.0, abs(l3))) ** 2:
        return "rotation_free", []
    disc = m0 - l3 * l3
    if disc < 0 and disc >= -8 * np.finfo(float).eps * (m0 + l3 * l3):
        disc = 0.0
    if disc < 0:
        return "no_real_root", []
    r = math.sqrt(disc)
    return "ok", [
        ((-l1 * l3 - l2 * r) / m0, (-l2 * l3 + l1 * r) / m0),
        ((-l1 * l3 + l2 * r) / m0, (-l2 * l3 - l1 * r) / m0),
    ]


def solve_rotation_about(
    v: np.ndarray, a: np.ndarray, g: np.ndarray, h: np.ndarray, kappa: float
) -> tuple[str, list[np.ndarray]]:
    """All rotations with ``C v = a`` (``|v| = |a|``) and ``g^T C h = kappa``.

    ``C = Rot(a, theta) C0``, ``C0 = rotation_aligning(v, a)``; with ``h' = C0 h``
    and Rodrigues' formula ``g^T Rot h' = c (g.h' - (n.h')(n.g)) + s g.(n x h') +
    (n.h')(n.g)``, ``n = a / |a|``, the condition is a line in ``(c, s)``.

    Returns:
        ``(status, rotations)`` as :func:`line_circle`; rotations ``(3, 3)``.
    """
    n = a / np.linalg.norm(a)
    C0 = rotation_aligning(v, a)
    hp = C0 @ h
    nh, ng = float(n @ hp), float(n @ g)
    l1 = float(g @ hp) - nh * ng
    l2 = float(g @ np.cross(n, hp))
    l3 = nh * ng - kappa
    status, roots = line_circle(l1, l2, l3)
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    out = []
    for c, s in roots:
        R = c * np.eye(3) + s * K + (1.0 - c) * np.outer(n, n)
        out.append(R @ C0)
    return status, out


def _solve(data: BaseData, system: int) -> SolverResult:
    if not data.finite():
        return SolverResult(system, "invalid_input")
    scale = data.scale
    p = data.d[0] * data.u[0]
    s1, q1, s2, q2 = data.s[1], data.q[1], data.s[2], data.q[2]
    if system == 6:
        u = data.u[1]
        w0 = s1 - p
        beta, gamma = float(u @ w0), float(w0 @ w0 - q1 @ q1)
        if not np.linalg.norm(q1) > _TINY * scale:
            return SolverResult(system, "rotation_free", (), {"reason": "2p4 = 0"})
    else:
        wv = data.w[1]
        a7 = s1 - p
        beta, gamma = float(wv @ q1), float(q1 @ q1 - a7 @ a7)
        if not np.linalg.norm(a7) > _TINY * scale:
            return SolverResult(system, "rotation_free", (), {"reason": "1p3 = p"})
    disc = beta * beta - gamma
    details = {"p": p, "quadratic": (1.0, 2.0 * beta, gamma), "disc": disc}
    if disc < 0:
        return SolverResult(system, "no_real_root", (), details)
    r = math.sqrt(disc)
    g = p - s2
    kappa = 0.5 * (data.d[2] ** 2 - g @ g - q2 @ q2)
    Cs, statuses = [], []
    for d34 in (-beta - r, -beta + r):
        if system == 6:
            v, a = q1, d34 * data.u[1] + s1 - p
        else:
            v, a = q1 + d34 * data.w[1], s1 - p
        if not (np.linalg.norm(v) > _TINY * scale and np.linalg.norm(a) > _TINY * scale):
            statuses.append("rotation_free")
            continue
        st, rots = solve_rotation_about(v, a, g, q2, kappa)
        statuses.append(st)
        Cs += rots
    details["branches"] = statuses
    if not Cs:
        status = "rotation_free" if "rotation_free" in statuses else "no_real_root"
        return SolverResult(system, status, (), details)
    C = np.array(Cs)
    sols = finalize(data, C, np.broadcast_to(p, (len(C), 3)).copy())
    return SolverResult(system, "ok" if sols else "no_real_root", sols, details)


def system6(problem: Problem) -> SolverResult:
    """System 6 ``{d12, b1; b3; d56}`` on a problem in base form: up to 4 real solutions.

    ``Solution.distances = (d12, d34, d56)`` (``d34`` signed: negative means
    robot 1's bearing at the second step reversed, an infeasible root).
    """
    check_base_form(problem, 6)
    return _solve(base_data(problem), 6)


def system7(problem: Problem) -> SolverResult:
    """System 7 ``{d12, b1; b4; d56}`` on a problem in base form: up to 4 real solutions.

    ``Solution.distances = (d12, d34, d56)`` (``d34`` signed along robot 2's bearing).
    """
    check_base_form(problem, 7)
    return _solve(base_data(problem), 7)
