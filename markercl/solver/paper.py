"""The closed form of Dugas, Giguere & Rekleitis as printed (Section 3, Section 6).

This is the reference the exact method (:mod:`markercl.solver.closedform`)
is compared with; call it as ``closed_form(..., method="paper")`` or
``method="paper_eq26"``.

Frames. The paper's rig frame has x to the left and y up; ours is OpenCV's
(x right, y down), the paper's frame turned by 180 degrees about z:
``X_ours = P X_paper`` with ``P = diag(-1, -1, 1)``. Because ``P`` is a
proper rotation, every formula of the paper (dot and cross products,
Rodrigues rotations about vectors) holds unchanged in our frame once its
vectors are expressed there: the paper's ``C_A R_A = [-d_R, 0, 0]`` is our
``d_R u_A`` (``u_A`` the unit rod axis from L to R), and its pixel vectors
``[u, v, f]`` are our unit rays. ``tests/test_solver_paper.py`` runs the
method on inputs converted to the paper's frame and checks that the result
is the same pose (``R_ab(ours) = P R_ab(paper) P``, ``t_ab(ours) = P
t_ab(paper)``).

What the printed equations leave open, and how it is read here:

* eq. 1-2 interpolate pixel positions; with a calibrated camera we
  interpolate undistorted normalised coordinates ``(x/z, y/z)``, which is the
  same for the paper's undistorted pixels (an affine map of them).
* eq. 8 holds for a camera midway between its LEDs; it is replaced by the
  general triangle (:func:`general_triangle`), which equals eq. 8 when
  ``d_L = d_R`` (tested).
* eq. 15 gives R2's angle by ``acos``, i.e. without sign, about the fixed
  axis n_A; Rodrigues' formula needs the signed angle, which is used
  (``atan2``). (Eq. 14's unsigned angle is right: its axis n_B x n_A
  already points the right way.)
* eq. 26 is garbled in the text; it is read as
  ``R_eps^B T_eps T R_eps^A R_2 R_1 F'_B`` (NOTES.md) with the signs
  verified numerically in ``scripts/study_offsets.py --readings``: the
  camera offset ``S_i`` of eqs. 19-25 points from the camera to its rod
  (``-S`` of :class:`markercl.rig.Rig`), both rotations are right-handed
  about ``L_A -> R_A``. Its angles are unsigned (``acos``, ``arcsin`` of
  non-negative values), so it corrects offsets on the side the paper tested
  (along ``n_A``) and makes offsets on the other side worse.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from markercl.solver import _vec as V
from markercl.solver.rigs import RigGeometry

__all__ = ["paper_core", "general_triangle", "eq8", "camera_point_linear", "EQ26_READING"]

#: the verified reading of eq. 26: (sign of eps_l, sign of R_eps^A's angle, sign of R_eps^B's angle)
EQ26_READING = (+1, +1, +1)


def eq8(alpha: ArrayLike, beta: ArrayLike, d: ArrayLike) -> np.ndarray:
    """Eq. 8 (camera midway between its LEDs): ``l = d/(2 sin a) (cos a cos b + sqrt(1 - cos^2 a sin^2 b))``.

    Args:
        alpha: (N,) eq. 5's angle between B's two LED rays (radians).
        beta: (N,) eq. 6's angle (radians).
        d: A's baseline (metres), scalar or (N,).

    Returns:
        (N,) the distance ``|C_A C_B|`` (metres).
    """
    ca = np.cos(alpha)
    return d / (2.0 * np.sin(alpha)) * (ca * np.cos(beta) + np.sqrt(1.0 - ca * ca * np.sin(beta) ** 2))


def general_triangle(
    alpha: ArrayLike, beta: ArrayLike, d_L: ArrayLike, d_R: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """The distance ``l = |C_A C_B|`` for a camera anywhere on the L-R line (replaces eq. 8).

    With ``C_A`` on the rod, ``d_L`` from ``L_A`` and ``d_R`` from ``R_A``,
    ``beta`` as in eq. 6 (``sin(beta)`` = cosine of the angle between
    ``C_A -> C_B`` and ``C_A -> R_A``) and ``alpha`` the angle ``L_A C_B R_A``,
    the law of sines in the triangles ``C_A C_B R_A`` and ``C_A C_B L_A`` gives

        l^2 + l ((d_L - d_R) sin(beta) - d cos(beta) cot(alpha)) - d_L d_R = 0.

    Args:
        alpha: (N,) the angle ``L_A C_B R_A`` (radians).
        beta: (N,) eq. 6's angle (radians).
        d_L, d_R: A's signed distances (metres, ``d = d_L + d_R``), scalar or (N,).

    Returns:
        ``(l_big, l_small)``, each (N,): for ``d_L, d_R > 0`` only ``l_big``
        is positive; for ``d_L = d_R = d/2`` it is eq. 8.
    """
    d = d_L + d_R
    B = (d_L - d_R) * np.sin(beta) - d * np.cos(beta) / np.tan(alpha)
    C = -d_L * d_R
    with np.errstate(invalid="ignore", divide="ignore"):
        q = -0.5 * (B + np.copysign(np.sqrt(B * B - 4.0 * C), B))
        r2 = C / q
    return np.maximum(q, r2), np.minimum(q, r2)


def camera_point_linear(p_L: np.ndarray, p_R: np.ndarray, d_L: ArrayLike, d_R: ArrayLike) -> np.ndarray:
    """Eqs. 1-2: the other camera's image ``p_R + d_R / (d_L + d_R) (p_L - p_R)``, as a unit ray.

    The interpolation is done in the normalised image plane ``z = 1``.

    Args:
        p_L, p_R: (3, N) unit rays to the other rig's L and R (component layout).
        d_L, d_R: the other rig's signed distances (metres), scalar or (N,).

    Returns:
        (3, N) unit rays towards the other rig's camera.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        qL = p_L / p_L[2]
        qR = p_R / p_R[2]
    w = d_R / (d_L + d_R)
    return V.unit(qR + w * (qL - qR))


def _align(nb, na):
    """R1 of eqs. 11-14: the rotation about ``e1 = nb x na`` by the angle between them (unit inputs)."""
    k = V.cross(nb, na)
    sin_t = V.norm(k)
    cos_t = V.dot(nb, na)
    theta = np.arctan2(sin_t, cos_t)
    with np.errstate(invalid="ignore", divide="ignore"):
        e = k / sin_t
    # parallel: any axis (angle 0); antiparallel: any axis perpendicular to nb
    ex = np.array([1.0, 0.0, 0.0])[:, None]
    ey = np.array([0.0, 1.0, 0.0])[:, None]
    perp = V.unit(V.cross(nb, np.where(np.abs(nb[0]) < 0.9, ex, ey)))
    tiny = ~(sin_t > 1e-12)
    e = np.where(tiny, np.where(cos_t < 0, perp, ex), e)
    return V.rodrigues(e, theta)


def paper_core(
    a1: np.ndarray,
    a2: np.ndarray,
    b1: np.ndarray,
    b2: np.ndarray,
    ga: RigGeometry,
    gb: RigGeometry,
    *,
    correction: bool = False,
    reading: tuple[int, int, int] = EQ26_READING,
) -> list[dict[str, np.ndarray]]:
    """Eqs. 1-18 (and with ``correction`` eqs. 19-26) on component arrays.

    Args:
        a1, a2: (3, N) A's unit rays to B's L, R.
        b1, b2: (3, N) B's unit rays to A's L, R.
        ga, gb: the rigs' geometries (batch size 1 or N).
        correction: apply Section 6's eqs. 19-26.
        reading: the signs of eq. 26's reading (:data:`EQ26_READING`).

    Returns:
        One dict per root of the distance equation, as
        :func:`markercl.solver.closedform.exact_core` returns.
    """
    n = a1.shape[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        # eqs. 1-2: camera points by linear interpolation between the LED images
        c_a = camera_point_linear(a1, a2, gb.d_L, gb.d_R)  # A's image of C_B
        c_b = camera_point_linear(b1, b2, ga.d_L, ga.d_R)  # B's image of C_A
        # eq. 5
        alpha = V.vec_angle(b1, b2)
        # eq. 6 with C_A R_A along the rod axis u_A
        beta = np.arcsin(np.clip(V.dot(c_a, ga.u), -1.0, 1.0))
        # eq. 8, general triangle
        roots = general_triangle(alpha, beta, ga.d_L, ga.d_R)
        # eqs. 9-10: plane normals (n_A from C_A R_A x P_B, n_B from p_L x p_R)
        n_A = V.unit(V.cross(ga.u, c_a))
        n_B = V.unit(V.cross(b1, b2))
        # eqs. 11-14
        R1 = _align(n_B, n_A)
        # eqs. 15-16: about n_A, take R1 c_b onto -c_a (signed angle)
        x = V.matvec(R1, c_b)
        y = -c_a
        theta2 = np.arctan2(V.dot(n_A, V.cross(x, y)), V.dot(x, y))
        R2 = V.rodrigues(n_A, theta2)
        R21 = V.matmul(R2, R1)
    out = []
    for l in roots:
        with np.errstate(invalid="ignore", divide="ignore"):
            T = l * c_a  # eq. 17
            R = R21  # eq. 18
            if correction:
                R, T = _eq26(R21, T, ga, gb, reading)
        ok = np.isfinite(l) & (l > 0)
        out.append(dict(R=R, t=T, l=np.where(ok, l, np.nan), c=c_a, iters=np.zeros(n, dtype=np.int64), ok=ok))
    return out


def _eq26(R21, T, ga: RigGeometry, gb: RigGeometry, reading):
    """Section 6, eqs. 19-26: correct (R2 R1, T) for camera offsets S_A, S_B.

    ``reading`` = signs of (eps_l, R_eps^A angle, R_eps^B angle); the
    verified one is :data:`EQ26_READING`. The paper's ``S_i`` points from
    the camera to its rod, i.e. ``-offset`` here.
    """
    sl, sa, sb = reading
    lT = V.norm(T)
    That = T / lT
    SA = -ga.S
    SB = -gb.S
    nSA = V.norm(SA)
    nSB = V.norm(SB)
    # eq. 19-21
    cosA = np.where(nSA > 0, V.dot(That, SA) / np.where(nSA > 0, nSA, 1.0), 0.0)
    thA = np.arccos(np.clip(cosA, -1.0, 1.0))
    eps_l = sl * nSA * np.cos(thA)
    T_eps = eps_l * That
    # eq. 22
    angA = np.arcsin(np.clip(np.sin(thA) * nSA / (lT + eps_l), -1.0, 1.0))
    R_eA = V.rodrigues(ga.u + 0.0 * T, sa * angA)
    # eq. 23: -T in F_B through (R2 R1)^-1
    mT_b = V.matTvec(R21, -T)
    cosB = np.where(nSB > 0, V.dot(mT_b, SB) / (lT * np.where(nSB > 0, nSB, 1.0)), 0.0)
    thB = np.arccos(np.clip(cosB, -1.0, 1.0))
    # eqs. 24-25
    eps_t = np.arcsin(np.clip(np.sin(thB) * nSB / (lT + eps_l), -1.0, 1.0))
    R_eB = V.rodrigues(ga.u + 0.0 * T, sb * eps_t)
    # eq. 26: R_eps^B T_eps T R_eps^A R2 R1
    R = V.matmul(R_eB, V.matmul(R_eA, R21))
    t = V.matvec(R_eB, T + T_eps)
    return R, t
