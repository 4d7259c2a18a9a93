"""The measurement equations of a base system as a polynomial system (for homotopy and monodromy).

Zhou & Roumeliotis, Section III. Unknowns ``C = {}^1_2C``, ``p = {}^1p_2``;
with ``s_k = {}^1p_{2k+1}`` (robot 1's position at step k, frame {1}),
``q_k = {}^2p_{2k+2}`` (robot 2's, frame {2}) and ``r_k = p + C q_k - s_k``
(the vector from robot 1 to robot 2 at step k, frame {1}; eqs. 2, 3, 22-23 are
instances), each measurement at step ``k >= 1`` gives:

* ``d``: ``|r_k|^2 = d_k^2`` (one equation);
* ``b1`` (robot 1's bearing ``b_i``, frame {1}): ``r_k`` parallel to ``b_i``,
  written ``e^T r_k = 0`` for two vectors ``e`` spanning the plane normal to
  ``b_i`` (two equations; they hold for ``r_k = lambda b_i`` of either sign);
* ``b2`` (robot 2's bearing ``b_j``, frame {2}): ``C^T r_k`` parallel to
  ``b_j``: ``f^T C^T r_k = 0`` for two ``f`` normal to ``b_j``.

At the first step (``s_0 = q_0 = 0``, ``r_0 = p``): ``{d, b1}`` fixes ``p =
d12 b1`` (a parameter); ``{b1}`` gives ``p = lambda b1`` with the unknown
``lambda``; ``{d}`` alone leaves ``p`` unknown with ``|p|^2 = d12^2``. A
mutual bearing ``b2`` at the first step gives ``b1^T C f = 0``.

The rotation is a quaternion ``q = (w, x, y, z)``, ``C = Q(q) / (q^T q)``
with ``Q`` the usual quadratic form (``Q(q) = C`` for a unit quaternion), in
the affine chart ``a^T q = 1`` with a fixed random complex ``a``, written
``q = c + N z`` (``a^T c = 1``, ``a^T N = 0``) with three unknowns ``z``: every
real rotation is then one point (``q`` and ``-q`` are one point of the
chart), and no real rotation is at infinity except on a set of measure zero
(where ``Re a`` and ``Im a`` are both orthogonal to ``q``). Every equation above is
multiplied by ``q^T q`` to become polynomial. Distances enter squared
(parameters ``dd_k = d_k^2``), so that the parameters enter polynomially.

Solutions with ``q^T q = 0`` would be spurious; they are not on the component
that monodromy from a genuine solution explores, and the parameter homotopy
from genuine start solutions does not reach them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from markercl.minimal.polysys import CompiledSystem, Poly, PolyBuilder, compile_system, dot
from markercl.minimal.taxonomy import paper_notation

__all__ = ["Formulation", "formulation", "quat_matrix", "quat_from_matrix", "normal_pair", "chart_basis"]


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """``Q(q)`` for quaternions ``q (..., 4)`` (w, x, y, z): ``Q / (q^T q)`` is the rotation. ``-> (..., 3, 3)``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1),
        ],
        -2,
    )


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """A unit quaternion (w, x, y, z) of a rotation matrix (3, 3)."""
    K = np.array(
        [
            [R[0, 0] + R[1, 1] + R[2, 2], R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]],
            [R[2, 1] - R[1, 2], R[0, 0] - R[1, 1] - R[2, 2], R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]],
            [R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], R[1, 1] - R[0, 0] - R[2, 2], R[1, 2] + R[2, 1]],
            [R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1], R[2, 2] - R[0, 0] - R[1, 1]],
        ]
    )
    w, v = np.linalg.eigh(K)
    return v[:, -1]


def normal_pair(b: np.ndarray) -> np.ndarray:
    """Two orthonormal vectors spanning the plane normal to unit ``b (3,)``: ``(2, 3)``."""
    b = np.asarray(b, float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(b[0]) < 0.6 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(b, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(b, e1)])


def _Q(q: list[Poly]) -> list[list[Poly]]:
    w, x, y, z = q
    return [
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ]


def _matvec(Q, v):
    return [dot(row, v) for row in Q]


def _vecmat(v, Q):
    return [dot(v, [Q[i][j] for i in range(3)]) for j in range(3)]


def _homogenize(eq: Poly, yi: list[int], hi: int) -> Poly:
    """Multiply each term of ``eq`` by the power of ``h`` that makes it homogeneous in ``(y, h)``."""
    deg = {e: sum(e[i] for i in yi) for e in eq.terms}
    top = max(deg.values())
    out = {}
    for e, c in eq.terms.items():
        f = list(e)
        f[hi] += top - deg[e]
        out[tuple(f)] = c
    return Poly(out, eq.nvars)


def _step_kinds(comb) -> list[tuple[str, ...]]:
    return [tuple(k for k in ("d", "b1", "b2") if k in s) for s in comb]


def chart_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c (4,)``, ``N (4, 3)`` with ``a^T c = 1``, ``a^T N = 0``: the chart ``a^T q = 1`` is ``q = c + N z``."""
    a = np.asarray(a, dtype=complex)
    c = np.conj(a) / np.vdot(a, a).real
    _, _, vh = np.linalg.svd(a[None, :])
    N = np.conj(vh[1:]).T  # the null space of q -> a^T q (orthonormal columns)
    return c, N


@dataclass(frozen=True)
class Formulation:
    """A base system written as a square polynomial system (see the module docstring).

    Attributes:
        combination: the base combination (Table I form).
        system: the compiled polynomial system.
        first: the first step's case, ``"p"`` (p known), ``"lambda"`` (p =
            lambda b1) or ``"free"`` (p unknown).
        mutual: whether the first step has both bearings.
        chart: ``a (4,)``, the quaternion chart ``a^T q = 1``.
        patch: ``b (k + 1,)`` or None: the other unknowns ``y`` (``lambda`` or
            ``p``) in projective coordinates ``(Y, h)``, ``y = Y / h``, on the
            patch ``b^T (Y, h) = 1``.
    """

    combination: tuple
    system: CompiledSystem
    first: str
    mutual: bool
    chart: np.ndarray
    patch: np.ndarray | None = None

    @property
    def n_y(self) -> int:
        """Number of the unknowns besides the rotation (``lambda`` or ``p``)."""
        return {"p": 0, "lambda": 1, "free": 3}[self.first]

    def _to_unknowns(self, z: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.patch is None:
            return np.concatenate([z, y])
        h = 1.0 / (self.patch @ np.concatenate([y, [1.0]]))
        return np.concatenate([z, y * h, [h]])

    def y_values(self, x: np.ndarray) -> np.ndarray:
        """``y (N, k)`` (``lambda`` or ``p``) of unknown vectors ``x (N, n)``."""
        k = self.n_y
        y = x[:, 3 : 3 + k]
        return y / x[:, -1:] if self.patch is not None else y

    @property
    def notation(self) -> str:
        """The system's combination in the paper's notation (Table I)."""
        return paper_notation(self.combination)

    def quaternion(self, x: np.ndarray) -> np.ndarray:
        """``q = c + N z`` of unknown vectors ``x (N, n)`` -> ``(N, 4)``."""
        c, N = chart_basis(self.chart)
        return c[None, :] + x[:, :3] @ N.T

    # ------------------------------------------------------------------ parameters of an instance

    def parameters(self, data: dict) -> np.ndarray:
        """The parameter vector from named blocks ``data`` (see :meth:`instance_data`)."""
        P = np.zeros(self.system.n_params, dtype=np.result_type(*data.values()))
        for name, sl in self.system.blocks.items():
            P[sl] = np.ravel(data[name])
        return P

    def instance_data(
        self,
        u0: np.ndarray | None,
        p: np.ndarray | None,
        s: np.ndarray,
        q: np.ndarray,
        d: np.ndarray,
        u: np.ndarray,
        w: np.ndarray,
    ) -> dict:
        """Named parameter blocks of an instance in base form (scaled units).

        Args:
            u0: (3,) robot 1's bearing at the first step (frame {1}), or None.
            p: (3,) known position (first step ``{d, b1}``), or None.
            s: (K, 3) robot 1's positions per step (frame {1}); ``s[0] = 0``.
            q: (K, 3) robot 2's positions per step (frame {2}); ``q[0] = 0``.
            d: (K,) distances (entries without a distance ignored).
            u: (K, 3) robot 1's bearings in frame {1} (rows without ignored).
            w: (K, 3) robot 2's bearings in frame {2} (rows without ignored).
        """
        kinds = _step_kinds(self.combination)
        out: dict = {}
        if self.first == "lambda":
            out["u0"] = np.asarray(u0)
        elif self.first == "p":
            out["p"] = np.asarray(p)
        else:
            out["dd0"] = np.array([d[0] ** 2])
        if self.mutual:
            out["f0"] = normal_pair(w[0])
        for k in range(1, len(kinds)):
            out[f"s{k}"] = np.asarray(s[k])
            out[f"q{k}"] = np.asarray(q[k])
            if "d" in kinds[k]:
                out[f"dd{k}"] = np.array([d[k] ** 2])
            if "b1" in kinds[k]:
                out[f"e{k}"] = normal_pair(u[k])
            if "b2" in kinds[k]:
                out[f"f{k}"] = normal_pair(w[k])
        return out

    def random_instance(
        self, rng: np.random.Generator, near: dict | None = None, sigma: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """A random complex instance and one of its solutions: ``(P, x)``.

        The pose, the trajectories and the first bearing are random complex
        (``near`` + ``sigma`` times complex normal noise; ``near`` holds real
        values ``"quat" (4,)``, ``"p" (3,)``, ``"s", "q" (K, 3)``, missing ones
        are 0); the measurements are computed from them (squared distances,
        normal vectors orthogonal in the bilinear sense), so ``x`` solves
        ``F(x; P) = 0``.
        """

        def cn(*shape):
            return sigma * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)

        kinds = _step_kinds(self.combination)
        K = len(kinds)
        near = {} if near is None else near
        c, Nb = chart_basis(self.chart)
        qq = np.asarray(near.get("quat", np.zeros(4)), complex) + cn(4)
        qq = qq / (self.chart @ qq)
        z = np.conj(Nb).T @ (qq - c)
        C = quat_matrix(qq) / (qq @ qq)
        s = np.asarray(near.get("s", np.zeros((K, 3))), complex) + cn(K, 3)
        q = np.asarray(near.get("q", np.zeros((K, 3))), complex) + cn(K, 3)
        s[0] = q[0] = 0
        p_near = np.asarray(near.get("p", np.zeros(3)), complex)
        data: dict = {}
        if self.first == "lambda":
            lam = np.linalg.norm(p_near.real) + cn(1)[0]
            u0 = (p_near / max(np.linalg.norm(p_near.real), 1e-300) if np.any(p_near) else 0) + cn(3)
            p = lam * u0
            data["u0"] = u0
            x = self._to_unknowns(z, np.array([lam]))
        elif self.first == "p":
            p = p_near + cn(3)
            data["p"] = p
            x = z
        else:
            p = p_near + cn(3)
            data["dd0"] = np.array([p @ p])
            x = self._to_unknowns(z, p)

        def normals(v):
            E = cn(2, 3)
            return E - np.outer(E @ v, v) / (v @ v)

        if self.mutual:
            data["f0"] = normals(C.T @ p)
        for k in range(1, K):
            r = p + C @ q[k] - s[k]
            data[f"s{k}"], data[f"q{k}"] = s[k], q[k]
            if "d" in kinds[k]:
                data[f"dd{k}"] = np.array([r @ r])
            if "b1" in kinds[k]:
                data[f"e{k}"] = normals(r)
            if "b2" in kinds[k]:
                data[f"f{k}"] = normals(C.T @ r)
        return self.parameters(data), x

    def pose(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(C (N, 3, 3), p (N, 3))`` (complex) of solutions ``x (N, n)`` at parameters ``P``."""
        qq = self.quaternion(x)
        C = quat_matrix(qq) / np.einsum("ni,ni->n", qq, qq)[:, None, None]
        if self.first == "lambda":
            p = self.y_values(x) * P[self.system.blocks["u0"]][None, :]
        elif self.first == "p":
            p = np.broadcast_to(P[self.system.blocks["p"]], (len(x), 3))
        else:
            p = self.y_values(x)
        return C, p

    def unknowns_from_pose(self, C: np.ndarray, p: np.ndarray, P: np.ndarray) -> np.ndarray:
        """The unknown vector of a pose (inverse of :meth:`pose`), e.g. to check a formulation."""
        c, Nb = chart_basis(self.chart)
        qq = quat_from_matrix(C).astype(complex)
        qq = qq / (self.chart @ qq)
        z = np.conj(Nb).T @ (qq - c)  # N has orthonormal columns
        if self.first == "lambda":
            u0 = P[self.system.blocks["u0"]]
            return self._to_unknowns(z, np.array([(u0 @ p) / (u0 @ u0)]))
        if self.first == "p":
            return z
        return self._to_unknowns(z, np.asarray(p, complex))


_CACHE: dict = {}


def formulation(combination: Sequence[frozenset], chart: ArrayLike, patch: ArrayLike | None = None) -> Formulation:
    """The polynomial formulation of a base combination in the quaternion chart ``a^T q = 1`` (cached).

    Args:
        combination: a base combination (Table I form, first step with ``b1``
            or ``d``).
        chart: ``a (4,)`` complex.
        patch: ``b (k + 1,)`` complex or None: homogenise the unknowns ``y``
            besides the rotation (``lambda``, ``k = 1``, or ``p``, ``k = 3``) as
            ``(Y, h)`` on the patch ``b^T (Y, h) = 1``. Solutions with a large
            ``y`` (near infinity, where affine coordinates lose precision and
            the Jacobian degenerates) are then ordinary points; ignored when
            there is no ``y``.

    Raises:
        ValueError: for a first step without robot 1's bearing or a distance
            (base systems never start so) or a non-square system.
    """
    comb = tuple(frozenset(s) for s in combination)
    chart = np.asarray(chart, dtype=complex)
    patch = None if patch is None else np.asarray(patch, dtype=complex)
    key = (comb, chart.tobytes(), None if patch is None else patch.tobytes())
    if key in _CACHE:
        return _CACHE[key]
    kinds = _step_kinds(comb)
    k0 = set(kinds[0])
    if k0 in ({"d", "b1"}, {"d", "b1", "b2"}):
        first = "p"
    elif k0 in ({"b1"}, {"b1", "b2"}):
        first = "lambda"
    elif k0 == {"d"}:
        first = "free"
    else:
        raise ValueError(f"no formulation for a first step {sorted(k0)}")
    mutual = "b2" in k0
    ynames = {"p": [], "lambda": ["lam"], "free": ["px", "py", "pz"]}[first]
    if not ynames:
        patch = None
    if patch is not None and len(patch) != len(ynames) + 1:
        raise ValueError(f"the patch needs {len(ynames) + 1} coefficients, got {len(patch)}")
    unknowns = ["z1", "z2", "z3"] + ynames + (["h"] if patch is not None else [])
    params: list[tuple[str, int]] = []
    params += {"p": [("p", 3)], "lambda": [("u0", 3)], "free": [("dd0", 1)]}[first]
    if mutual:
        params.append(("f0", 6))
    for k in range(1, len(kinds)):
        params += [(f"s{k}", 3), (f"q{k}", 3)]
        if "d" in kinds[k]:
            params.append((f"dd{k}", 1))
        if "b1" in kinds[k]:
            params.append((f"e{k}", 6))
        if "b2" in kinds[k]:
            params.append((f"f{k}", 6))
    B = PolyBuilder(unknowns, params)
    cb, Nb = chart_basis(chart)
    zv = [B.x(n) for n in ("z1", "z2", "z3")]
    qv = [B.const(complex(cb[i])) + dot([B.const(complex(Nb[i, j])) for j in range(3)], zv) for i in range(4)]
    nq = dot(qv, qv)
    Q = _Q(qv)
    if first == "lambda":
        lam = B.x("lam")
        u0 = B.p("u0")
        p = [lam * c for c in u0]
    elif first == "p":
        p = B.p("p")
    else:
        p = [B.x("px"), B.x("py"), B.x("pz")]
    eqs = []
    if first == "free":
        dd0 = B.p("dd0")[0]
        eqs.append(dot(p, p) - dd0)
    if mutual:  # b1 + C b2 = 0 (eq. 1): (p or b1)^T C f = 0 for f normal to b2
        f0 = B.p("f0")
        lhs = u0 if first == "lambda" else p
        for j in range(2):
            eqs.append(dot(_vecmat(lhs, Q), f0[3 * j : 3 * j + 3]))
    d_first = None
    for k in range(1, len(kinds)):
        s, q = B.p(f"s{k}"), B.p(f"q{k}")
        ps = [a - b for a, b in zip(p, s)]  # p - s_k
        Cq = _matvec(Q, q)  # (q^T q) C q_k
        if "d" in kinds[k]:
            dd = B.p(f"dd{k}")[0]
            if first == "free":  # |p|^2 = dd0 substituted: one degree less
                eqs.append((dd0 - 2 * dot(p, s) + dot(s, s) + dot(q, q) - dd) * nq + 2 * dot(ps, Cq))
            elif first == "lambda":
                # lambda^2 |u0|^2 (q^T q) leads every distance equation; all but the first lose it by
                # subtracting the first (same solutions), so that they do not become dependent
                # for large lambda (an ill-conditioned Jacobian near infinity)
                eq = (dot(ps, ps) + dot(q, q) - dd) * nq + 2 * dot(ps, Cq)
                if d_first is None:
                    d_first = eq
                    eqs.append(eq)
                else:
                    eqs.append(eq - d_first)
            else:
                eqs.append((dot(ps, ps) + dot(q, q) - dd) * nq + 2 * dot(ps, Cq))
        if "b1" in kinds[k]:
            e = B.p(f"e{k}")
            for j in range(2):
                ej = e[3 * j : 3 * j + 3]
                eqs.append(dot(ej, ps) * nq + dot(ej, Cq))
        if "b2" in kinds[k]:
            f = B.p(f"f{k}")
            psQ = _vecmat(ps, Q)
            for j in range(2):
                fj = f[3 * j : 3 * j + 3]
                eqs.append(dot(psQ, fj) + dot(fj, q) * nq)
    if patch is not None:
        yi = [B.unknowns.index(n) for n in ynames]
        hi = B.unknowns.index("h")
        eqs = [_homogenize(eq, yi, hi) for eq in eqs]
        yh = [B.x(n) for n in ynames] + [B.x("h")]
        eqs.append(dot([B.const(complex(b)) for b in patch], yh) - 1.0)
    out = Formulation(comb, compile_system(eqs, B), first, mutual, chart, patch)
    _CACHE[key] = out
    return out
