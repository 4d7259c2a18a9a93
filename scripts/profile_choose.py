#!/usr/bin/env python
"""Where the LED choice of a two-blob pair spends its time: its parts timed in a hot loop (issue 16).

On the simulated pair of ``scripts/bench_detect.py`` (``SimConfig(frames=1, seed=3)``, two blobs per
image, one core), each part called ``--reps`` times in a row:

* ``choose_leds`` whole, with the closed form compiled (numba, the ``fast`` extra) and with its
  Python kernel (``markercl._compiled.set_compiled(False)``);
* the two ray computations (``Camera.rays_from_few_pixels`` of each image's two blobs);
* the four labelings' closed forms: one call of the compiled kernel
  (``_scalar.closed_form_rows``) and four calls of the Python kernel (``_scalar.closed_form_one``);
* the chosen labeling's one-row ``ClosedFormResult`` from its candidates (both kernels' candidates
  are the same; the compiled row is first unpacked into them, ``_scalar.unpack_row``);
* the rest: the whole choice minus its rays, closed forms and result (the hard rules, sigmas,
  chi-squares, labels, the ``LedSelection``).

Each figure is the median over ``--runs`` runs of the per-run medians, with the lowest and highest
run. Without numba the compiled rows are left out.

``--general REV``: the general path instead (more than two blobs in an image), timed against git
revision ``REV`` alternately pass by pass in one process (``scripts/_revision.py``): the pairs of
``scripts/bench_solve.py``'s simulated dataset (48 frames, seed 5, zero or one distractor per image)
whose blobs, detected as ``process_pair`` detects them (``markercl.detect.pair.detect_pair``), are
not two per image. Each repetition calls ``choose_leds`` on every such pair, once with each
revision (the order reversed every other repetition), in CPU time of the thread; per run: the median
microseconds per call of each, and the median of the paired ratios new / old. The outputs of the
two are checked to be the same, field by field, first.

``--process-pair REV``: ``process_pair`` on all 48 of those pairs (images in memory) with the
detections taken out (``detect_blobs`` looked up from a table filled by the first call, in both
revisions), alternately with ``REV`` pair by pair (the order reversed every other time), in CPU time
of the thread: per run the median over the pairs of each pair's median, for all pairs, those with two
blobs per image and those with more, and the median of the pairs' paired ratios. Usage::

    python scripts/profile_choose.py [--runs 5] [--reps 2000]
    python scripts/profile_choose.py --general 21f9b11 [--runs 5] [--reps 200]
    python scripts/profile_choose.py --process-pair 21f9b11 [--runs 5] [--reps 20]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _parts import median_us, report  # noqa: E402


def _pair():
    """The blobs of compare_speed's simulated pair (two LEDs per image), its rigs and the configuration."""
    import compare_speed

    from markercl.detect import DetectorConfig, detect_blobs

    img_a, img_b, rig_a, rig_b = compare_speed._pair()
    cfg = DetectorConfig()
    return detect_blobs(img_a, cfg), detect_blobs(img_b, cfg), rig_a, rig_b, cfg


def one_run(reps: int) -> dict[str, float]:
    from markercl.detect import choose_leds
    from markercl.detect.identify import LABELINGS
    from markercl.detect.select import _pair_const
    from markercl.solver import _scalar as S
    from markercl.solver.closedform import MAX_BETA_RAD, MAX_ITER, MIN_SEPARATION_RAD, TOL
    from markercl.solver.one import _closed_form_result

    ba, bb, rig_a, rig_b, cfg = _pair()
    sel = choose_leds(ba, bb, rig_a, rig_b, cfg)
    assert sel.ok and sel.n_hypotheses == 4, sel.status
    pc = _pair_const(rig_a, rig_b, cfg)
    ga, gb = pc.const_a.geometry, pc.const_b.geometry
    ra, rb = sel.rays_a.tolist(), sel.rays_b.tolist()
    # the four labelings' rays, as the choice orders them
    rows_a = [(ra[::-1] if sa else ra) for sa, _ in LABELINGS]
    rows_b = [(rb[::-1] if sb else rb) for _, sb in LABELINGS]
    uv_a, uv_b = ba.uv.tolist(), bb.uv.tolist()
    args = (MIN_SEPARATION_RAD, MAX_BETA_RAD, MAX_ITER, TOL)
    compiled = S._compiled() is not None
    out: dict[str, float] = {}
    if compiled:
        out["choose_leds_compiled_us"] = median_us(lambda: choose_leds(ba, bb, rig_a, rig_b, cfg), reps)
    before = S.set_compiled(False)
    try:
        out["choose_leds_python_us"] = median_us(lambda: choose_leds(ba, bb, rig_a, rig_b, cfg), reps)
    finally:
        S.set_compiled(before)
    out["two_ray_computations_us"] = median_us(
        lambda: (rig_a.camera.rays_from_few_pixels(uv_a), rig_b.camera.rays_from_few_pixels(uv_b)), reps
    )
    out["four_closed_forms_python_us"] = median_us(
        lambda: [S.closed_form_one(a, b, ga, gb, *args) for a, b in zip(rows_a, rows_b)], reps
    )
    py = S.closed_form_one(rows_a[0], rows_b[0], ga, gb, *args)
    out["result_from_candidates_us"] = median_us(lambda: _closed_form_result(*py), reps)
    out["rest_python_us"] = (
        out["choose_leds_python_us"]
        - out["two_ray_computations_us"]
        - out["four_closed_forms_python_us"]
        - out["result_from_candidates_us"]
    )
    if compiled:
        out["four_closed_forms_compiled_us"] = median_us(
            lambda: S.closed_form_rows(rows_a, rows_b, ga, gb, *args), reps
        )
        row = S.closed_form_rows(rows_a[:1], rows_b[:1], ga, gb, *args)[0]
        out["unpack_row_us"] = median_us(lambda: S.unpack_row(row, args[0], args[1]), reps)
        out["rest_compiled_us"] = (
            out["choose_leds_compiled_us"]
            - out["two_ray_computations_us"]
            - out["four_closed_forms_compiled_us"]
            - out["unpack_row_us"]
            - out["result_from_candidates_us"]
        )
    return out


def _table(command: str, runs: list[dict[str, float]], load_before: float, load_after: float) -> None:
    """:func:`_parts.report` with three decimals (milliseconds and ratios)."""
    report(command, runs, load_before, load_after, head=("figure", "median"), digits=3)


def _general_pairs(tmp: Path) -> tuple[list, object, object, object]:
    """The blobs of the bench's simulated pairs that take the general path, with the rigs and config."""
    import bench_solve

    from markercl.dataset import load_dataset
    from markercl.detect import DetectorConfig
    from markercl.detect.pair import detect_pair
    from markercl.frames import pair_frames, read_image

    bench_solve._simulate(tmp / "ds", 48)
    ds = load_dataset(tmp / "ds")
    cfg = DetectorConfig()
    out = []
    for p in pair_frames(ds).pairs:
        d = detect_pair(read_image(p.image_a), read_image(p.image_b), ds.rig_a, ds.rig_b, cfg)
        if (len(d.blobs_a), len(d.blobs_b)) != (2, 2) and min(len(d.blobs_a), len(d.blobs_b)) >= 2:
            out.append((d.blobs_a, d.blobs_b))
    return out, ds.rig_a, ds.rig_b, cfg


def _differing_field(x, y) -> str | None:
    """The first field of two ``LedSelection`` that differs (arrays bit for bit, NaN equal), or None."""
    for f in x.__dataclass_fields__:
        u, v = getattr(x, f), getattr(y, f)
        if f == "closed_form":
            if (u is None) != (v is None) or (u is not None and not np.array_equal(u.R_ab, v.R_ab, equal_nan=True)):
                return f
        elif isinstance(u, np.ndarray):
            if not (u.shape == v.shape and np.array_equal(u, v, equal_nan=True)):
                return f
        elif u != v and not (isinstance(u, float) and u != u and v != v):
            return f
    return None


def general_against(rev: str, runs: int, reps: int) -> int:
    """``--general REV``: the general path's paired timing against ``rev`` (module docstring)."""
    import statistics
    import tempfile
    import time

    from _revision import load_revision, markercl_modules, use

    import markercl.detect

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="markercl-profile-choose-") as tmp:
        pairs, rig_a, rig_b, cfg = _general_pairs(Path(tmp))
    old_mods, new_mods = load_revision(rev), markercl_modules()
    revs = {"old": (old_mods["markercl.detect"], old_mods), "new": (markercl.detect, new_mods)}
    for a, b in pairs:  # the same outputs first (and numba's load, the rigs' caches)
        sel = {}
        for tag, (det, mods) in revs.items():
            use(mods)
            sel[tag] = det.choose_leds(a, b, rig_a, rig_b, cfg)
        use(new_mods)
        bad = _differing_field(sel["old"], sel["new"])
        if bad:
            print(f"outputs differ ({bad}) on a pair of {len(a)}+{len(b)} blobs")
            return 1
    rows = []
    for _ in range(runs):
        t = {"old": [], "new": []}
        for i in range(reps):
            for tag in ("old", "new") if i % 2 == 0 else ("new", "old"):
                det, mods = revs[tag]
                use(mods)
                c0 = time.thread_time()
                for a, b in pairs:
                    det.choose_leds(a, b, rig_a, rig_b, cfg)
                t[tag].append(1e6 * (time.thread_time() - c0) / len(pairs))
        use(new_mods)
        rows.append(
            {
                f"choose_leds_general_{rev}_us": statistics.median(t["old"]),
                "choose_leds_general_new_us": statistics.median(t["new"]),
                "new_over_old": statistics.median([n / o for n, o in zip(t["new"], t["old"])]),
            }
        )
        print(", ".join(f"{k} {v:.3f}" for k, v in rows[-1].items()), flush=True)
    load1 = os.getloadavg()
    print(f"{len(pairs)} pairs with more than two blobs in an image, {reps} alternating repetitions per run")
    _table(f"python scripts/profile_choose.py --general {rev} --runs {runs} --reps {reps}", rows, load0[0], load1[0])
    return 0


def process_pair_against(rev: str, runs: int, reps: int) -> int:
    """``--process-pair REV``: ``process_pair`` without its detections, paired against ``rev`` (module
    docstring)."""
    import statistics
    import tempfile
    import time

    import bench_solve
    import cv2
    from _revision import load_revision, markercl_modules, use

    from markercl.dataset import load_dataset
    from markercl.frames import pair_frames, read_image

    cv2.setNumThreads(1)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="markercl-profile-choose-") as tmp:
        bench_solve._simulate(Path(tmp) / "ds", 48)
        ds = load_dataset(Path(tmp) / "ds")
        imgs = [(read_image(p.image_a), read_image(p.image_b)) for p in pair_frames(ds).pairs]
    revs = {"old": load_revision(rev), "new": markercl_modules()}
    for mods in revs.values():  # each revision's detect_blobs looked up (the same blobs for both)
        pair_mod = mods["markercl.detect.pair"]
        real, table = pair_mod.detect_blobs, {}

        def looked_up(image, config, roi=None, limits=None, real=real, table=table):
            key = (id(image), roi)
            if key not in table:
                table[key] = real(image, config, roi=roi, limits=limits)
            return table[key]

        pair_mod.detect_blobs = looked_up
    process = {tag: mods["markercl.pipeline"].process_pair for tag, mods in revs.items()}
    n_blobs = []
    for a, b in imgs:  # fills the tables, loads numba, checks the results agree
        res = {}
        for tag in ("old", "new"):
            use(revs[tag])
            res[tag] = process[tag](a, b, ds.rig_a, ds.rig_b)
        use(revs["new"])
        if res["old"].status != res["new"].status or not np.array_equal(
            res["old"].t_ab, res["new"].t_ab, equal_nan=True
        ):
            print("the two revisions' results differ")
            return 1
        n_blobs.append((len(res["new"].blobs_a), len(res["new"].blobs_b)))
    groups = {
        "all": list(range(len(imgs))),
        "2+2": [k for k, n in enumerate(n_blobs) if n == (2, 2)],
        "more": [k for k, n in enumerate(n_blobs) if n != (2, 2)],
    }
    rows = []
    for _ in range(runs):
        t = {"old": [[] for _ in imgs], "new": [[] for _ in imgs]}
        for i in range(reps):
            for k, (a, b) in enumerate(imgs):
                for tag in ("old", "new") if (i + k) % 2 == 0 else ("new", "old"):
                    use(revs[tag])
                    c0 = time.thread_time()
                    process[tag](a, b, ds.rig_a, ds.rig_b)
                    t[tag][k].append(1e3 * (time.thread_time() - c0))
        use(revs["new"])
        med = {tag: [statistics.median(x) for x in v] for tag, v in t.items()}
        ratio = [statistics.median([n / o for n, o in zip(t["new"][k], t["old"][k])]) for k in range(len(imgs))]
        row = {}
        for name, ks in groups.items():
            row[f"{name}_{rev}_ms"] = statistics.median([med["old"][k] for k in ks])
            row[f"{name}_new_ms"] = statistics.median([med["new"][k] for k in ks])
            row[f"{name}_new_over_old"] = statistics.median([ratio[k] for k in ks])
        rows.append(row)
        print(", ".join(f"{k} {v:.3f}" for k, v in row.items()), flush=True)
    load1 = os.getloadavg()
    print(
        f"{len(imgs)} pairs ({len(groups['2+2'])} with two blobs per image, {len(groups['more'])} with more), "
        f"{reps} alternating repetitions per run"
    )
    _table(
        f"python scripts/profile_choose.py --process-pair {rev} --runs {runs} --reps {reps}", rows, load0[0], load1[0]
    )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--reps", type=int, default=None, help="default 2000 (200 with --general, 20 with --process-pair)")
    ap.add_argument("--general", metavar="REV", help="time the general path against git revision REV")
    ap.add_argument("--process-pair", metavar="REV", help="time process_pair without detections against REV")
    args = ap.parse_args(argv)
    if args.general:
        return general_against(args.general, args.runs, args.reps or 200)
    if args.process_pair:
        return process_pair_against(args.process_pair, args.runs, args.reps or 20)
    args.reps = args.reps or 2000
    load0 = os.getloadavg()
    one_run(20)  # numba's import and the kernel's load, the caches of the rigs
    runs = [one_run(args.reps) for _ in range(args.runs)]
    load1 = os.getloadavg()
    report(f"python scripts/profile_choose.py --runs {args.runs} --reps {args.reps}", runs, load0[0], load1[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
