"""A relative-pose problem from range and bearing measurements over time steps.

The problem of Zhou & Roumeliotis, Section III: two robots move and know
their own motion (ego-motion) in their own initial frames; at some time
steps they measure the distance between them and/or the bearing towards the
other. The unknown is robot 2's initial frame in robot 1's initial frame.

Convention (``docs/conventions.md``, Zhou-Roumeliotis paragraph)
-----------------------------------------------------------------
* ``R1_k[k], p1_k[k]``: robot 1's pose at step ``k`` in robot 1's initial
  frame, ``X_1init = R1_k[k] @ X_1k + p1_k[k]`` (the paper's
  ``{}^1_i C, {}^1 p_i`` with ``i = 2k + 1``); step 0 is the identity.
  ``R2_k, p2_k`` likewise for robot 2 in robot 2's initial frame.
* ``Measurement.d``: distance between the robots at that step (metres).
* ``Measurement.b1``: unit bearing from robot 1 to robot 2 in robot 1's
  step-k frame (the paper's ``{}^i b_j``); ``b2`` from robot 2 to robot 1 in
  robot 2's step-k frame. Bearings are stored in the step frames, so
  reordering time steps (Lemma 1) never touches them.
* The unknown ``(R_12, t_12)``: ``X_1init = R_12 @ X_2init + t_12``; the
  paper's ``(C, p)``.

With ``r_k = t_12 + R_12 @ p2_k[k] - p1_k[k]`` (robot 2 seen from robot 1 at
step k, in robot 1's initial frame) the measurement equations are::

    d_k = |r_k|,   R1_k[k] @ b1_k = r_k / |r_k|,   R_12 @ R2_k[k] @ b2_k = -r_k / |r_k|.

PROBLEM.json
------------
::

    {"robot1": [{"p": [x, y, z], "R": [[...], [...], [...]]}, ...],
     "robot2": [{"p": [x, y, z], "R": [[...], [...], [...]]}, ...],
     "measurements": [{"step": 0, "d": 1.7, "b1": [x, y, z], "b2": [x, y, z]},
                      {"step": 1, "d": 4.2}]}

Validation (each failure is an :class:`ProblemError` naming the file and the
field, e.g. ``measurements[1].b1``):

* rotations must be orthonormal with determinant +1 to within
  :data:`ROTATION_TOL` (max-abs of ``R^T R - I``); within it they are
  projected onto SO(3), beyond it refused;
* bearings must have unit norm to within :data:`UNIT_TOL`; within it they
  are renormalised, beyond it refused (a non-unit vector usually means a
  pixel or an unnormalised ray was given);
* step 0 of each robot must be the identity pose (to :data:`ROTATION_TOL`
  and :data:`ORIGIN_TOL_M`): poses are in each robot's *initial* frame;
* a step is an integer ``>= 0``, appears at most once, has at least one of
  ``d``, ``b1``, ``b2``, and both pose lists reach it;
* distances are finite and positive; unknown keys are refused (a typo such
  as ``"b3"`` would otherwise be silently ignored).

Whether the measurements form a *minimal* problem is checked by
:func:`markercl.minimal.reduce.reduce_problem`, not here: a problem with more
measurements is valid input to :mod:`markercl.minimal.ransac`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from markercl.errors import InputFileError
from markercl.geometry import project_to_so3
from markercl.minimal.taxonomy import WEIGHT

__all__ = [
    "ProblemError",
    "NotMinimalError",
    "Measurement",
    "Problem",
    "make_problem",
    "problem_from_dict",
    "problem_to_dict",
    "load_problem",
    "save_problem",
    "relative_vectors",
    "predict",
    "measurement_errors",
    "ROTATION_TOL",
    "UNIT_TOL",
    "ORIGIN_TOL_M",
]

#: max |R^T R - I| accepted (then projected onto SO(3)); JSON written with ~5 digits passes.
ROTATION_TOL = 1e-4
#: max | |b| - 1 | accepted for a bearing (then renormalised).
UNIT_TOL = 1e-4
#: max |p| accepted for the step-0 position, metres.
ORIGIN_TOL_M = 1e-6

_MEAS_KEYS = ("step", "d", "b1", "b2")
_POSE_KEYS = ("p", "R")
_TOP_KEYS = ("robot1", "robot2", "measurements")


class ProblemError(InputFileError):
    """A PROBLEM.json (or an in-memory problem) is malformed."""


class NotMinimalError(ProblemError):
    """The measurements do not give exactly the 6 constraints of a minimal problem."""


@dataclass(frozen=True)
class Measurement:
    """The measurements of one time step (any of them may be None)."""

    step: int
    d: float | None = None
    b1: np.ndarray | None = None  # (3,) unit, robot 1's step frame, towards robot 2
    b2: np.ndarray | None = None  # (3,) unit, robot 2's step frame, towards robot 1

    @property
    def kinds(self) -> frozenset:
        """The step set, e.g. ``frozenset({"d", "b1"})``."""
        return frozenset(k for k in ("d", "b1", "b2") if getattr(self, k) is not None)

    @property
    def n_constraints(self) -> int:
        """Scalar constraints of this step: 1 per distance, 2 per bearing."""
        return sum(WEIGHT[k] for k in self.kinds)


@dataclass(frozen=True)
class Problem:
    """Ego-motion of both robots plus the measurements (see module docstring).

    Shapes: ``R1_k (K1, 3, 3)``, ``p1_k (K1, 3)``, ``R2_k (K2, 3, 3)``,
    ``p2_k (K2, 3)``; ``measurements`` sorted by step. ``source`` names the
    file it came from (for error messages).
    """

    R1_k: np.ndarray
    p1_k: np.ndarray
    R2_k: np.ndarray
    p2_k: np.ndarray
    measurements: tuple
    source: str | None = None

    @property
    def steps(self) -> tuple[int, ...]:
        """The time step of each measurement, in order."""
        return tuple(m.step for m in self.measurements)

    @property
    def combination(self) -> tuple:
        """The step sets in time order (the input of the taxonomy)."""
        return tuple(m.kinds for m in self.measurements)

    @property
    def n_constraints(self) -> int:
        """Scalar constraints of all measurements (6 for a minimal problem)."""
        return sum(m.n_constraints for m in self.measurements)

    @property
    def atoms(self) -> tuple[tuple[int, str], ...]:
        """Every single measurement as ``(index into measurements, kind)``, in order."""
        return tuple(
            (i, k) for i, m in enumerate(self.measurements) for k in ("d", "b1", "b2") if getattr(m, k) is not None
        )

    def measurement(self, step: int) -> Measurement | None:
        """The measurement taken at time step ``step``, or ``None``."""
        for m in self.measurements:
            if m.step == step:
                return m
        return None

    def select(self, atoms: Iterable[tuple[int, str]]) -> Problem:
        """A problem with only the given atoms (``(index, kind)`` pairs) of this one."""
        keep: dict[int, dict] = {}
        for i, k in atoms:
            keep.setdefault(i, {})[k] = getattr(self.measurements[i], k)
        ms = tuple(Measurement(self.measurements[i].step, **kw) for i, kw in sorted(keep.items()))
        return Problem(self.R1_k, self.p1_k, self.R2_k, self.p2_k, ms, self.source)


# --------------------------------------------------------------------------- validation


def _fail(source, key, problem, cls=ProblemError):
    raise cls(source, problem, key)


def _number(x, source, key) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        _fail(source, key, f"expected a number, got {json.dumps(x)[:40]}")
    v = float(x)
    if not math.isfinite(v):
        _fail(source, key, f"expected a finite number, got {x}")
    return v


def _vector(x, source, key) -> np.ndarray:
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if not isinstance(x, (list, tuple)) or len(x) != 3:
        _fail(source, key, f"expected 3 numbers [x, y, z], got {json.dumps(x, default=str)[:60]}")
    return np.array([_number(v, source, f"{key}[{i}]") for i, v in enumerate(x)])


def _rotation(x, source, key) -> np.ndarray:
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if not isinstance(x, (list, tuple)) or len(x) != 3:
        _fail(source, key, "expected a 3x3 rotation matrix as 3 rows of 3 numbers")
    R = np.array([_vector(row, source, f"{key}[{i}]") for i, row in enumerate(x)])
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if err > ROTATION_TOL or det <= 0:
        _fail(
            source,
            key,
            f"not a rotation matrix (max |R^T R - I| = {err:.2g}, det = {det:.4g}; "
            f"tolerance {ROTATION_TOL:g}, det must be +1)",
        )
    return R if err <= 1e-14 else project_to_so3(R)  # leave valid input bit for bit


def _unit(x, source, key) -> np.ndarray:
    b = _vector(x, source, key)
    n = float(np.linalg.norm(b))
    if abs(n - 1.0) > UNIT_TOL:
        _fail(
            source,
            key,
            f"a bearing must be a unit vector, got norm {n:.6g} (tolerance {UNIT_TOL:g}; normalise the ray first)",
        )
    return b if abs(n - 1.0) <= 1e-15 else b / n


def _poses(x, source, key):
    if not isinstance(x, (list, tuple)) or len(x) == 0:
        _fail(source, key, 'expected a non-empty list of poses {"p": [x, y, z], "R": [[...], [...], [...]]}')
    Rs, ps = [], []
    for k, pose in enumerate(x):
        kk = f"{key}[{k}]"
        if not isinstance(pose, dict):
            _fail(source, kk, 'expected an object {"p": [x, y, z], "R": [[...], [...], [...]]}')
        extra = sorted(set(pose) - set(_POSE_KEYS))
        if extra:
            _fail(source, kk, f'unknown key(s) {extra} (a pose has "p" and "R")')
        for need in _POSE_KEYS:
            if need not in pose:
                _fail(source, kk, f'missing "{need}"')
        ps.append(_vector(pose["p"], source, f"{kk}.p"))
        Rs.append(_rotation(pose["R"], source, f"{kk}.R"))
    R0, p0 = Rs[0], ps[0]
    if np.max(np.abs(R0 - np.eye(3))) > ROTATION_TOL or np.linalg.norm(p0) > ORIGIN_TOL_M:
        _fail(
            source,
            f"{key}[0]",
            "step 0 must be the identity pose (R = I, p = 0): poses are given in each robot's own initial frame",
        )
    Rs[0], ps[0] = np.eye(3), np.zeros(3)
    return np.array(Rs), np.array(ps)


def _measurements(x, n1, n2, source):
    if not isinstance(x, (list, tuple)) or len(x) == 0:
        _fail(source, "measurements", 'expected a non-empty list of {"step": k, "d": ..., "b1": [...], "b2": [...]}')
    out = {}
    where = {}
    for n, m in enumerate(x):
        key = f"measurements[{n}]"
        if isinstance(m, Measurement):
            m = {"step": m.step, **{k: getattr(m, k) for k in ("d", "b1", "b2") if getattr(m, k) is not None}}
        if not isinstance(m, dict):
            _fail(source, key, 'expected an object {"step": k, "d": ..., "b1": [...], "b2": [...]}')
        extra = sorted(set(m) - set(_MEAS_KEYS))
        if extra:
            _fail(
                source,
                key,
                f'unknown key(s) {extra}; a measurement has "step" and any of "d", '
                f'"b1" (robot 1 -> robot 2), "b2" (robot 2 -> robot 1)',
            )
        if "step" not in m:
            _fail(source, key, 'missing "step"')
        step = m["step"]
        if isinstance(step, float) and step.is_integer():
            step = int(step)
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0:
            _fail(source, f"{key}.step", f"expected an integer >= 0, got {json.dumps(step, default=str)}")
        step = int(step)
        if step in where:
            _fail(
                source,
                f"{key}.step",
                f"step {step} appears twice (also {where[step]}); put all measurements of a step in one entry",
            )
        if step >= n1 or step >= n2:
            short = "robot1" if step >= n1 else "robot2"
            nn = n1 if step >= n1 else n2
            _fail(source, f"{key}.step", f'step {step} has no pose: "{short}" lists {nn} pose(s) (steps 0..{nn - 1})')
        d = b1 = b2 = None
        if m.get("d") is not None:
            d = _number(m["d"], source, f"{key}.d")
            if d <= 0:
                _fail(source, f"{key}.d", f"a distance must be positive, got {d}")
        if m.get("b1") is not None:
            b1 = _unit(m["b1"], source, f"{key}.b1")
        if m.get("b2") is not None:
            b2 = _unit(m["b2"], source, f"{key}.b2")
        if d is None and b1 is None and b2 is None:
            _fail(source, key, f'step {step} has no measurement (give at least one of "d", "b1", "b2")')
        where[step] = key
        out[step] = Measurement(step, d, b1, b2)
    return tuple(out[s] for s in sorted(out))


def problem_from_dict(obj: Any, source: str | PathLike | None = None) -> Problem:
    """Validate a parsed PROBLEM.json object (see module docstring) into a :class:`Problem`.

    Raises :class:`ProblemError` naming ``source`` and the faulty field.
    """
    source = None if source is None else str(source)
    if not isinstance(obj, dict):
        _fail(source, None, 'expected a JSON object with "robot1", "robot2", "measurements"')
    extra = sorted(set(obj) - set(_TOP_KEYS))
    if extra:
        _fail(source, None, f'unknown top-level key(s) {extra} (expected "robot1", "robot2", "measurements")')
    for need in _TOP_KEYS:
        if need not in obj:
            _fail(source, need, "missing")
    R1, p1 = _poses(obj["robot1"], source, "robot1")
    R2, p2 = _poses(obj["robot2"], source, "robot2")
    ms = _measurements(obj["measurements"], len(R1), len(R2), source)
    return Problem(R1, p1, R2, p2, ms, source)


def make_problem(
    robot1: tuple[ArrayLike, ArrayLike],
    robot2: tuple[ArrayLike, ArrayLike],
    measurements: Iterable[Measurement | dict],
    source: str | None = None,
) -> Problem:
    """Build a validated :class:`Problem` from arrays.

    ``robot1 = (R1_k (K1, 3, 3), p1_k (K1, 3))``, ``robot2`` likewise;
    ``measurements``: :class:`Measurement` objects or dicts as in PROBLEM.json.
    """

    def poses(rp):
        R, p = np.asarray(rp[0], float), np.asarray(rp[1], float)
        return [{"R": R[k], "p": p[k]} for k in range(len(R))]

    return problem_from_dict(
        {"robot1": poses(robot1), "robot2": poses(robot2), "measurements": list(measurements)}, source
    )


def load_problem(path: str | PathLike) -> Problem:
    """Read and validate a PROBLEM.json file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ProblemError(path, "file not found") from None
    except OSError as exc:
        raise ProblemError(path, f"cannot read: {exc.strerror or exc}") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProblemError(path, f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    return problem_from_dict(obj, path)


def problem_to_dict(problem: Problem) -> dict:
    """The PROBLEM.json object of a problem (inverse of :func:`problem_from_dict`)."""

    def poses(R, p):
        return [{"p": p[k].tolist(), "R": R[k].tolist()} for k in range(len(R))]

    ms = []
    for m in problem.measurements:
        e = {"step": m.step}
        if m.d is not None:
            e["d"] = float(m.d)
        for k in ("b1", "b2"):
            if getattr(m, k) is not None:
                e[k] = np.asarray(getattr(m, k)).tolist()
        ms.append(e)
    return {
        "robot1": poses(problem.R1_k, problem.p1_k),
        "robot2": poses(problem.R2_k, problem.p2_k),
        "measurements": ms,
    }


def save_problem(problem: Problem, path: str | PathLike) -> None:
    """Write a problem as PROBLEM.json."""
    Path(path).write_text(json.dumps(problem_to_dict(problem), indent=1) + "\n")


# --------------------------------------------------------------------------- measurement model


def relative_vectors(
    problem: Problem, R_12: ArrayLike, t_12: ArrayLike, steps: Sequence[int] | None = None
) -> np.ndarray:
    """``r_k = t_12 + R_12 p2_k[k] - p1_k[k]`` for the measured (or given) steps. ``-> (N, 3)``.

    ``r_k`` points from robot 1 to robot 2 at step k, in robot 1's initial frame.
    """
    steps = problem.steps if steps is None else steps
    s = np.asarray(steps, dtype=int)
    return t_12 + problem.p2_k[s] @ np.asarray(R_12).T - problem.p1_k[s]


def predict(problem: Problem, R_12: ArrayLike, t_12: ArrayLike) -> tuple[Measurement, ...]:
    """The measurements the pose ``(R_12, t_12)`` predicts, as :class:`Measurement` s.

    Same steps and kinds as ``problem.measurements``. Bearings are in the step
    frames, like the measured ones.
    """
    R_12 = np.asarray(R_12, float)
    out = []
    r = relative_vectors(problem, R_12, t_12)
    for m, rk in zip(problem.measurements, r):
        n = float(np.linalg.norm(rk))
        u = rk / n
        kw = {}
        if m.d is not None:
            kw["d"] = n
        if m.b1 is not None:
            kw["b1"] = problem.R1_k[m.step].T @ u
        if m.b2 is not None:
            kw["b2"] = -(problem.R2_k[m.step].T @ (R_12.T @ u))
        out.append(Measurement(m.step, **kw))
    return tuple(out)


def measurement_errors(problem: Problem, R_12: ArrayLike, t_12: ArrayLike, up_to_sign: bool = False) -> np.ndarray:
    """Per-atom errors of a pose, in ``problem.atoms`` order. ``-> (M,)``.

    A distance gives ``|d_pred - d|`` (metres), a bearing the angle between
    the predicted and the measured unit vector (radians). With
    ``up_to_sign=True`` a bearing is compared as a line (angle to the nearer
    of ``b`` and ``-b``), which is what the paper's polynomial equations
    enforce for solutions with a negative distance.
    """
    pred = predict(problem, R_12, t_12)
    errs = []
    for i, k in problem.atoms:
        meas = getattr(problem.measurements[i], k)
        got = getattr(pred[i], k)
        if k == "d":
            errs.append(abs(got - meas))
        else:
            # angle between unit vectors, stable everywhere: 2 atan2(|a - b|, |a + b|)
            a = 2.0 * math.atan2(float(np.linalg.norm(got - meas)), float(np.linalg.norm(got + meas)))
            errs.append(min(a, math.pi - a) if up_to_sign else a)
    return np.array(errs)
