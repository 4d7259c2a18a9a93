"""Closed-form mutual-bearing solvers: the exact method and the common driver.

Dugas, Giguere & Rekleitis, "6DoF Cooperative Localization for Mutually
Observing Robots", Section 3 (eqs. 1-18) and Section 6 (eqs. 19-26); the
derivations of what differs from the paper are in ``docs/solver.md``.

Convention (``docs/conventions.md``): every rig frame is its camera's OpenCV
frame. ``rays_a`` (N, 2, 3) are rig A's unit rays to [B's L, B's R],
``rays_b`` (N, 2, 3) rig B's rays to [A's L, A's R]. The result is the pose
of B in A, ``X_a = R_ab X_b + t_ab``.

Methods (:data:`METHODS`):

``"exact"``
    The paper's construction made exact for any rig (camera anywhere, also
    off the L-R line, ``d_L != d_R``): C_B lies on A's ray towards B's camera
    at the distance where A's rod subtends B's measured angle alpha (the
    inscribed-angle circle in the plane of A's rod and C_B: a quadratic for a
    collinear rig, which replaces eq. 8, polished by Newton's method for an
    offset rig); the rotation aligns B's two rays with the directions from
    C_B to A's LEDs (this is eqs. 9-18's plane alignment and opposite-bearing
    alignment with the exact camera point in B's image); and the camera point
    in A's image (eq. 1) is re-computed from the depths of the current
    estimate, and the offset of B's camera, until it stops moving (about 3
    iterations for collinear rigs at 3.5 m, 10 with offsets of 35% of the
    baseline). Noise-free input is solved to machine precision.
``"paper"``
    Eqs. 1-18 as printed (:mod:`markercl.solver.paper`), eq. 8 replaced by
    the general triangle (identical for a camera midway between its LEDs).
``"paper_eq26"``
    ``"paper"`` followed by the non-collinearity correction, eqs. 19-26.

Each method returns up to :data:`N_HYPOTHESES` candidates per pose, one per
root of the distance equation (the second exists only where A's camera is
not between its LEDs or is offset from the rod), scored by the RMS angle
between the four measured rays and the rays the candidate predicts. The
minimal construction uses 6 of the 8 measured ray coordinates (B's image
fully, A's image through the camera point), so for a correct labelling the
score is at the noise level, and a score well above it means the four
observations do not belong to one pose (:func:`consistency_score`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from markercl.solver import _vec as V
from markercl.solver.rigs import RigGeometry, as_geometry

if TYPE_CHECKING:
    from markercl.rig import Rig

__all__ = ["closed_form", "consistency_score", "ClosedFormResult", "Hypotheses", "METHODS", "N_HYPOTHESES"]

METHODS = ("exact", "paper", "paper_eq26")
N_HYPOTHESES = 2

#: default thresholds of :func:`closed_form`
CHUNK = 8192  # rows per block inside closed_form
STATUS_DTYPE = "<U15"  # the longest status, "ill_conditioned"
MIN_SEPARATION_RAD = 1e-3  # about 1 px for f = 1000 px: two LED images closer than this are one blob
MAX_BETA_RAD = float(np.radians(85.0))
MAX_ITER = 60
TOL = 1e-14  # on the change of the unit camera-point ray
FLOOR_TOL = 1e-12  # a camera point that stops shrinking below this has reached the rounding floor
ACCEPT_TOL = 1e-12  # a camera point still moving more than this after MAX_ITER: no solution
MIN_ITER = 3  # camera-point iterations before the first convergence check
NEWTON_FIRST = 8  # Newton steps on the offset distance equation: first camera-point iteration
NEWTON_NEXT = 2  # ... and later ones (warm start from the previous distance)


@dataclass(frozen=True, eq=False)
class Hypotheses:
    """All candidate poses of a batch, best first.

    Shapes: ``R_ab`` (N, H, 3, 3), ``t_ab`` (N, H, 3), ``score`` (N, H),
    ``valid`` (N, H) bool. Invalid slots hold NaN poses and ``score = inf``.
    ``score`` is the RMS ray angle (radians, from the chords) for the closed
    form and the RMS reprojection residual (pixels) after refinement. The
    optional arrays are the closed form's intermediate products: ``beta``
    (N, H) eq. 6's angle (radians), ``camera_point_a`` (N, H, 3) the unit
    ray of A towards B's camera (the exact camera point), ``iterations``
    (N, H) camera-point iterations, ``in_front`` (N, H) every LED in front of
    the camera that sees it. ``distance`` (N, H) = |t_ab| and
    ``camera_point_b`` (N, H, 3) = -R_ab^T t_ab / |t_ab| (B's unit ray towards
    A's camera) are computed on first access.
    """

    R_ab: np.ndarray
    t_ab: np.ndarray
    score: np.ndarray
    valid: np.ndarray
    beta: np.ndarray | None = None
    camera_point_a: np.ndarray | None = None
    iterations: np.ndarray | None = None
    in_front: np.ndarray | None = None

    @property
    def count(self) -> np.ndarray:
        """(N,) number of valid candidates."""
        return self.valid.sum(axis=1)

    @cached_property
    def distance(self) -> np.ndarray:
        """(N, H) ``|t_ab|``: the distance between the two camera centres (metres)."""
        return np.linalg.norm(self.t_ab, axis=-1)

    @cached_property
    def camera_point_b(self) -> np.ndarray:
        """(N, H, 3) ``-R_ab^T t_ab / |t_ab|``: B's unit ray towards A's camera centre (B's frame)."""
        v = -np.einsum("nhji,nhj->nhi", self.R_ab, self.t_ab)
        return v / self.distance[..., None]

    def take(self, rows: ArrayLike | slice) -> Hypotheses:
        """The candidates of some batch rows.

        Args:
            rows: an index array, boolean mask or slice of the batch axis.

        Returns:
            A :class:`Hypotheses` of those rows (copies for index arrays, views for slices).
        """
        opt = {
            k: None if getattr(self, k) is None else getattr(self, k)[rows]
            for k in ("beta", "camera_point_a", "iterations", "in_front")
        }
        return Hypotheses(
            R_ab=self.R_ab[rows], t_ab=self.t_ab[rows], score=self.score[rows], valid=self.valid[rows], **opt
        )


@dataclass(frozen=True, eq=False)
class ClosedFormResult:
    """Closed-form solution of a batch (see :func:`closed_form`).

    Shapes: ``R_ab`` (N, 3, 3), ``t_ab`` (N, 3) the best candidate (NaN where
    the status is not in :data:`markercl.solver.status.FINITE_POSE`);
    ``status``, ``detail`` (N,) str; ``score`` (N,) the best candidate's RMS
    ray angle (radians, ``inf`` without a pose); ``alpha`` (N,) the angle
    between B's two rays (eq. 5); ``separation_a``, ``separation_b`` (N,)
    the angle between the two rays of each image; ``hypotheses`` every
    candidate.
    """

    method: str
    R_ab: np.ndarray
    t_ab: np.ndarray
    status: np.ndarray
    detail: np.ndarray
    score: np.ndarray
    alpha: np.ndarray
    separation_a: np.ndarray
    separation_b: np.ndarray
    hypotheses: Hypotheses

    @property
    def n(self) -> int:
        """The batch size N."""
        return int(self.status.shape[0])

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool: status ``"ok"``."""
        return self.status == "ok"

    def take(self, rows: ArrayLike | slice) -> ClosedFormResult:
        """Some batch rows, e.g. the chosen LED labelling among many tested.

        Args:
            rows: an index array, boolean mask or slice of the batch axis.

        Returns:
            A :class:`ClosedFormResult` of those rows, to hand to
            :func:`markercl.solver.solve` (or :func:`markercl.solver.solve_one`)
            as ``closed_form_init``.
        """
        return ClosedFormResult(
            method=self.method,
            R_ab=self.R_ab[rows],
            t_ab=self.t_ab[rows],
            status=self.status[rows],
            detail=self.detail[rows],
            score=self.score[rows],
            alpha=self.alpha[rows],
            separation_a=self.separation_a[rows],
            separation_b=self.separation_b[rows],
            hypotheses=self.hypotheses.take(rows),
        )


# ------------------------------------------------------- distance equation
def distance_roots(c: np.ndarray, cot_alpha: np.ndarray, ga: RigGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The two roots of the distance equation along the unit ray ``c``: where C_B can be on that ray.

    C_B = l c must see A's rod under the angle alpha: in the plane of A's rod
    and C_B, with ``s`` the coordinate along the rod from ``L_A`` and ``rho``
    the distance from the rod line, C_B lies on the inscribed-angle circle
    ``(s - d/2)^2 + rho^2 - d rho cot(alpha) - d^2/4 = 0``. With ``s = l c.u +
    d_L`` and, for a collinear rig, ``rho = l |c x u|``, this is the quadratic

        l^2 + l ((d_L - d_R) cos(phi) - d sin(phi) cot(alpha)) - d_L d_R = 0,

    ``phi`` the angle between ``c`` and the rod axis (``sin(phi) = cos(beta)``);
    for ``d_L = d_R = d/2`` its positive root is the paper's eq. 8. For an
    offset rig ``rho = |l c_perp + S|`` is replaced by ``l |c_perp| +
    (c.S)/|c_perp|`` (its large-``l`` expansion), and :func:`distance_newton`
    polishes the root.

    Args:
        c: (3, N) unit rays of A towards B's camera (component layout).
        cot_alpha: (N,) ``cot`` of the angle between B's two LED rays (eq. 5).
        ga: A's geometry (batch size 1 or N).

    Returns:
        ``(l_big, l_small)``, each (N,), metres; NaN where there is no real root.
    """
    cu = V.dot(c, ga.u)
    s = np.sqrt(np.maximum(1.0 - cu * cu, 0.0))
    e = 0.5 * (ga.d_L - ga.d_R)
    if ga.collinear:
        B = 2.0 * cu * e - ga.d * s * cot_alpha
        C = -ga.d_L * ga.d_R + 0.0 * cu
    else:
        sig = V.dot(c, ga.S)
        sig_s = np.where(s > 0, sig / np.where(s > 0, s, 1.0), 0.0)
        B = 2.0 * (cu * e + sig) - ga.d * s * cot_alpha
        C = e * e + V.dot(ga.S, ga.S) - ga.d * cot_alpha * sig_s - 0.25 * ga.d * ga.d
    D = B * B - 4.0 * C
    q = -0.5 * (B + np.copysign(np.sqrt(D), B))
    r2 = C / q
    return np.maximum(q, r2), np.minimum(q, r2)


def distance_newton(
    l: np.ndarray, c: np.ndarray, cot_alpha: np.ndarray, ga: RigGeometry, steps: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """Newton's method on the exact distance equation of an offset rig (see :func:`distance_roots`).

    Args:
        l: (N,) starting distances (metres).
        c: (3, N) unit rays of A towards B's camera.
        cot_alpha: (N,) ``cot`` of B's LED angle.
        ga: A's geometry (batch size 1 or N).
        steps: Newton steps.

    Returns:
        ``(l, err)``, each (N,): the root and the size of the last step
        relative to ``l`` (``l`` unchanged and 0 for a collinear rig, whose
        quadratic is exact).
    """
    if ga.collinear:
        return l, np.zeros_like(l)
    cu = V.dot(c, ga.u)
    s2 = np.maximum(1.0 - cu * cu, 0.0)
    e = 0.5 * (ga.d_L - ga.d_R)
    sig = V.dot(c, ga.S)
    SS = V.dot(ga.S, ga.S)
    err = np.full(np.shape(l), np.inf)
    for _ in range(steps):
        rho = np.sqrt(np.maximum(l * l * s2 + 2.0 * l * sig + SS, 0.0))
        g = l * cu + e
        h = g * g + l * l * s2 + 2.0 * l * sig + SS - ga.d * cot_alpha * rho - 0.25 * ga.d * ga.d
        dh = 2.0 * cu * g + 2.0 * l * s2 + 2.0 * sig - ga.d * cot_alpha * (l * s2 + sig) / rho
        step = h / dh
        l = l - step
        err = np.abs(step) / np.abs(l)
    return l, err


# ------------------------------------------------------------ exact method
def _take(arrs: dict, idx) -> dict:
    return {
        k: (v[..., idx] if isinstance(v, np.ndarray) and v.ndim and v.shape[-1] != 1 else v) for k, v in arrs.items()
    }


def _distance(c, l_prev, D, ga, root: int, first: bool):
    """The root ``root`` (0: larger, 1: smaller) of the distance equation along ``c``; and its Newton error.

    Offset rig A: the first iteration starts Newton from the quadratic's root,
    later ones from the previous distance (so each candidate keeps its root).
    """
    if ga.collinear:
        lb, ls = distance_roots(c, D["cot"], ga)
        return (lb if root == 0 else ls), None
    if first:
        lb, ls = distance_roots(c, D["cot"], ga)
        return distance_newton(lb if root == 0 else ls, c, D["cot"], ga, steps=NEWTON_FIRST)
    return distance_newton(l_prev, c, D["cot"], ga, steps=NEWTON_NEXT)


def _frame_a(t, ga):
    """Columns of the orthonormal frame of the directions from C_B = t to A's LEDs (the TRIAD's A side)."""
    v1 = V.unit(ga.L - t)
    v2 = V.unit(ga.R - t)
    e1 = V.unit(v1 + v2)
    e2 = V.unit(v1 - v2)
    return e1, e2, V.cross(e1, e2)


def _b_coefficients(x, b1, b2, m, sb2):
    """Coordinates ``k`` of B-frame vectors ``x`` in the basis ``(b1, b2, m = b1 x b2)``.

    The rotation that maps ``b_i`` onto ``v_i`` maps ``m`` onto ``v1 x v2``,
    so ``R x = k1 v1 + k2 v2 + k3 (v1 x v2)`` without forming ``R``.
    """
    p1 = V.dot(x, b1)
    p2 = V.dot(x, b2)
    g = V.dot(b1, b2)
    return (p1 - g * p2) / sb2, (p2 - g * p1) / sb2, V.dot(x, m) / sb2


def _exact_step(c, l_prev, D, ga, gb, root: int, first: bool):
    """One camera-point iteration ``c -> (l, t, c_new, l_err)`` on (3, m) component arrays.

    The rotation maps B's rays onto the directions from ``t`` to A's LEDs
    (``b_i -> v_i``); B-frame vectors enter through their coordinates in the
    basis ``(b1, b2, b1 x b2)`` (``ku``, ``kS``), so R is not formed here.
    """
    l, l_err = _distance(c, l_prev, D, ga, root, first)
    t = l * c
    v1 = V.unit(ga.L - t)
    v2 = V.unit(ga.R - t)
    m = V.cross(v1, v2)
    k1, k2, k3 = D["ku"]
    w = k1 * v1 + k2 * v2 + k3 * m  # R u_B: B's rod axis in A
    # exact camera point in A's image: B's foot point from the measured rays at the
    # estimated depths (eq. 1 without the linear approximation), plus B's offset
    if gb.collinear:
        X1 = t - gb.d_L * w
        X2 = t + gb.d_R * w
    else:
        k1, k2, k3 = D["kS"]
        sB = k1 * v1 + k2 * v2 + k3 * m  # R S_B
        tF = t - sB  # B's foot point in A
        X1 = tF - gb.d_L * w
        X2 = tF + gb.d_R * w
    a1, a2 = D["a1"], D["a2"]
    lam1 = V.dot(a1, X1)
    lam2 = V.dot(a2, X2)
    F = (gb.d_R * lam1) * a1 + (gb.d_L * lam2) * a2
    if not gb.collinear:
        F = F / gb.d + sB
    return l, t, V.unit(F), l_err


def _exact_pose(c, l_prev, D, ga, root: int):
    """The pose from a converged camera point: ``(l, t, R, l_err)``; R from the orthonormal TRIAD."""
    l, l_err = _distance(c, l_prev, D, ga, root, l_prev is None)
    t = l * c
    e1, e2, e3 = _frame_a(t, ga)
    Eb = V.frame_from_pair(D["b1"], D["b2"])
    R = np.empty((3, 3) + c.shape[1:])
    for i in range(3):
        for j in range(3):
            R[i, j] = e1[i] * Eb[j, 0] + e2[i] * Eb[j, 1] + e3[i] * Eb[j, 2]
    return l, t, R, l_err


def _plane_step(st, l_prev, D, ga, gb, root: int, first: bool):
    """:func:`_exact_step` for two collinear rigs, on dot products instead of 3-vectors.

    The camera point stays on the great circle of B's two LED rays (B's
    camera is on its rod), ``c = p a1 + q a2``; every 3-vector product of
    :func:`_exact_step` is then a combination of a few per-row constants
    (``g = a1.a2``, ``a_i.u_A``, ``tau = a1.(u_A x a2)``, B's coefficients
    ``ku``), so one iteration costs about 90 scalar operations per pose
    instead of about 160. Same fixed point (tested against the 3-vector form).
    State ``st`` = (2, m) array ``(p, q)``.
    """
    p, q = st[0], st[1]
    g = D["g"]
    ac1 = p + q * g  # a1.c
    ac2 = p * g + q  # a2.c
    cu = p * D["ua1"] + q * D["ua2"]  # u_A.c
    s = np.sqrt(np.maximum(1.0 - cu * cu, 0.0))
    dLA, dRA = ga.d_L, ga.d_R
    B = (dLA - dRA) * cu - D["dcot"] * s
    sq = np.sqrt(B * B + 4.0 * dLA * dRA)
    qq = -0.5 * (B + np.copysign(sq, B))
    r2 = (-dLA * dRA) / qq
    l = np.maximum(qq, r2) if root == 0 else np.minimum(qq, r2)
    lcu = l * cu
    ll = l * l
    in1 = 1.0 / np.sqrt(dLA * dLA + 2.0 * dLA * lcu + ll)  # 1 / |L_A - t|
    in2 = 1.0 / np.sqrt(dRA * dRA - 2.0 * dRA * lcu + ll)  # 1 / |R_A - t|
    lac1 = l * ac1
    lac2 = l * ac2
    a1v1 = (D["Lua1"] - lac1) * in1
    a2v1 = (D["Lua2"] - lac2) * in1
    a1v2 = (D["Rua1"] - lac1) * in2
    a2v2 = (D["Rua2"] - lac2) * in2
    f = (ga.d * D["tau"]) * l * in1 * in2  # v1 x v2 = d_A l (u_A x c) / (|L_A - t| |R_A - t|)
    k1, k2, k3 = D["ku"][0], D["ku"][1], D["ku"][2]
    a1w = k1 * a1v1 + k2 * a1v2 + k3 * (f * q)
    a2w = k1 * a2v1 + k2 * a2v2 - k3 * (f * p)
    P = gb.d_R * (lac1 - gb.d_L * a1w)  # d_R lambda_1
    Q = gb.d_L * (lac2 + gb.d_R * a2w)  # d_L lambda_2
    inv = 1.0 / np.sqrt(P * P + Q * Q + 2.0 * g * P * Q)
    new = np.empty((2,) + P.shape)
    np.multiply(P, inv, out=new[0])
    np.multiply(Q, inv, out=new[1])
    dp = new[0] - p
    dq = new[1] - q
    return l, new, dp * dp + dq * dq + 2.0 * g * dp * dq, None


def _vector_step(c, l_prev, D, ga, gb, root: int, first: bool):
    l, t, c_new, l_err = _exact_step(c, l_prev, D, ga, gb, root, first)
    dc = c_new - c
    return l, c_new, V.dot(dc, dc), l_err


def exact_core(
    a1: np.ndarray,
    a2: np.ndarray,
    b1: np.ndarray,
    b2: np.ndarray,
    ga: RigGeometry,
    gb: RigGeometry,
    *,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
    vector: bool = False,
) -> list[dict[str, np.ndarray] | None]:
    """The exact closed form on component arrays, one candidate per root of the distance equation.

    Iteration k computes ``c_{k+1}`` from ``c_k``; a row stops when the
    change ``delta_k`` times the observed contraction ``delta_k / delta_{k-1}``
    (the predicted error of ``c_{k+1}``) is below ``tol``, or when ``delta_k``
    itself is; its pose is then computed once from ``c_{k+1}``.

    Args:
        a1, a2: (3, N) A's unit rays to B's L and R.
        b1, b2: (3, N) B's unit rays to A's L and R.
        ga, gb: the rigs' geometries (batch size 1 or N).
        max_iter: camera-point iterations at most.
        tol: on the predicted error of the unit camera-point ray.
        vector: force the 3-vector iteration also for collinear rigs (for tests).

    Returns:
        One entry per root (larger first): ``None`` where no row has that
        root, else a dict of ``R`` (3, 3, N), ``t`` (3, N), ``l`` (N,),
        ``c`` (3, N) the camera point in A's image, ``iters`` (N,), ``ok``
        (N,) computed and converged.
    """
    n = a1.shape[1]
    mb = V.cross(b1, b2)
    sb2 = V.dot(mb, mb)
    cot = V.dot(b1, b2) / np.sqrt(sb2)
    ku = np.stack(_b_coefficients(gb.u, b1, b2, mb, sb2))
    # start: equal ranges to B's two LEDs (its rod seen square-on)
    c0 = V.unit(gb.d_R * a1 + gb.d_L * a2)
    lb0, ls0 = distance_roots(c0, cot, ga)
    plane = ga.collinear and gb.collinear and not vector
    if plane:
        g = V.dot(a1, a2)
        ua1, ua2 = V.dot(a1, ga.u), V.dot(a2, ga.u)
        full = dict(
            g=g,
            ua1=ua1,
            ua2=ua2,
            Lua1=-ga.d_L * ua1,
            Lua2=-ga.d_L * ua2,
            Rua1=ga.d_R * ua1,
            Rua2=ga.d_R * ua2,
            tau=V.dot(a1, V.cross(ga.u, a2)),
            ku=ku,
            dcot=ga.d * cot,
        )
        P0, Q0 = gb.d_R + 0.0 * g, gb.d_L + 0.0 * g
        st0 = np.stack([P0, Q0]) / np.sqrt(P0 * P0 + Q0 * Q0 + 2.0 * g * P0 * Q0)
        step = _plane_step
    else:
        full = dict(
            a1=a1, a2=a2, cot=cot, ku=ku, kS=None if gb.collinear else np.stack(_b_coefficients(gb.S, b1, b2, mb, sb2))
        )
        st0 = c0
        step = _vector_step
    pose_data = dict(b1=b1, b2=b2, cot=cot)
    out = []
    for root, l0 in ((0, lb0), (1, ls0)):
        idx = np.flatnonzero(np.isfinite(l0) & (l0 > 0))
        if idx.size == 0:
            out.append(None)
            continue
        st_fin = np.full((st0.shape[0], n), np.nan)
        l_fin = np.full(n, np.nan)
        iters = np.zeros(n, dtype=np.int64)
        ok = np.zeros(n, dtype=bool)
        # rows are those of the block (idx None) until few are left, then a compacted subset idx
        whole = idx.size == n
        if whole:
            idx = None
            D, ga_s, gb_s, st = full, ga, gb, st0
        else:
            D, ga_s, gb_s, st = _take(full, idx), ga.take(idx), gb.take(idx), st0[:, idx]
        m = st.shape[1]
        alive = np.ones(m, dtype=bool)
        l = None
        prev = np.full(m, np.nan)  # no contraction estimate before the second iteration
        tol2, floor2, acc2 = tol * tol, FLOOR_TOL * FLOOR_TOL, ACCEPT_TOL * ACCEPT_TOL
        first_fail = None
        for it in range(1, max_iter + 1):
            l, st_new, delta, l_err = step(st, l, D, ga_s, gb_s, root, it == 1)
            if it == 1 and l_err is not None:
                first_fail = l_err > 1e-10  # Newton found no root from the quadratic's
            if it < MIN_ITER:  # no bookkeeping before the first check
                st, prev = st_new, delta
                continue
            rate = delta / prev  # squared contraction
            # converged: the predicted error of the new point below tol, or stalled at the rounding floor
            conv = (delta <= tol2) | ((rate < 0.25) & (delta * rate <= tol2)) | ((rate >= 1) & (delta <= floor2))
            # failed: no distance root here, or the camera point is not contracting
            fail = ~np.isfinite(delta) | ~(l > 0)
            if first_fail is not None:
                fail |= first_fail
            if it >= 4:
                fail |= (rate >= 1) & (delta > floor2)
            done = (conv | fail | (it == max_iter)) & alive
            if np.any(done):
                good = (conv | (delta <= acc2)) & ~fail
                if idx is None:  # masked copies: cheaper than fancy indexing here
                    np.copyto(st_fin, st_new, where=done)
                    if l_err is not None:
                        np.copyto(l_fin, l, where=done)
                    iters[done] = it
                    ok |= done & good
                else:
                    rows = idx[done]
                    st_fin[:, rows] = st_new[:, done]
                    if l_err is not None:
                        l_fin[rows] = l[done]
                    iters[rows] = it
                    ok[rows] = good[done]
                alive &= ~done
                n_alive = int(alive.sum())
                if n_alive == 0:
                    break
                if n_alive <= m // 8:  # compact when few are left; until then they ride along
                    keep = np.flatnonzero(alive)
                    idx = keep if idx is None else idx[keep]
                    D = _take(D, keep)
                    ga_s, gb_s = ga_s.take(keep), gb_s.take(keep)
                    st_new, delta, alive = st_new[:, keep], delta[keep], alive[keep]
                    l = l[keep]
                    if first_fail is not None:
                        first_fail = first_fail[keep]
                    m = keep.size
            st = st_new
            prev = delta
        # the poses, once, from the converged camera points
        sel = np.flatnonzero(ok)
        part = sel.size < n
        pick = (lambda x: x[..., sel]) if part else (lambda x: x)  # noqa: B023
        Dd = _take(pose_data, sel) if part else pose_data
        ga_d = ga.take(sel) if part else ga
        if plane:
            sf = pick(st_fin)
            cd = sf[0] * pick(a1) + sf[1] * pick(a2)
        else:
            cd = pick(st_fin)
        ld, td, Rd, errd = _exact_pose(cd, None if ga.collinear else pick(l_fin), Dd, ga_d, root)
        okd = ld > 0
        if errd is not None:
            okd &= errd <= 1e-12
        ok[sel] = okd
        if part:
            R = np.full((3, 3, n), np.nan)
            t = np.full((3, n), np.nan)
            c_all = np.full((3, n), np.nan)
            l_all = np.full(n, np.nan)
            R[..., sel], t[:, sel], c_all[:, sel], l_all[sel] = Rd, td, cd, ld
        else:
            R, t, c_all, l_all = Rd, td, cd, ld
        out.append(dict(R=R, t=t, l=l_all, c=c_all, iters=iters, ok=ok))
    return out


# ------------------------------------------------------------------ driver
def _score(R, t, a1, a2, b1, b2, ga, gb, b_exact: bool):
    """RMS angle (from chords) between the four measured rays and those ``(R, t)`` predicts; all in front?

    ``b_exact``: B's rays are reproduced by construction (the exact method's
    TRIAD, tested to 1e-12 rad), so only A's two enter the sum (as zeros for B's).
    """
    if gb.collinear:  # L_B = -d_L u_B, R_B = d_R u_B
        w = V.matvec(R, gb.u)
        X1 = t - gb.d_L * w
        X2 = t + gb.d_R * w
    else:
        X1 = V.matvec(R, gb.L) + t
        X2 = V.matvec(R, gb.R) + t
    d1 = V.unit(X1) - a1
    d2 = V.unit(X2) - a2
    sq = V.dot(d1, d1) + V.dot(d2, d2)
    front = (V.dot(a1, X1) > 0) & (V.dot(a2, X2) > 0)
    if not b_exact:
        Y1 = V.matTvec(R, ga.L - t)
        Y2 = V.matTvec(R, ga.R - t)
        e1 = V.unit(Y1) - b1
        e2 = V.unit(Y2) - b2
        sq = sq + V.dot(e1, e1) + V.dot(e2, e2)
        front &= (V.dot(b1, Y1) > 0) & (V.dot(b2, Y2) > 0)
    return np.sqrt(0.25 * sq), front


def _finish(a1, a2, b1, b2, ga, gb, cores, status, detail, max_beta, b_exact, out=None, todo=None):
    """Score every hypothesis, order them best first, and set each row's status (in place).

    ``out``: a :class:`Hypotheses` of preallocated block views to fill (else new arrays);
    ``todo``: rows without a status yet (default: ``status == ""``).
    """
    n = a1.shape[1]
    H = len(cores)
    if out is None:
        out = Hypotheses(
            R_ab=np.empty((n, H, 3, 3)),
            t_ab=np.empty((n, H, 3)),
            score=np.empty((n, H)),
            valid=np.empty((n, H), dtype=bool),
            beta=np.empty((n, H)),
            camera_point_a=np.empty((n, H, 3)),
            iterations=np.empty((n, H), dtype=np.int64),
            in_front=np.empty((n, H), dtype=bool),
        )
    Rh, th, score, valid, front = out.R_ab, out.t_ab, out.score, out.valid, out.in_front
    beta, cpa, iters = out.beta, out.camera_point_a, out.iterations
    for arr, v in (
        (Rh, np.nan),
        (th, np.nan),
        (score, np.inf),
        (valid, False),
        (front, False),
        (beta, np.nan),
        (cpa, np.nan),
        (iters, 0),
    ):
        arr.fill(v)
    computed = np.zeros((n, H), dtype=bool)
    if todo is None:
        todo = status == ""
    for h, core in enumerate(cores):
        if core is None:
            continue
        sel = np.flatnonzero(core["ok"] & todo)
        if sel.size == 0:
            continue
        part = sel.size < n
        pick = (lambda x: x[..., sel]) if part else (lambda x: x)  # noqa: B023
        R, t, c = pick(core["R"]), pick(core["t"]), pick(core["c"])
        ga_s, gb_s = (ga.take(sel), gb.take(sel)) if part else (ga, gb)
        sc, fr = _score(R, t, pick(a1), pick(a2), pick(b1), pick(b2), ga_s, gb_s, b_exact)
        fin = np.isfinite(sc)
        ok = fin & fr
        if not part and ok.all():  # the usual case: plain slices, no fancy indexing
            computed[:, h] = True
            valid[:, h] = True
            front[:, h] = True
            score[:, h] = sc
            Rh[:, h] = R.transpose(2, 0, 1)
            th[:, h] = t.T
            beta[:, h] = np.arcsin(np.clip(V.dot(c, ga_s.u), -1, 1))
            cpa[:, h] = c.T
            iters[:, h] = core["iters"]
            continue
        computed[sel, h] = fin
        rows = sel[ok]
        valid[rows, h] = True
        front[sel, h] = fr & fin
        score[rows, h] = sc[ok]
        Rs, ts, cs = R[..., ok], t[:, ok], c[:, ok]
        us = ga_s.u if ga_s.size == 1 else ga_s.u[:, ok]
        Rh[rows, h] = V.mat_aos(Rs)
        th[rows, h] = V.aos(ts)
        beta[rows, h] = np.arcsin(np.clip(V.dot(cs, us), -1, 1))
        cpa[rows, h] = V.aos(cs)
        iters[sel, h] = core["iters"][sel]
    # two roots that iterated to the same fixed point are one candidate
    for h in range(1, H):
        for k in range(h):
            both = np.flatnonzero(valid[:, h] & valid[:, k])
            if both.size == 0:
                continue
            same = (np.linalg.norm(th[both, h] - th[both, k], axis=1) <= 1e-9 * np.linalg.norm(th[both, k], axis=1)) & (
                np.linalg.norm(Rh[both, h] - Rh[both, k], axis=(1, 2)) <= 1e-9
            )
            rows = both[same]
            valid[rows, h] = False
            score[rows, h] = np.inf
            for arr in (Rh, th, beta, cpa):
                arr[rows, h] = np.nan
    # best first (only rows whose order changes are touched)
    swap = np.flatnonzero(np.any(score[:, 1:] < score[:, :-1], axis=1))
    if swap.size:
        order = np.argsort(score[swap], axis=1, kind="stable")
        for arr in (Rh, th, score, valid, front, computed, beta, cpa, iters):
            sub = arr[swap]
            arr[swap] = np.take_along_axis(sub, order.reshape(order.shape + (1,) * (sub.ndim - 2)), axis=1)
    hyp = out
    has = valid[:, 0]
    any_comp = np.any(computed, axis=1)
    m = todo & ~has & any_comp
    status[m] = "behind_camera"
    detail[m] = "every candidate puts an LED behind a camera"
    m = todo & ~any_comp
    status[m] = "no_solution"
    detail[m] = "the distance equation has no positive root (or the camera point did not converge)"
    sharp = todo & has & (np.abs(beta[:, 0]) > max_beta)
    status[sharp] = "ill_conditioned"
    detail[sharp] = [
        f"sharp beta: B seen {np.degrees(abs(b)):.1f} deg off the normal of A's rod (limit {np.degrees(max_beta):.1f})"
        for b in beta[sharp, 0]
    ]
    status[todo & has & ~sharp] = "ok"
    return hyp, todo & has


def _ray_array(rays, name):
    """Validate ``(N, 2, 3)`` or ``(2, 3)`` rays -> float64 ``(N, 2, 3)`` (not normalised yet)."""
    r = np.asarray(rays, dtype=np.float64)
    if r.ndim == 2:
        r = r[None]
    if r.ndim != 3 or r.shape[1:] != (2, 3):
        raise ValueError(f"{name}: expected shape (N, 2, 3) or (2, 3) [rays to L, R], got {np.shape(rays)}")
    return r


def _rays_soa(r):
    """(m, 2, 3) rays -> two unit (3, m) component arrays and a finite mask."""
    out = []
    ok = np.ones(r.shape[0], dtype=bool)
    for k in range(2):
        x = V.soa(r[:, k])
        nx = V.norm(x)
        good = np.isfinite(nx) & (nx > 0)
        ok &= good
        out.append(x / np.where(good, nx, np.nan))
    return out[0], out[1], ok


def closed_form(
    rays_a: ArrayLike,
    rays_b: ArrayLike,
    rig_a: Rig | RigGeometry,
    rig_b: Rig | RigGeometry,
    method: str = "exact",
    *,
    min_separation: float = MIN_SEPARATION_RAD,
    max_beta: float = MAX_BETA_RAD,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
) -> ClosedFormResult:
    """Every closed-form candidate pose of B in A from the four unit rays.

    Args:
        rays_a: (N, 2, 3) or (2, 3) rig A's rays to [B's L, B's R] (A's frame;
            need not be unit, must point towards the LEDs).
        rays_b: (N, 2, 3) or (2, 3) rig B's rays to [A's L, A's R] (B's frame).
        rig_a, rig_b: :class:`markercl.rig.Rig` or :class:`RigGeometry`
            (one per problem, batch size N, or shared).
        method: ``"exact"`` (default), ``"paper"`` or ``"paper_eq26"``
            (module docstring).
        min_separation: two rays of one image closer than this angle
            (radians) make the row ``"degenerate"``.
        max_beta: ``|beta|`` (eq. 6) above this makes the row
            ``"ill_conditioned"`` (B seen almost along A's rod).
        max_iter, tol: camera-point iteration of the exact method (``tol``
            on the predicted error of the unit camera-point ray).

    Returns:
        :class:`ClosedFormResult`; N = 1 for (2, 3) inputs. Statuses:
        ``ok``, ``ill_conditioned`` (finite pose), ``invalid_input``,
        ``degenerate``, ``behind_camera``, ``no_solution`` (NaN pose); see
        :data:`markercl.solver.status.STATUSES`.

    Raises:
        ValueError: an unknown method, rays of the wrong shape, batches of
            different sizes, or rig geometries of another batch size.

    Convention:
        Rig frames are the cameras' OpenCV frames; the pose maps B into A,
        ``X_a = R_ab X_b + t_ab`` (``docs/conventions.md``, "Poses").
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return _closed_form(rays_a, rays_b, rig_a, rig_b, method, min_separation, max_beta, max_iter, tol)


def _closed_form(rays_a, rays_b, rig_a, rig_b, method, min_separation, max_beta, max_iter, tol):
    ra = _ray_array(rays_a, "rays_a")
    rb = _ray_array(rays_b, "rays_b")
    if ra.shape[0] != rb.shape[0]:
        raise ValueError(f"rays_a has {ra.shape[0]} rows, rays_b {rb.shape[0]}")
    n = ra.shape[0]
    ga = as_geometry(rig_a, n, "rig_a")
    gb = as_geometry(rig_b, n, "rig_b")
    status = np.full(n, "", dtype=STATUS_DTYPE)
    detail = np.full(n, "", dtype=object)
    sep_a = np.empty(n)
    sep_b = np.empty(n)
    H = N_HYPOTHESES
    hyp = Hypotheses(
        R_ab=np.empty((n, H, 3, 3)),
        t_ab=np.empty((n, H, 3)),
        score=np.empty((n, H)),
        valid=np.empty((n, H), dtype=bool),
        beta=np.empty((n, H)),
        camera_point_a=np.empty((n, H, 3)),
        iterations=np.empty((n, H), dtype=np.int64),
        in_front=np.empty((n, H), dtype=bool),
    )
    finite = np.empty(n, dtype=bool)
    # blocks of CHUNK rows, from the input on: numpy temporaries of that size stay in cache
    # and in malloc's free lists, about twice as fast as whole-batch arrays
    for start in range(0, max(n, 1), CHUNK):
        blk = slice(start, min(start + CHUNK, n)) if n > CHUNK else slice(None)
        a1, a2, fa = _rays_soa(ra[blk])
        b1, b2, fb = _rays_soa(rb[blk])
        ga_k, gb_k = (ga.take(blk), gb.take(blk)) if n > CHUNK else (ga, gb)
        st, de = status[blk], detail[blk]  # views: set in place
        sa = sep_a[blk]
        sb = sep_b[blk]
        sa[:] = V.vec_angle(a1, a2)
        sb[:] = V.vec_angle(b1, b2)
        ok_in = fa & fb
        todo = ok_in.copy()
        if not ok_in.all():
            st[~ok_in] = "invalid_input"
            de[~ok_in] = "a ray is not finite or zero (pixel outside the invertible image, or missing)"
        close = ok_in & ~((sa >= min_separation) & (sb >= min_separation))
        if np.any(close):
            st[close] = "degenerate"
            de[close] = [
                f"LED images {min(x, y):.2e} rad apart in {'A' if x <= y else 'B'}'s image (limit {min_separation:.1e})"
                for x, y in zip(sa[close], sb[close])
            ]
            todo &= ~close
        if method.startswith("paper"):
            from markercl.solver.paper import paper_core

            fwd = (a1[2] > 0) & (a2[2] > 0) & (b1[2] > 0) & (b2[2] > 0)
            bad = todo & ~fwd
            st[bad] = "degenerate"
            de[bad] = "the paper's image-plane interpolation (eqs. 1-2) needs rays in front of the camera"
            todo &= fwd
            cores = paper_core(a1, a2, b1, b2, ga_k, gb_k, correction=(method == "paper_eq26"))
        else:
            cores = exact_core(a1, a2, b1, b2, ga_k, gb_k, max_iter=max_iter, tol=tol)
        views = Hypotheses(
            **{
                k: getattr(hyp, k)[blk]
                for k in ("R_ab", "t_ab", "score", "valid", "beta", "camera_point_a", "iterations", "in_front")
            }
        )
        _, finite[blk] = _finish(
            a1, a2, b1, b2, ga_k, gb_k, cores, st, de, max_beta, method == "exact", out=views, todo=todo
        )
    R_best = hyp.R_ab[:, 0].copy()
    t_best = hyp.t_ab[:, 0].copy()
    R_best[~finite] = np.nan
    t_best[~finite] = np.nan
    score = np.where(finite, hyp.score[:, 0], np.inf)
    return ClosedFormResult(
        method=method,
        R_ab=R_best,
        t_ab=t_best,
        status=status,
        detail=detail,
        score=score,
        alpha=sep_b,
        separation_a=sep_a,
        separation_b=sep_b,
        hypotheses=hyp,
    )


def consistency_score(
    rays_a: ArrayLike, rays_b: ArrayLike, rig_a: Rig | RigGeometry, rig_b: Rig | RigGeometry
) -> np.ndarray:
    """The cheapest check that four rays (and their L/R labels) belong to one pose.

    With noise sigma (radians, about sigma_px / f) a right labelling scores
    about ``sigma / 2`` (two redundant coordinates among eight). Note that
    swapping L and R in *both* images of symmetric rigs yields another nearly
    consistent pose (B turned about the line of sight by about 180 degrees);
    see ``docs/solver.md``.

    Args:
        rays_a, rays_b, rig_a, rig_b: as for :func:`closed_form`.

    Returns:
        (N,) the RMS angle (radians) between the four measured rays and those
        predicted by the best exact closed-form candidate; ``inf`` where there
        is none (wrong geometry, LED behind a camera).
    """
    return closed_form(rays_a, rays_b, rig_a, rig_b, "exact").score
