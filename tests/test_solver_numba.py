"""The compiled one-pose closed form (``markercl.solver._closed_numba``) against the Python kernel.

The compiled kernel must give :func:`markercl.solver._scalar.closed_form_one`'s results bit for bit
(statuses, details, every candidate's pose, score, angle, iterations and flags), raise where it
raises, and change nothing in the LED choice; without numba the Python kernel runs.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from markercl.solver import _scalar as S
from markercl.solver.closedform import MAX_BETA_RAD, MAX_ITER, MIN_SEPARATION_RAD, TOL
from markercl.solver.problems import random_problems

pytest.importorskip("numba")

FAMILIES = {
    "paper": dict(),
    "asymmetric": dict(foot_range=(0.2, 0.8)),  # d_L != d_R
    "beyond": dict(foot_range=(-0.3, 1.3)),  # cameras beyond an LED: two roots
    "offsets": dict(max_offset=0.35, foot_range=(0.2, 0.8), axis_tilt=0.3),  # the vector iteration
    "far_sharp": dict(distance=(20.0, 60.0), cone_a=np.radians(80)),  # long range, sharp beta
}
ARGS = (MIN_SEPARATION_RAD, MAX_BETA_RAD, MAX_ITER, TOL)


def _identical(x, y) -> bool:
    """Equal to the last bit (NaN equal to NaN, signed zeros told apart), and of the same types."""
    if isinstance(x, float) and isinstance(y, float):
        return (x != x and y != y) or (x == y and math.copysign(1.0, x) == math.copysign(1.0, y))
    if isinstance(x, (tuple, list)) and isinstance(y, (tuple, list)):
        return type(x) is type(y) and len(x) == len(y) and all(_identical(a, b) for a, b in zip(x, y))
    return type(x) is type(y) and x == y


def _python(ra, rb, ga, gb, args=ARGS):
    try:
        return S.closed_form_one(ra, rb, ga, gb, *args)
    except (ArithmeticError, ValueError) as exc:
        return type(exc)


def _compiled(ra, rb, ga, gb, args=ARGS):
    try:
        rows = S.closed_form_rows([ra], [rb], ga, gb, *args)
        return S.unpack_row(rows[0], args[0], args[1])
    except (ArithmeticError, ValueError) as exc:
        return type(exc)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_the_compiled_closed_form_is_the_python_kernel_bit_for_bit(family):
    """Noisy, degenerate, garbage and non-finite rows, each with its own rig geometry."""
    assert S._compiled() is not None
    rng = np.random.default_rng(list(FAMILIES).index(family) + 40)
    P = random_problems(rng, 300, **FAMILIES[family])
    ra = P.rays_a + rng.normal(scale=3e-4, size=P.rays_a.shape)
    rb = P.rays_b + rng.normal(scale=3e-4, size=P.rays_b.shape)
    ra[::25, 1] = ra[::25, 0] + 1e-5  # degenerate (min_separation)
    rb[1::25] = rng.normal(size=rb[1::25].shape)  # garbage
    ra[2::25, 0] = np.nan  # invalid_input
    ra[3::25] = -ra[3::25]  # behind the camera
    rb[4::25, 0] = 0.0  # a zero ray
    statuses = set()
    for i in range(P.n):
        ga, gb = S.rig_floats(P.rig_a.take([i])), S.rig_floats(P.rig_b.take([i]))
        ref = _python(ra[i].tolist(), rb[i].tolist(), ga, gb)
        got = _compiled(ra[i].tolist(), rb[i].tolist(), ga, gb)
        assert _identical(got, ref) if not isinstance(ref, type) else got is ref, f"{family}, row {i}:\n{ref}\n{got}"
        statuses.add(ref if isinstance(ref, type) else ref[0])
    assert {"ok", "degenerate", "invalid_input"} <= statuses, statuses


def test_the_packed_layout_is_the_one_the_python_side_reads():
    """_scalar reads packed rows without importing numba: its copy of the layout must be the kernel's."""
    from markercl.solver import _closed_numba

    assert S.STATUS == _closed_numba.STATUS
    assert S._CAND == _closed_numba.CAND and _closed_numba.ROW == 3 + 2 * S._CAND
    assert S._geo(S.rig_floats(random_problems(np.random.default_rng(0), 1).rig_a)).shape == (_closed_numba.GEO,)


def test_several_rows_in_one_call_are_the_rows_one_by_one():
    rng = np.random.default_rng(3)
    P = random_problems(rng, 6, max_offset=0.2)
    ga, gb = S.rig_floats(P.rig_a.take([0])), S.rig_floats(P.rig_b.take([0]))
    ra, rb = P.rays_a.tolist(), P.rays_b.tolist()
    many = S.closed_forms(ra, rb, ga, gb, *ARGS)
    assert len(many) == 6
    for i in range(6):
        assert _identical(many[i], _python(ra[i], rb[i], ga, gb)), i


def test_where_the_python_kernel_divides_by_zero_the_compiled_one_raises_too():
    """A rig whose LEDs are both at its camera (d_L = d_R = 0): the camera-point start divides by zero."""
    rng = np.random.default_rng(5)
    P = random_problems(rng, 1)
    ga = S.rig_floats(P.rig_a.take([0]))
    flat = S.Rig1((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, True)
    ra, rb = P.rays_a[0].tolist(), P.rays_b[0].tolist()
    ref = _python(ra, rb, ga, flat)
    assert ref is ZeroDivisionError
    assert _compiled(ra, rb, ga, flat) is ZeroDivisionError


def test_the_led_choice_is_the_same_with_and_without_the_compiled_kernel():
    """Every field of choose_leds on simulated pairs (the two-blob fast path and the general path)."""
    from markercl.detect import DetectorConfig, choose_leds, detect_blobs
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    sc = SimConfig(frames=6, seed=11, distractors=(0, 1))
    rng = np.random.default_rng(sc.seed)
    cam_a, cam_b = make_camera(sc, "A", rng), make_camera(sc, "B", rng)
    scene = build_scene(sc, cam_a, cam_b, rng)
    cfg = DetectorConfig()
    frames = [render_frame(scene, k) for k in range(sc.frames)]
    blobs = [(detect_blobs(f.image_a, cfg), detect_blobs(f.image_b, cfg)) for f in frames]
    fast = [choose_leds(ba, bb, scene.rig_a, scene.rig_b, cfg) for ba, bb in blobs]
    before = S.set_compiled(False)
    try:
        assert S._compiled() is None
        slow = [choose_leds(ba, bb, scene.rig_a, scene.rig_b, cfg) for ba, bb in blobs]
    finally:
        S.set_compiled(before)
    assert sum(s.ok for s in slow) >= 4
    assert any(len(ba) > 2 or len(bb) > 2 for ba, bb in blobs)  # the general path too
    for k, (f, s) in enumerate(zip(fast, slow)):
        for name in ("status", "detail", "labels_by", "margin", "label_margin", "chi2", "residual_px", "n_hypotheses"):
            assert _identical(getattr(f, name), getattr(s, name)), (k, name)
        for name in ("uv_a", "uv_b", "R_ab", "t_ab", "rays_a", "rays_b", "index_a", "index_b"):
            np.testing.assert_array_equal(getattr(f, name), getattr(s, name), err_msg=f"{k} {name}")


# for the subprocess tests: a simulated 1600x1200 pair (scene and frame 0) from a seed
_SIM_PAIR = (
    "import numpy as np\n"
    "from markercl.sim.dataset import render_frame\n"
    "from markercl.sim.scene import SimConfig, build_scene, make_camera\n"
    "def sim_pair(seed, **extra):\n"
    "    c = SimConfig(frames=1, seed=seed, **extra); rng = np.random.default_rng(seed)\n"
    "    sc = build_scene(c, make_camera(c, 'A', rng), make_camera(c, 'B', rng), rng)\n"
    "    return sc, render_frame(sc, 0)\n"
)


def test_without_numba_the_python_kernel_solves():
    """numba missing (its import blocked) or switched off: the Python kernels (a pair detected and solved
    end to end), and numba is not imported by importing the solver, detection or the pipeline."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "from markercl.solver import _scalar as S\n"
        "from markercl.solver.problems import random_problems\n"
        "from markercl.solver import closed_form_one\n"
        "assert S._compiled() is None\n"
        "P = random_problems(np.random.default_rng(1), 1)\n"
        "cf = closed_form_one(P.rays_a[0], P.rays_b[0], P.rig_a, P.rig_b)\n"
        "assert cf.status[0] == 'ok', cf.status\n"
        "from markercl.pipeline import load_kernels, process_pair\n"
        "assert load_kernels() is False\n" + _SIM_PAIR + "sc, fr = sim_pair(3)\n"
        "r = process_pair(fr.image_a, fr.image_b, sc.rig_a, sc.rig_b)\n"
        "assert r.status == 'ok', (r.status, r.detail)\n"
        "assert 'numba' not in sys.modules or sys.modules['numba'] is None\n"
        "print('ok')\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    probe = (
        "import sys\n"
        "import markercl.solver, markercl.detect, markercl.pipeline\n"
        "from markercl.solver import _scalar as S\n"
        "print('numba' in sys.modules, S._compiled() is None)\n"
    )
    env = dict(os.environ, MARKERCL_NUMBA="0")
    out = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.split() == ["False", "True"], out.stderr


def test_a_batch_run_compiles_only_when_it_is_long_enough(monkeypatch):
    """numba's import is paid back only over thousands of frame pairs; MARKERCL_NUMBA overrides."""
    from markercl import frameloop

    monkeypatch.delenv("MARKERCL_NUMBA", raising=False)
    assert S.batch_choice(S.COMPILED_MIN_FRAMES - 1) is False
    assert S.batch_choice(S.COMPILED_MIN_FRAMES) is None  # the default: compiled when installed
    monkeypatch.setenv("MARKERCL_NUMBA", "1")
    assert S.batch_choice(10) is True
    monkeypatch.setenv("MARKERCL_NUMBA", "0")
    assert S.batch_choice(10**6) is False
    monkeypatch.delenv("MARKERCL_NUMBA")

    class Job:
        sequential = True

        def process(self, item, prior):
            return type("R", (), {"frame": item, "selection": None, "compiled": S._compiled() is not None})()

    seen = []
    assert S.set_compiled(None) is None
    frameloop.run_frames(range(3), 3, Job(), seen.append, workers=1)
    assert [r.compiled for r in seen] == [False] * 3  # a short run: the Python kernel
    assert S._USE_COMPILED[0] is None and S._compiled() is not None  # the setting is restored


def test_a_forked_batch_run_with_the_compiled_kernel_writes_the_same_poses(tmp_path, monkeypatch):
    """Two forked workers using the kernels the main process loaded: the bundled sample's poses, every field
    but the time, the same as with the Python code (the statuses and every text exactly, the numbers to
    1e-9: the compiled window pass and refinement sum in another order than numpy)."""
    from markercl.dataset import load_dataset
    from markercl.pipeline import SolveOptions, solve_dataset

    ds = load_dataset(Path(__file__).resolve().parents[1] / "data" / "sample")
    texts = []
    for flag in ("1", "0"):
        monkeypatch.setenv("MARKERCL_NUMBA", flag)
        out = tmp_path / f"poses_{flag}.csv"
        s = solve_dataset(ds, out, options=SolveOptions(workers=2))
        assert s.n_ok > 0
        rows = list(csv.reader(out.open()))
        drop = rows[0].index("time_ms")  # each frame's own time
        texts.append([r[:drop] + r[drop + 1 :] for r in rows])
    assert len(texts[0]) == len(texts[1])
    for i, (r1, r0) in enumerate(zip(*texts)):
        assert len(r1) == len(r0), i
        for c, (x1, x0) in enumerate(zip(r1, r0)):
            try:
                f1, f0 = float(x1), float(x0)
            except ValueError:
                assert x1 == x0, (i, texts[0][0][c])
                continue
            assert f1 == pytest.approx(f0, rel=1e-9, abs=1e-12, nan_ok=True), (i, texts[0][0][c])


def test_a_compiler_that_fails_falls_back_to_the_python_kernel_with_a_warning(monkeypatch):
    """numba installed but unable to compile (a version clash, an unwritable cache that then fails):
    one warning, and every closed form by the Python kernel, instead of every frame failing."""
    from markercl.solver import _closed_numba

    def broken(*args):
        raise RuntimeError("no LLVM today")

    monkeypatch.setattr(_closed_numba, "closed_forms", broken)
    S._load_compiled.cache_clear()
    try:
        with pytest.warns(UserWarning, match="Python kernel"):
            assert S._compiled() is None
        rng = np.random.default_rng(2)
        P = random_problems(rng, 1)
        ga, gb = S.rig_floats(P.rig_a), S.rig_floats(P.rig_b)
        got = S.closed_forms(P.rays_a.tolist(), P.rays_b.tolist(), ga, gb, *ARGS)
        assert _identical(got[0], _python(P.rays_a[0].tolist(), P.rays_b[0].tolist(), ga, gb))
    finally:
        monkeypatch.undo()
        S._load_compiled.cache_clear()
    assert S._compiled() is not None


def test_load_kernels_loads_every_compiled_kernel():
    from markercl.pipeline import load_kernels

    assert load_kernels() is True
    from markercl import camera
    from markercl.detect import _kernels

    assert S._load_compiled() is not None and S._load_refine() is not None
    assert camera._load_rays_kernel() is not None and _kernels.load() is not None


def test_after_load_kernels_no_frame_needs_another_compiled_version():
    """numba compiles a version per argument type (8/16 bits, read-only or writable, strided or not):
    load_kernels must compile every version frames need, so that none is compiled in the middle of a
    run (15 s for the window pass). In a fresh process, frames of every kind after load_kernels: no
    dispatcher gains a version."""
    code = (
        "import numpy as np\n"
        "from markercl.pipeline import load_kernels, process_pair\n"
        "assert load_kernels()\n"
        "from markercl import _camera_numba as C\n"
        "from markercl.detect import _window_numba as W, Roi, detect_blobs\n"
        "from markercl.solver import _closed_numba as CF, _refine_numba as R\n"
        "disp = [W.segment_window, W.grey_u8_levels, C.rays_radtan, R.refine, CF.closed_forms]\n"
        "before = [len(d.signatures) for d in disp]\n"
        + _SIM_PAIR
        + "for seed, extra in ((3, {}), (4, dict(distractors=(1, 2)))):\n"
        "    sc, fr = sim_pair(seed, **extra)\n"
        "    assert process_pair(fr.image_a, fr.image_b, sc.rig_a, sc.rig_b).status == 'ok'\n"
        "    ro = fr.image_a.copy(); ro.flags.writeable = False\n"
        "    for img in (ro, fr.image_a[:5], fr.image_a.astype(np.uint16) * 16):\n"
        "        detect_blobs(img)\n"
        "    detect_blobs(fr.image_a, roi=Roi(100, 100, 900, 700))\n"
        "after = [len(d.signatures) for d in disp]\n"
        "print(before == after, before, after)\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.startswith("True"), (out.stdout, out.stderr)
