"""Solver part of ``scripts/bench.py``: closed form, refinement, full solve, batched and one by one.

Geometry: the paper's rigs (baselines 0.831 / 0.757 m, cameras midway on the
rod) with a C905-like camera (``markercl.solver.problems.c905_like_camera``),
B at 3.5-6.5 m within 25 deg of each optical axis, roll within +-0.5 rad,
0.3 px Gaussian pixel noise; and, for the offset metric, rigs whose cameras
sit 35% of the baseline off their rods. Medians over repetitions of this
process's CPU time (one core's worth; the 2-core machine is shared), the main
two also in wall-clock time, in one process (``python scripts/bench.py solver``).

The one-pose part (:func:`one_pose`: ``solve_one`` / ``closed_form_one`` against
the batched calls with N = 1, interleaved round by round) also runs alone::

    python scripts/bench_solver.py --one-pose [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from markercl.rig import Rig
from markercl.solver import CameraModel, RigGeometry, closed_form, closed_form_one, refine, solve, solve_one
from markercl.solver.problems import c905_like_camera, visible_problems

SIGMA_PX = 0.3


def _median_time(f, reps: int, clock=time.process_time) -> float:
    """Median over ``reps`` runs of ``f``; by default CPU time of this process (one core's worth:
    the machine is shared, and wall time would also count the other jobs' time slices)."""
    ts = []
    for _ in range(reps):
        t0 = clock()
        f()
        ts.append(clock() - t0)
    return float(np.median(ts))


def _problem(n, rig_a, rig_b, seed):
    rng = np.random.default_rng(seed)
    P, uv_a, uv_b = visible_problems(
        rng, n, rig_a, rig_b, distance=(3.5, 6.5), cone_a=np.radians(25), cone_b=np.radians(25), roll=0.5
    )
    uv_a = uv_a + rng.normal(scale=SIGMA_PX, size=uv_a.shape)
    uv_b = uv_b + rng.normal(scale=SIGMA_PX, size=uv_b.shape)
    return P, uv_a, uv_b, rig_a.camera.rays_from_pixels(uv_a), rig_b.camera.rays_from_pixels(uv_b)


def run(quick: bool) -> list[tuple[str, float, str]]:
    cam = c905_like_camera()
    rig_a = Rig("A", cam, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
    rig_b = Rig("B", cam, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])
    # cameras 35% of the baseline off their rods (0.29 and 0.26 m), upwards and backwards
    off_a = Rig("A", cam, L=[-0.4155, 0.2, 0.2], R=[0.4155, 0.2, 0.2])
    off_b = Rig("B", cam, L=[-0.3785, 0.19, 0.17], R=[0.3785, 0.19, 0.17])
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    n_batch = 20_000 if quick else 100_000
    n_loop = 300 if quick else 2000
    reps = 3 if quick else 7
    out = []

    P, uv_a, uv_b, ra, rb = _problem(n_batch, rig_a, rig_b, 1)
    cf = closed_form(ra, rb, ga, gb)
    assert np.all(cf.status == "ok")
    t = _median_time(lambda: closed_form(ra, rb, ga, gb), reps)
    out.append(
        (
            "solver_batch_poses_per_s",
            n_batch / t,
            f"exact closed form, N={n_batch}, {np.mean(cf.hypotheses.iterations[:, 0]):.2f} camera-point "
            f"iterations on average (CPU time)",
        )
    )
    t = _median_time(lambda: closed_form(ra, rb, ga, gb), reps, clock=time.perf_counter)
    out.append(("solver_batch_poses_per_s_wall", n_batch / t, "the same, wall-clock time"))
    t1 = _median_time(lambda: [closed_form(ra[i], rb[i], ga, gb) for i in range(n_loop)], max(1, reps // 2))
    out.append(("solver_loop_poses_per_s", n_loop / t1, f"the same, called once per pose (N=1), {n_loop} poses"))
    t = _median_time(lambda: closed_form(ra, rb, ga, gb, "paper"), reps)
    out.append(("solver_paper_batch_poses_per_s", n_batch / t, f"the paper's eqs. 1-18, N={n_batch}"))

    Po, uvo_a, uvo_b, rao, rbo = _problem(n_batch, off_a, off_b, 2)
    go_a, go_b = RigGeometry.from_rig(off_a), RigGeometry.from_rig(off_b)
    cfo = closed_form(rao, rbo, go_a, go_b)
    t = _median_time(lambda: closed_form(rao, rbo, go_a, go_b), reps)
    out.append(
        (
            "solver_offsets_batch_poses_per_s",
            n_batch / t,
            f"exact closed form, cameras 35% of d off the rods, N={n_batch}, "
            f"{np.mean(cfo.hypotheses.iterations[:, 0]):.2f} iterations on average",
        )
    )

    w = np.full((n_batch, 2), 1.0 / SIGMA_PX)
    model = CameraModel(cam)
    rr = refine(cf.R_ab, cf.t_ab, uv_a, uv_b, ga, gb, model, model, w, w)
    t = _median_time(lambda: refine(cf.R_ab, cf.t_ab, uv_a, uv_b, ga, gb, model, model, w, w), max(1, reps // 2))
    out.append(
        (
            "refine_poses_per_s",
            n_batch / t,
            f"LM on 4 LED reprojections from the exact closed form incl. covariance, N={n_batch}, "
            f"{np.mean(rr.iterations):.2f} steps on average (CPU time)",
        )
    )
    t = _median_time(
        lambda: refine(cf.R_ab, cf.t_ab, uv_a, uv_b, ga, gb, model, model, w, w),
        max(1, reps // 2),
        clock=time.perf_counter,
    )
    out.append(("refine_poses_per_s_wall", n_batch / t, "the same, wall-clock time"))

    t = _median_time(lambda: (cam.rays_from_pixels(uv_a), cam.rays_from_pixels(uv_b)), max(1, reps // 2))
    out.append(
        (
            "rays_from_pixels_poses_per_s",
            n_batch / t,
            "Camera.rays_from_pixels for the 4 LEDs of a pose (part of solve; camera model, not the solver)",
        )
    )
    t = _median_time(lambda: solve(uv_a, uv_b, rig_a, rig_b, sigma_px=SIGMA_PX), max(1, reps // 2))
    out.append(
        (
            "solve_poses_per_s",
            n_batch / t,
            f"solve(): pixels -> rays -> closed form -> refinement -> status, N={n_batch}",
        )
    )
    t1 = _median_time(lambda: [solve(uv_a[i], uv_b[i], rig_a, rig_b) for i in range(n_loop // 2)], 1)
    out.append(("solve_loop_poses_per_s", (n_loop // 2) / t1, "solve() once per pose (N=1)"))
    out += one_pose(uv_a, uv_b, ra, rb, rig_a, rig_b, quick)
    return out


def _interleaved(fa, fb, reps: int) -> tuple[list[float], list[float]]:
    """CPU times of ``fa`` and ``fb``, one after the other in each of ``reps`` rounds (paired)."""
    ta, tb = [], []
    for _ in range(reps):
        t0 = time.process_time()
        fa()
        t1 = time.process_time()
        fb()
        t2 = time.process_time()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
    return ta, tb


def _spread(x) -> str:
    return f"{min(x):.3g}-{max(x):.3g}"


def one_pose(uv_a, uv_b, ra, rb, rig_a, rig_b, quick: bool) -> list[tuple[str, float, str]]:
    """The one-pose fast path (solve_one, closed_form_one) against the batched calls with N = 1,
    interleaved: medians over the rounds of the time per pose, their spread, and the median of the
    paired ratios. "as process_pair" is the pipeline's call: the LED selection's closed form and rays
    handed over, so the solver's part is the refinement, the covariance and the statuses."""
    n = 100 if quick else 300
    reps = 5 if quick else 9
    sig = np.full((n, 2, 2), SIGMA_PX)
    cfs = [closed_form(ra[i], rb[i], rig_a, rig_b) for i in range(n)]
    calls = {
        "as_process_pair": (
            lambda i: solve(
                uv_a[i][None],
                uv_b[i][None],
                rig_a,
                rig_b,
                sig[i][None],
                closed_form_init=cfs[i],
                rays=(ra[i][None], rb[i][None]),
            ),  # fmt: skip
            lambda i: solve_one(uv_a[i], uv_b[i], rig_a, rig_b, sig[i], closed_form_init=cfs[i], rays=(ra[i], rb[i])),
            "refinement, covariance and statuses (the closed form and rays given, as process_pair gives them)",
        ),
        "closed_form_refine_cov": (
            lambda i: solve(uv_a[i][None], uv_b[i][None], rig_a, rig_b, sig[i][None], rays=(ra[i][None], rb[i][None])),
            lambda i: solve_one(uv_a[i], uv_b[i], rig_a, rig_b, sig[i], rays=(ra[i], rb[i])),
            "closed form, refinement, covariance and statuses (rays given)",
        ),
        "closed_form": (
            lambda i: closed_form(ra[i], rb[i], rig_a, rig_b),
            lambda i: closed_form_one(ra[i], rb[i], rig_a, rig_b),
            "the exact closed form alone",
        ),
        "from_pixels": (
            lambda i: solve(uv_a[i], uv_b[i], rig_a, rig_b, SIGMA_PX),
            lambda i: solve_one(uv_a[i], uv_b[i], rig_a, rig_b, SIGMA_PX),
            "pixels -> rays (Camera.rays_from_pixels, the same in both) -> closed form -> refinement",
        ),
    }
    out = []
    for name, (batched, one, what) in calls.items():
        one(0), batched(0)  # warm up (imports, caches)
        tb, to = _interleaved(lambda: [batched(i) for i in range(n)], lambda: [one(i) for i in range(n)], reps)  # noqa: B023
        us_b = [1e6 * t / n for t in tb]
        us_o = [1e6 * t / n for t in to]
        ratio = [b / o for b, o in zip(tb, to)]
        out.append(
            (
                f"one_pose_{name}_us",
                float(np.median(us_o)),
                f"solve_one/closed_form_one, us per pose (CPU), {_spread(us_o)} over {reps} rounds of {n}: {what}",
            )
        )
        out.append(
            (
                f"one_pose_{name}_batched_us",
                float(np.median(us_b)),
                f"the batched call with N = 1, same rounds interleaved, {_spread(us_b)}",
            )
        )
        out.append(
            (
                f"one_pose_{name}_speedup",
                float(np.median(ratio)),
                f"median of the {reps} paired ratios batched / one-pose, {_spread(ratio)}",
            )
        )
    return out


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one-pose", action="store_true", help="only the one-pose part")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args(argv)
    if args.one_pose:
        cam = c905_like_camera()
        rig_a = Rig("A", cam, L=[-0.4155, 0, 0], R=[0.4155, 0, 0])
        rig_b = Rig("B", cam, L=[-0.3785, 0, 0], R=[0.3785, 0, 0])
        _, uv_a, uv_b, ra, rb = _problem(300, rig_a, rig_b, 1)
        rows = one_pose(uv_a, uv_b, ra, rb, rig_a, rig_b, args.quick)
    else:
        rows = run(args.quick)
    for name, value, note in rows:
        print(f"{name:<40} {value:>12.4g}  {note}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
