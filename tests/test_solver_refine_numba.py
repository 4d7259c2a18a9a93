"""The compiled one-pose refinement (``markercl.solver._refine_numba``) against the Python kernel.

The Python kernel (``markercl.solver._scalar.refine_one``) is the reference: the compiled one must
take the same Levenberg-Marquardt steps (the same iterations, the same converged flag, the same
statuses and details of ``solve_one``) and give the same pose, residual and covariance to
rounding (it forms ``J^T J`` in its own summation order, numpy's BLAS in another). Checked on the
seeded rigs of ``tests/test_solver_one.py``: radtan with rational and thin-prism terms, fisheye,
offset cameras, two candidates; noise-free, noisy and damaged observations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from markercl.solver import _scalar as S
from markercl.solver import solve_one
from tests.test_solver_one import RIGS, _damaged_problems

pytest.importorskip("numba")

POSE_REL = 1e-12
COV_REL = 1e-9


def _python(fn):
    before = S.set_compiled(False)
    try:
        return fn()
    finally:
        S.set_compiled(before)


@pytest.mark.parametrize("family", list(RIGS))
def test_solve_one_with_the_compiled_refinement_is_the_python_one(family):
    assert S._compiled_refine() is not None
    rigs = RIGS[family]
    rng = np.random.default_rng(list(RIGS).index(family) + 70)
    a, b, sig = _damaged_problems(rng, rigs, 120)
    statuses = set()
    for i in range(len(a)):
        where = f"{family}, row {i}"
        ref = _python(lambda: solve_one(a[i], b[i], *rigs, sig[i]))  # noqa: B023
        got = solve_one(a[i], b[i], *rigs, sig[i])
        statuses.add(ref.status)
        if ref.status == "inconsistent":
            # observations that fit no pose: the iterates wander, and rounding may send the two along
            # different ones; both must end unusable (tests/test_solver_one.py says more)
            assert got.status in ("inconsistent", "no_solution"), where
            continue
        assert (got.status, got.detail, got.iterations) == (ref.status, ref.detail, ref.iterations), where
        np.testing.assert_array_equal(got.hypotheses.valid, ref.hypotheses.valid, err_msg=where)
        if not np.all(np.isfinite(ref.t_ab)):
            assert not np.any(np.isfinite(got.t_ab)), where
            continue
        assert np.max(np.abs(got.t_ab - ref.t_ab)) <= POSE_REL * np.linalg.norm(ref.t_ab), where
        assert np.max(np.abs(got.R_ab - ref.R_ab)) <= POSE_REL, where
        assert got.residual_px == pytest.approx(ref.residual_px, rel=1e-9, abs=1e-12), where
        C = ref.covariance
        scale = np.sqrt(np.outer(np.diag(C), np.diag(C)))
        assert np.max(np.abs(got.covariance - C) / scale) <= COV_REL, where
    assert {"ok", "degenerate", "invalid_input"} <= statuses, statuses


def test_refine_one_failures_are_the_python_ones():
    """A start from which a point leaves a camera's model (behind it) gives no pose in both."""
    rigs = RIGS["offsets_fisheye"]
    rng = np.random.default_rng(4)
    a, b, sig = _damaged_problems(rng, rigs, 5)
    P = S.Problem(
        XB=S.leds(rigs[1]),
        XA=S.leds(rigs[0]),
        cam_a=rigs[0].camera,
        cam_b=rigs[1].camera,
        obs=(*a[0].ravel().tolist(), *b[0].ravel().tolist()),
        w=(2.0,) * 8,
    )
    eye = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    for t in ((0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.3, -0.2, 4.0)):
        ref = _python(lambda: S.refine_one(eye, t, P, 20, 1e-4))  # noqa: B023
        got = S.refine_one(eye, t, P, 20, 1e-4)
        assert (got.finite, got.converged, got.iterations) == (ref.finite, ref.converged, ref.iterations), t
        if ref.finite:
            np.testing.assert_allclose(got.t, ref.t, rtol=0, atol=1e-12 * max(1.0, math.hypot(*ref.t)))
        else:
            assert got.R is None and got.t is None and math.isnan(got.residual)
