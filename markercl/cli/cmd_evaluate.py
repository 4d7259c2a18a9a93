"""``markercl evaluate``: estimated poses against motion-capture ground truth."""

from __future__ import annotations

from pathlib import Path

import click

_ALIGN = ("auto", "handeye", "umeyama", "icp", "none")
_ASSOC = ("interpolate", "nearest", "space")


@click.command("evaluate")
@click.argument("poses", type=click.Path(path_type=Path))
@click.argument("mocap", type=click.Path(path_type=Path))
@click.option(
    "--body-b",
    metavar="NAME",
    help="Rigid body on rig B (required for a Motive export or a ROS bag, unless MOCAP is a dataset that names "
    "it). In a bag: a PoseStamped, TransformStamped or Odometry topic, or tf:CHILD_FRAME.",
)
@click.option(
    "--body-a",
    metavar="NAME",
    help="Rigid body on rig A, when it is tracked too (else A is static in the mocap world).",
)
@click.option(
    "--pose-topic",
    default="/markercl/pose",
    show_default=True,
    help="When POSES is a poses bag: its topic.",
)
@click.option(
    "--statuses",
    default="ok,partial",
    show_default=True,
    metavar="LIST",
    help="The POSES rows evaluated, by status (partial: solve --sequence frames with 1-3 LEDs); the errors of "
    "each status are also reported apart.",
)
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(path_type=Path),
    metavar="DIR",
    help="Folder for metrics.json, errors.csv and the figures.",
)
@click.option(
    "--align",
    type=click.Choice(_ALIGN),
    default="auto",
    show_default=True,
    help="How to map the mocap onto rig A's camera frame: handeye estimates the mocap-to-camera and "
    "body-to-camera transforms (auto: handeye when the mocap has orientations, else umeyama).",
)
@click.option(
    "--alignment",
    "alignment_path",
    type=click.Path(path_type=Path),
    metavar="FILE",
    help="Apply an alignment saved by --save-alignment instead of estimating one.",
)
@click.option(
    "--save-alignment",
    "save_alignment_path",
    type=click.Path(path_type=Path),
    metavar="FILE",
    help="Save the alignment used (YAML) to apply it to another run.",
)
@click.option(
    "--association",
    type=click.Choice(_ASSOC),
    default="interpolate",
    show_default=True,
    help="Match estimates with mocap samples in time (interpolate: slerp between the two samples around "
    "each estimate; nearest) or, after an icp/none/saved alignment, by position (space).",
)
@click.option(
    "--tolerance",
    "tolerance_s",
    type=float,
    default=0.01,
    show_default=True,
    metavar="SECONDS",
    help="Largest time between an estimate and the mocap sample(s) it is matched with.",
)
@click.option(
    "--time-offset",
    "time_offset_s",
    type=float,
    default=0.0,
    show_default=True,
    metavar="SECONDS",
    help="Clock offset: mocap time = POSES timestamp + offset (initial guess with --estimate-time-offset).",
)
@click.option(
    "--estimate-time-offset",
    "estimate_offset",
    is_flag=True,
    help="Find the clock offset from the data (matching relative rotation angles).",
)
@click.option(
    "--max-time-offset",
    "max_time_offset_s",
    type=float,
    default=None,
    metavar="SECONDS",
    help="Search the offset within +-SECONDS of --time-offset (default: wherever the recordings overlap).",
)
@click.option("--no-robust", is_flag=True, help="Plain least squares in the hand-eye refinement.")
@click.option(
    "--overwrite", is_flag=True, help="Replace an evaluation already in --out (and an existing --save-alignment)."
)
@click.option("--no-plots", is_flag=True, help="Skip the PNG figures (matplotlib not needed).")
@click.option(
    "--rrd",
    type=click.Path(path_type=Path),
    default=None,
    help="Save a rerun recording of the true and estimated trajectories and the errors.",
)
@click.option("--spawn", is_flag=True, help="Open the rerun viewer and stream the evaluation to it.")
@click.option(
    "--connect",
    "connect_addr",
    default=None,
    metavar="ADDR",
    help="Stream to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.",
)
def command(
    poses,
    mocap,
    body_b,
    body_a,
    pose_topic,
    statuses,
    out,
    align,
    alignment_path,
    save_alignment_path,
    association,
    tolerance_s,
    time_offset_s,
    estimate_offset,
    max_time_offset_s,
    no_robust,
    overwrite,
    no_plots,
    rrd,
    spawn,
    connect_addr,
):
    """Evaluate POSES (a `markercl solve` CSV, a TUM file or a poses bag) against MOCAP.

    MOCAP is an OptiTrack Motive CSV export (name the bodies with --body-b and,
    if rig A is tracked too, --body-a), a ROS bag (bodies: pose topics or
    tf:CHILD_FRAME; docs/ros.md), a generic CSV or TUM trajectory, a poses
    CSV of ground truth (e.g. the simulator's groundtruth.csv, with --align none),
    or a dataset (folder or dataset.yaml) whose mocap file and rigs.X.mocap_body
    are used. Rows of POSES whose status is ok or partial are evaluated (--statuses),
    the others counted. Errors are shown and written in mm and degrees. See
    docs/evaluation.md.
    """
    from markercl.errors import NotSupportedError
    from markercl.evaluation.pipeline import check_evaluation_output, evaluate_files, resolve_mocap, write_evaluation
    from markercl.io.files import check_output_file

    if tolerance_s <= 0:
        raise click.BadParameter("must be positive", param_hint="--tolerance")
    wanted = tuple(dict.fromkeys(x.strip() for x in statuses.split(",") if x.strip()))
    if not wanted:
        raise click.BadParameter("name at least one status, e.g. ok,partial", param_hint="--statuses")
    if max_time_offset_s is not None and (max_time_offset_s <= 0 or not estimate_offset):
        raise click.BadParameter(
            "must be positive, and only with --estimate-time-offset", param_hint="--max-time-offset"
        )
    if out.exists() and not out.is_dir():
        raise click.BadParameter(f"{out} is a file; --out takes a folder (created if needed)", param_hint="--out")
    if alignment_path is not None and align not in ("auto",):
        raise NotSupportedError("--alignment applies a saved alignment: do not combine it with --align")
    # every output checked before the work starts
    check_evaluation_output(out, overwrite=overwrite, save_alignment_path=save_alignment_path)
    if rrd is not None:
        check_output_file(rrd, "--rrd")
    src = resolve_mocap(mocap, body_b, body_a)
    if src.dataset is not None:
        click.echo(src.describe())
    result = evaluate_files(
        poses,
        src.path,
        body_b=src.body_b,
        body_a=src.body_a,
        alignment_path=alignment_path,
        align=align,
        association=association,
        tolerance_s=tolerance_s,
        time_offset_s=time_offset_s,
        estimate_offset=estimate_offset,
        max_time_offset_s=max_time_offset_s,
        robust=not no_robust,
        pose_topic=pose_topic,
        statuses=wanted,
    )
    click.echo(result.summary())
    written = write_evaluation(
        result, out, plots=not no_plots, save_alignment_path=save_alignment_path, overwrite=overwrite
    )
    click.echo(f"wrote {len(written)} files to {out}")
    if rrd is not None or spawn or connect_addr is not None:
        from markercl.rerun_log import log_evaluation

        for w in log_evaluation(result, rrd=rrd, spawn=spawn, connect=connect_addr):
            click.echo(f"WARNING: {w}", err=True)
        if rrd is not None:
            click.echo(f"wrote the rerun recording {rrd} (open it with: rerun {rrd})")
