"""``markercl solve``: image pairs to relative poses."""

from __future__ import annotations

import math
import os
from pathlib import Path

import click

from markercl.cli._detector_options import detector_config, detector_options


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def capped_workers(workers: int | None) -> tuple[int | None, str | None]:
    """``--workers`` capped at the usable cores (more processes than cores only compete), and a note."""
    cores = usable_cores()
    if workers is not None and workers > cores:
        return cores, f"--workers {workers} is more than the {cores} usable cores: using {cores}"
    return workers, None


class _FirstOfEachStatus:
    """Stands in the rerun logger's place to remember one frame of each status (for the summary line)."""

    def __init__(self, inner=None):
        self.inner = inner
        self.first: dict[str, tuple[str, str]] = {}

    def log_frame(self, res) -> None:
        self.first.setdefault(res.status, (res.frame, res.detail))
        if self.inner is not None:
            self.inner.log_frame(res)

    def __getattr__(self, name: str):
        # everything else the pipeline asks of a logger (log_smoothed for --sequence) goes to rerun's
        inner = self.__dict__.get("inner")
        if inner is None:
            raise AttributeError(name)
        return getattr(inner, name)


def none_solved_line(statuses, first: dict[str, tuple[str, str]]) -> str | None:
    """One line when no frame got a pose: how many failed, why, and the first frame's detail; else None."""
    n = sum(statuses.values())
    if n == 0 or statuses.get("ok", 0):
        return None
    why = ", ".join(f"{v} {k}" for k, v in sorted(statuses.items(), key=lambda kv: (-kv[1], kv[0])))
    line = f"no frame solved: {why}"
    if len(statuses) == 1:
        (status,) = statuses
        if status in first:
            frame, detail = first[status]
            line += f" (e.g. frame {frame}: {detail})" if detail else f" (e.g. frame {frame})"
    return line


def _positive(ctx, param, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise click.BadParameter(f"must be a positive number of pixels, got {value}")
    return value


def _sequence_options(lag, max_gap, motion_noise, smoother):
    from markercl.errors import MarkerclError
    from markercl.sequence import SequenceOptions

    text = str(motion_noise).strip().lower()
    if text == "auto":
        mn = "auto"
    else:
        try:
            mn = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise click.BadParameter(
                f"expected ANGULAR,LINEAR or auto, got {motion_noise!r}", param_hint="'--motion-noise'"
            ) from None
    try:
        return SequenceOptions(lag=lag, max_gap=max_gap, motion_noise=mn, smoother=smoother)
    except MarkerclError as exc:
        raise click.BadParameter(str(exc)) from None


@click.command("solve")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option(
    "--out",
    "-o",
    type=click.Path(path_type=Path),
    default=None,
    help="Output file. Default: poses.csv (or poses.tum with --format tum) in the current folder. A .mcap, .db3 "
    "(ROS 2) or .bag (ROS 1) file is a poses bag (PoseWithCovarianceStamped), with the CSV of every row beside it "
    "(poses.mcap -> poses.csv).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "tum"]),
    default="csv",
    show_default=True,
    help="csv: one row per frame pair with status; tum: TUM trajectory of the frames with a pose.",
)
@click.option(
    "--centroids",
    type=click.Path(path_type=Path),
    default=None,
    help="Solve from labelled centroids (markercl detect output) instead of detecting LEDs.",
)
@click.option("--rrd", type=click.Path(path_type=Path), default=None, help="Save a rerun recording to this file.")
@click.option("--spawn", is_flag=True, help="Open the rerun viewer and stream to it.")
@click.option(
    "--connect",
    "connect_addr",
    default=None,
    metavar="ADDR",
    help="Stream to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.",
)
@click.option(
    "--workers",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Parallel worker processes (at most the number of cores). Default: all cores.",
)
@click.option(
    "--sigma-px",
    type=float,
    default=None,
    callback=_positive,
    help="Pixel noise (std, px) for refinement weights and covariance. Default: the detector's per-LED "
    "estimate (with --centroids: their sigma_px column, else 0.3 px).",
)
@click.option("--no-refine", is_flag=True, help="Report the closed form without refinement.")
@click.option(
    "--sequence",
    is_flag=True,
    help="Smooth the relative trajectory over time: images at their own times (unsynchronised cameras), "
    "frames with 1-3 LEDs, a constant-velocity motion model (docs/sequence.md).",
)
@click.option(
    "--lag",
    type=click.IntRange(min=0),
    default=10,
    show_default=True,
    help="--sequence: later frames a pose waits for.",
)
@click.option(
    "--max-gap",
    type=float,
    default=0.5,
    show_default=True,
    help="--sequence: seconds without LEDs that end a track (a new one starts at the next full frame).",
)
@click.option(
    "--motion-noise",
    default="1,1",
    show_default=True,
    metavar="ANG,LIN|auto",
    help="--sequence: acceleration noise densities, angular rad/s^2/sqrt(Hz) and linear m/s^2/sqrt(Hz), "
    "or 'auto' (estimated from the first frames' per-pair poses).",
)
@click.option(
    "--smoother",
    type=click.Choice(["auto", "gtsam", "scipy"]),
    default="auto",
    show_default=True,
    help="--sequence: GTSAM's iSAM2 fixed-lag smoother (auto: when gtsam is installed) or scipy least_squares.",
)
@click.option(
    "--pose-topic",
    default="/markercl/pose",
    show_default=True,
    help="With a poses bag (--out poses.mcap): the topic of the poses.",
)
@click.option(
    "--frame-id",
    default="rig_a_camera",
    show_default=True,
    help="With a poses bag: header.frame_id of the poses (rig A's camera frame).",
)
@detector_options
@click.option("--resume", is_flag=True, help="Continue an interrupted run; finished frames are not redone.")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@click.option(
    "--quiet", "-q", is_flag=True, help="No progress bar and no summary (warnings, and a line when no frame solved)."
)
def command(
    dataset,
    out,
    fmt,
    centroids,
    rrd,
    spawn,
    connect_addr,
    workers,
    sigma_px,
    no_refine,
    sequence,
    lag,
    max_gap,
    motion_noise,
    smoother,
    pose_topic,
    frame_id,
    threshold,
    centroid,
    rules,
    led_colors,
    roi,
    distance_range,
    resume,
    overwrite,
    quiet,
):
    """Estimate the pose of rig B in rig A's frame for every frame pair of DATASET.

    DATASET is a folder with dataset.yaml, or the YAML file itself (docs/datasets.md); its
    images may be folders, videos or ROS bags (docs/ros.md). Every frame pair
    gets one output row; failed frames get a status instead of a pose
    (docs/solve.md). The run streams its rows to OUT.partial and renames it at
    the end, so an interrupted run keeps what it wrote and --resume continues it.
    """
    from markercl.cli._progress import progress_bar
    from markercl.dataset import load_dataset
    from markercl.errors import MarkerclError
    from markercl.io.centroids import read_centroids
    from markercl.io.files import check_output_file
    from markercl.io.stream import partial_path
    from markercl.pipeline import SolveOptions, bag_output, solve_dataset

    if out is None:
        out = Path("poses.tum" if fmt == "tum" else "poses.csv")
    bag_out, csv_out = bag_output(out)
    if bag_out is not None:
        if fmt != "csv":
            raise click.BadParameter(
                "a poses bag is written beside its poses CSV: leave out --format tum", param_hint="'--out'"
            )
        check_output_file(csv_out, "--out (its CSV)")
    check_output_file(out, "--out")  # before any work
    if rrd is not None:
        check_output_file(rrd, "--rrd")
    ds = load_dataset(dataset)
    for w in ds.warnings:  # not to be missed, even with --quiet
        click.echo(f"WARNING: {w}", err=True)
    if not quiet:
        for n in ds.notes:
            click.echo(f"note: {n}", err=True)
    table = read_centroids(centroids) if centroids is not None else None
    detector = detector_config(threshold, centroid, rules, led_colors, roi, distance_range)
    workers, note = capped_workers(workers)
    if note is not None:
        click.echo(f"note: {note}", err=True)
    rerun = None
    if rrd is not None or spawn or connect_addr is not None:
        from markercl.rerun_log import RerunLogger

        rerun = RerunLogger(ds.rig_a, ds.rig_b, rrd=rrd, spawn=spawn, connect=connect_addr, name=ds.path.parent.name)
        for w in rerun.warnings:
            click.echo(f"WARNING: {w}", err=True)
        if rerun.rec is None:
            rerun = None
    watch = _FirstOfEachStatus(rerun)
    options = SolveOptions(
        workers=workers,
        sigma_px=sigma_px,
        refine=not no_refine,
        detector=detector,
        encode_images=rerun is not None,
        sequence=_sequence_options(lag, max_gap, motion_noise, smoother) if sequence else None,
    )
    try:
        with progress_bar("solving", quiet) as progress:
            summary = solve_dataset(
                ds,
                out,
                centroids=table,
                options=options,
                fmt=fmt,
                resume=resume,
                overwrite=overwrite,
                logger=watch,
                progress=progress,
                pose_topic=pose_topic,
                frame_id=frame_id,
            )
    except KeyboardInterrupt:
        click.echo(
            f"\ninterrupted: the frames finished so far are kept in {partial_path(csv_out)}; run the "
            "same command with --resume to continue",
            err=True,
        )
        raise SystemExit(130) from None
    except MarkerclError as exc:
        done = getattr(exc, "summary", None)  # a damaged bag: what was read is written; say what, then why not more
        if done is not None and not quiet:
            click.echo(done.text(), err=True)
        raise
    finally:
        if rerun is not None:
            for w in rerun.close():
                click.echo(f"WARNING: {w}", err=True)
    if not quiet:
        click.echo(summary.text(), err=True)
    elif summary.pairing is not None:
        for w in summary.pairing.warnings:  # not to be missed, even with --quiet
            click.echo(f"WARNING: {w}", err=True)
    line = none_solved_line(summary.statuses, watch.first)
    if line is not None:  # printed with --quiet too: a run where nothing worked must not look silent
        click.echo(f"markercl: {line}", err=True)
