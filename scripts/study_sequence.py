#!/usr/bin/env python
"""Studies of ``markercl solve --sequence`` against the per-pair solver (issue 15, docs/sequence.md).

``accuracy``
    Simulated 1600x1200 sequences at 30 fps, smooth relative motion (mean 1 m/s; B's yaw
    +-40, pitch +-20, roll +-50 deg give about 30 deg/s), rigs 3.5-6.5 m apart, rendered in
    memory (the images ``markercl simulate`` writes), each frame pair through
    :func:`markercl.pipeline.process_pair` (detection and the per-pair solve, what every worker
    of ``markercl solve`` does), then through :class:`markercl.sequence.SequenceStage` (what the
    main process of ``markercl solve --sequence`` does). Runs:

    ``sync``       synchronised cameras
    ``dim``        synchronised, dim LEDs (brightness 0.12): pixel noise dominates
    ``offset15``   rig B's camera 15 ms after rig A's
    ``occlude20``  synchronised, one LED hidden in 20 % of the images

    Position errors against the truth at each row's timestamp (rig A's image time); NEES of the
    position (3 dof) with the smoother's covariance.

``speed DATASET``
    ``markercl solve DATASET`` and ``markercl solve DATASET --sequence`` (same workers),
    alternated ``--repeats`` times in this process's children: frame pairs per second of each
    and their ratio per repetition.

``memory``
    Peak resident memory of ``markercl solve --sequence`` (a child process, ``getrusage``) on
    labelled centroids (``--centroids``) of 1 000 and 10 000 frames, and of
    ``markercl solve --sequence`` on tiny (160x120) image datasets of the same lengths, which
    runs the whole detection path.

``backends``
    The two smoothers (GTSAM's iSAM2, scipy's ``least_squares``) on one synthetic pixel stream
    (exact projections of a smooth trajectory plus 0.3 px noise, 15 ms offset): error, NEES,
    time per frame.

Usage::

    python scripts/study_sequence.py accuracy --frames 300 --seeds 1,2,3
    python scripts/study_sequence.py speed /tmp/seq_ds --repeats 3
    python scripts/study_sequence.py memory
    python scripts/study_sequence.py backends --seeds 1,2,3

Each prints a Markdown table and the command that made it.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # small matrices: one BLAS thread
    os.environ.setdefault(_v, "1")

import argparse
import multiprocessing as mp
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MOTION = dict(
    motion="smooth", fps=30.0, speed=1.0, yaw=(-40.0, 40.0), pitch=(-20.0, 20.0), roll=(-50.0, 50.0), mocap=False
)
RUNS = {
    "sync": dict(),
    "dim": dict(led_brightness=0.12),
    "offset15": dict(camera_offset_ms=15.0),
    "occlude20": dict(occlude=0.2),
}


# ------------------------------------------------------------------ accuracy
def _scene(name: str, frames: int, seed: int, width: int = 1600, height: int = 1200):
    from markercl.sim.scene import SimConfig, build_scene, make_camera

    cfg = SimConfig(frames=frames, seed=seed, width=width, height=height, **MOTION, **RUNS[name])
    cam_a = make_camera(cfg, "A", np.random.default_rng([seed, 1]))
    cam_b = make_camera(cfg, "B", np.random.default_rng([seed, 1, 1]))
    return build_scene(cfg, cam_a, cam_b, np.random.default_rng([seed, 2]))


def run_accuracy(args) -> dict:
    from dataclasses import replace

    from markercl.pipeline import SolveOptions, process_pair
    from markercl.sequence import SequenceOptions, SequenceStage
    from markercl.sim.dataset import render_frame
    from markercl.sim.scene import relative_speeds

    name, frames, seed, motion_noise = args
    scene = _scene(name, frames, seed)
    tr = scene.trajectory
    R_true, t_true = tr.relative_at(scene.frame_times)
    v_s, w_s = relative_speeds(tr.a_params, tr.b_params)
    per_pair, rows, occluded = [], [], []
    stage = SequenceStage(scene.rig_a, scene.rig_b, SequenceOptions(motion_noise=motion_noise), rows.append)
    opts = SolveOptions()
    t_pp = t_seq = 0.0
    for k in range(frames):
        fr = render_frame(scene, k)
        occluded.append(bool(np.any(fr.reason == "occluded")))
        t0 = time.perf_counter()
        res = process_pair(fr.image_a, fr.image_b, scene.rig_a, scene.rig_b, opts, frame=str(k))
        ta, tb = float(scene.frame_times[k]), float(scene.frame_times_b[k])
        res = replace(res, timestamp=ta, time_a=ta, time_b=tb, skew=tb - ta)
        t1 = time.perf_counter()
        per_pair.append(res)
        stage.push(res)
        t_seq += time.perf_counter() - t1
        t_pp += t1 - t0
    t1 = time.perf_counter()
    stage.close()
    t_seq += time.perf_counter() - t1

    def err(results):
        e = np.full(frames, np.nan)
        nees = np.full(frames, np.nan)
        for r in results:
            k = int(r.frame)
            if r.has_pose and r.status in ("ok", "partial"):
                d = r.t_ab - t_true[k]
                e[k] = np.linalg.norm(d)
                if r.covariance is not None:
                    nees[k] = d @ np.linalg.solve(r.covariance[3:, 3:], d)
        return e, nees

    e_pp, nees_pp = err(per_pair)
    e_sq, nees_sq = err(rows)
    status = np.array([r.status for r in sorted(rows, key=lambda r: int(r.frame))])
    return dict(
        name=name,
        seed=seed,
        frames=frames,
        e_pp=e_pp,
        e_sq=e_sq,
        nees_pp=nees_pp,
        nees_sq=nees_sq,
        status=status,
        occluded=np.array(occluded),
        speed=v_s / tr.period,
        ang_speed=np.degrees(w_s / tr.period),
        range=np.linalg.norm(t_true, axis=1),
        ms_pp=1e3 * t_pp / frames,
        ms_seq=1e3 * t_seq / frames,
        summary=stage.summary.text(),
    )


def _med(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def accuracy(argv) -> int:
    ap = argparse.ArgumentParser(prog="study_sequence.py accuracy")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--only", default=",".join(RUNS))
    ap.add_argument("--motion-noise", default="1,1", help="ANG,LIN or auto (as markercl solve)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    names = [n for n in a.only.split(",") if n]
    mn = "auto" if a.motion_noise == "auto" else tuple(float(x) for x in a.motion_noise.split(","))
    jobs = [(n, a.frames, s, mn) for n in names for s in seeds]
    with mp.get_context("fork").Pool(a.workers) as pool:
        results = pool.map(run_accuracy, jobs, chunksize=1)
    print(f"`python scripts/study_sequence.py accuracy {' '.join(argv)}`\n")
    print(
        "| run | seed | speed m/s, deg/s | per-pair median mm (frames) | sequence median mm, same frames | gain | "
        "sequence all frames mm (frames) | NEES mean (per pair) | smoother |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        both = np.isfinite(r["e_pp"]) & np.isfinite(r["e_sq"])
        pp, sq = _med(r["e_pp"][both]), _med(r["e_sq"][both])
        print(
            f"| {r['name']} | {r['seed']} | {r['speed']:.2f}, {r['ang_speed']:.0f} | {1e3 * _med(r['e_pp']):.3f} "
            f"({int(np.isfinite(r['e_pp']).sum())}) | {1e3 * sq:.3f} | {pp / sq:.2f} | {1e3 * _med(r['e_sq']):.3f} "
            f"({int(np.isfinite(r['e_sq']).sum())}) | {np.nanmean(r['nees_sq']):.2f} "
            f"({np.nanmean(r['nees_pp']):.1f}) | {r['ms_seq']:.1f} ms/frame |"
        )
    # the targets, per seed and their spread
    print()
    by = {}
    for r in results:
        by.setdefault(r["name"], []).append(r)
    lines = []
    if "sync" in by:
        g = []
        for r in by["sync"]:
            both = np.isfinite(r["e_pp"]) & np.isfinite(r["e_sq"])
            g.append(_med(r["e_sq"][both]) / _med(r["e_pp"][both]))
        lines.append(f"sync: sequence / per-pair median error {_spread(g)} (target <= 1.05)")
    if "dim" in by:
        g = []
        for r in by["dim"]:
            both = np.isfinite(r["e_pp"]) & np.isfinite(r["e_sq"])
            g.append(_med(r["e_pp"][both]) / _med(r["e_sq"][both]))
        lines.append(f"dim (pixel noise dominates): gain per-pair / sequence {_spread(g)}")
    if "offset15" in by and "sync" in by:
        within, vs_pp = [], []
        sync = {r["seed"]: r for r in by["sync"]}
        for r in by["offset15"]:
            s = sync.get(r["seed"])
            if s is not None:
                within.append(_med(r["e_sq"]) / _med(s["e_sq"]))
            both = np.isfinite(r["e_pp"]) & np.isfinite(r["e_sq"])
            vs_pp.append(_med(r["e_pp"][both]) / _med(r["e_sq"][both]))
        lines.append(f"offset15: sequence / synchronised sequence {_spread(within)} (target <= 1.5)")
        lines.append(f"offset15: per-pair / sequence {_spread(vs_pp)} (target >= 5)")
    if "occlude20" in by:
        cov, ratio = [], []
        for r in by["occlude20"]:
            occ = r["occluded"]
            got = np.isfinite(r["e_sq"])
            cov.append(float(got[occ].mean()))
            ratio.append(_med(r["e_sq"][occ]) / _med(r["e_sq"][~occ]))
        lines.append(f"occlude20: frames with a hidden LED that get a pose {_spread(cov, pct=True)} (target >= 95 %)")
        lines.append(f"occlude20: their median error / fully observed frames' {_spread(ratio)} (target <= 3)")
    nees = [float(np.nanmean(r["nees_sq"])) for r in results]
    lines.append(f"NEES (position, 3 dof) mean per run {_spread(nees)} (target 1.5-6)")
    for ln in lines:
        print(f"* {ln}")
    for r in results:
        print(f"  {r['name']} seed {r['seed']}: {r['summary']}", file=sys.stderr)
    return 0


def _spread(vals, pct: bool = False) -> str:
    v = np.asarray(vals, dtype=np.float64)
    f = (lambda x: f"{100 * x:.1f} %") if pct else (lambda x: f"{x:.3g}")
    return f"median {f(np.median(v))} (runs: {', '.join(f(x) for x in v)})"


# ------------------------------------------------------------------ speed
def speed(argv) -> int:
    ap = argparse.ArgumentParser(prog="study_sequence.py speed")
    ap.add_argument("dataset")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    rates = {"per-pair": [], "sequence": []}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(a.repeats):
            for kind in ("per-pair", "sequence"):
                out = Path(tmp) / f"{kind}{rep}.csv"
                cmd = [sys.executable, "-m", "markercl", "solve", a.dataset, "-o", str(out), "-q", "-j", str(a.workers)]
                if kind == "sequence":
                    cmd.append("--sequence")
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, cwd=tmp)
                dt = time.perf_counter() - t0
                n = sum(1 for _ in open(out)) - 1
                rates[kind].append(n / dt)
    ratio = np.array(rates["sequence"]) / np.array(rates["per-pair"])
    print(f"`python scripts/study_sequence.py speed {' '.join(argv)}`\n")
    print("| repetition | per-pair pairs/s | --sequence pairs/s | ratio |")
    print("|---|---|---|---|")
    for i in range(a.repeats):
        print(f"| {i + 1} | {rates['per-pair'][i]:.1f} | {rates['sequence'][i]:.1f} | {ratio[i]:.2f} |")
    print(f"\n* ratio {_spread(ratio)} (target >= 0.5)")
    return 0


# ------------------------------------------------------------------ memory
def _peak_rss_mb(cmd, cwd) -> float:
    """Peak resident set of a child process (and its workers), MB."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    script = (
        "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", script, *cmd], check=True, cwd=cwd, capture_output=True, text=True)
    del before
    return int(out.stdout.strip().splitlines()[-1]) / 1024.0


def _centroid_dataset(path: Path, frames: int, seed: int = 1) -> Path:
    """A dataset folder (calibrations, timestamps, no images) and labelled centroids with 0.3 px noise."""
    import yaml

    from markercl.io.calibration import save_camera
    from markercl.sim.scene import project_leds

    scene = _scene("offset15", frames, seed)
    path.mkdir(parents=True, exist_ok=True)
    for cam, name in zip(scene.cameras, ("cam_a.yaml", "cam_b.yaml")):
        save_camera(cam, path / name)
    for d in ("a", "b"):
        (path / d).mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    ta, tb = scene.frame_times, scene.frame_times_b
    with open(path / "timestamps_a.csv", "w") as fa, open(path / "timestamps_b.csv", "w") as fb:
        fa.write("frame,timestamp\n")
        fb.write("frame,timestamp\n")
        for k in range(frames):
            fa.write(f"{k:06d},{float(ta[k])!r}\n")
            fb.write(f"{k:06d},{float(tb[k])!r}\n")
    Ra, pa = scene.trajectory.relative_at(ta)
    Rb, pb = scene.trajectory.relative_at(tb)
    with open(path / "centroids.csv", "w") as f:
        f.write("frame,camera,marker,u,v,sigma_px\n")
        for k in range(frames):
            va = project_leds(scene.rig_a, scene.rig_b, Ra[k], pa[k])
            vb = project_leds(scene.rig_a, scene.rig_b, Rb[k], pb[k])
            for ci, v in ((0, va), (1, vb)):
                for m in range(2):
                    u, vv = v.uv_px[ci, m] + 0.3 * rng.standard_normal(2)
                    f.write(f"{k:06d},{'AB'[ci]},{'LR'[m]},{u:.4f},{vv:.4f},0.3\n")

    def rig(r, cam, folder):
        return {
            "camera": cam,
            "images": folder,
            "markers": {"L": [float(x) for x in r.L], "R": [float(x) for x in r.R]},
            "timestamps": f"timestamps_{folder}.csv",
        }

    doc = {"rigs": {"A": rig(scene.rig_a, "cam_a.yaml", "a"), "B": rig(scene.rig_b, "cam_b.yaml", "b")}}
    (path / "dataset.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def memory(argv) -> int:
    ap = argparse.ArgumentParser(prog="study_sequence.py memory")
    ap.add_argument("--frames", default="1000,10000")
    ap.add_argument("--images", action="store_true", help="also tiny image datasets (the detection path)")
    a = ap.parse_args(argv)
    counts = [int(x) for x in a.frames.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            ds = _centroid_dataset(Path(tmp) / f"c{n}", n)
            cmd = [sys.executable, "-m", "markercl", "solve", str(ds), "--centroids", str(ds / "centroids.csv")]
            cmd += ["-o", str(Path(tmp) / f"c{n}.csv"), "-q", "--sequence"]
            t0 = time.perf_counter()
            rss = _peak_rss_mb(cmd, tmp)
            rows.append(("centroids, --sequence", n, rss, time.perf_counter() - t0))
        if a.images:
            for n in counts:
                ds = Path(tmp) / f"i{n}"
                subprocess.run(
                    [sys.executable, "-m", "markercl", "simulate", str(ds), "-n", str(n), "--resolution", "160x120"]
                    + ["--motion", "smooth", "--fps", "30", "--speed", "1", "--no-mocap", "-q", "--distance", "3.5,6.5"]
                    + ["--camera-offset-ms", "15", "--margin", "5"],
                    check=True,
                    cwd=tmp,
                    capture_output=True,
                )
                cmd = [sys.executable, "-m", "markercl", "solve", str(ds), "-o", str(Path(tmp) / f"i{n}.csv"), "-q"]
                cmd += ["--sequence", "-j", "2"]
                t0 = time.perf_counter()
                rss = _peak_rss_mb(cmd, tmp)
                rows.append(("160x120 images, --sequence, 2 workers", n, rss, time.perf_counter() - t0))
    print(f"`python scripts/study_sequence.py memory {' '.join(argv)}`\n")
    print("| input | frames | peak RSS MB | seconds |")
    print("|---|---|---|---|")
    for kind, n, rss, s in rows:
        print(f"| {kind} | {n} | {rss:.0f} | {s:.1f} |")
    for kind in dict.fromkeys(r[0] for r in rows):
        v = [r for r in rows if r[0] == kind]
        if len(v) >= 2:
            print(
                f"\n* {kind}: {v[-1][1]} frames / {v[0][1]} frames peak memory {v[-1][2] / v[0][2]:.3f} (target <= 1.2)"
            )
    return 0


# ------------------------------------------------------------------ backends
def run_backend(args) -> dict:
    from markercl.geometry import so3_exp
    from markercl.sequence.gtsam_smoother import GtsamSmoother
    from markercl.sequence.smoother import FixedLagSmoother, Observation
    from markercl.sim.scene import project_leds

    kind, seed, frames = args
    scene = _scene("offset15", frames, seed)
    rng = np.random.default_rng([seed, 9])
    ta, tb = scene.frame_times, scene.frame_times_b
    R_true, p_true = scene.trajectory.relative_at(ta)
    Rb, pb = scene.trajectory.relative_at(tb)
    cls = GtsamSmoother if kind == "gtsam" else FixedLagSmoother
    sm = cls(scene.rig_a, scene.rig_b, 1.0, 1.0, lag=10)
    e, nees = [], []
    t_total = 0.0
    for k in range(frames):
        obs = []
        for ci, (R, p, t) in enumerate(((R_true[k], p_true[k], ta[k]), (Rb[k], pb[k], tb[k]))):
            v = project_leds(scene.rig_a, scene.rig_b, R, p)
            for m in range(2):
                obs.append(Observation(ci, m, v.uv_px[ci, m] + 0.3 * rng.standard_normal(2), 0.3, float(t)))
        pose = (R_true[0] @ so3_exp(rng.normal(0, 0.002, 3)), p_true[0] + rng.normal(0, 0.005, 3)) if k == 0 else None
        t0 = time.perf_counter()
        out = sm.add(k, float(ta[k]), obs, pose=pose)
        if k == frames - 1:
            out += sm.flush()
        t_total += time.perf_counter() - t0
        for n in out:
            d = n.p - p_true[n.key]
            e.append(np.linalg.norm(d))
            nees.append(d @ np.linalg.solve(n.covariance[3:6, 3:6], d))
    return dict(kind=kind, seed=seed, e=np.median(e), nees=float(np.mean(nees)), ms=1e3 * t_total / frames)


def backends(argv) -> int:
    ap = argparse.ArgumentParser(prog="study_sequence.py backends")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--seeds", default="1,2,3")
    a = ap.parse_args(argv)
    res = []
    for s in [int(x) for x in a.seeds.split(",")]:
        for kind in ("gtsam", "scipy"):  # alternated: the same machine load for both
            res.append(run_backend((kind, s, a.frames)))
    print(f"`python scripts/study_sequence.py backends {' '.join(argv)}`\n")
    print("| smoother | seed | median position error mm | NEES mean | ms per frame |")
    print("|---|---|---|---|---|")
    for r in res:
        print(f"| {r['kind']} | {r['seed']} | {1e3 * r['e']:.3f} | {r['nees']:.2f} | {r['ms']:.1f} |")
    g = [r["ms"] for r in res if r["kind"] == "gtsam"]
    sc = [r["ms"] for r in res if r["kind"] == "scipy"]
    print(f"\n* scipy / GTSAM time per frame {_spread(np.array(sc) / np.array(g))}")
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    cmds = {"accuracy": accuracy, "speed": speed, "memory": memory, "backends": backends}
    if not argv or argv[0] not in cmds:
        print(__doc__)
        return 2
    return cmds[argv[0]](argv[1:])


if __name__ == "__main__":
    raise SystemExit(main())
