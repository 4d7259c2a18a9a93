"""``markercl simulate-board``: rendered calibration-board views from a known camera."""

from __future__ import annotations

import shlex
from pathlib import Path

import click

from markercl.cli.cmd_calibrate import _board_options, make_board


def _pair(text: str, option: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.replace(" ", "").split(","))
    except ValueError:
        raise click.BadParameter(f"expected MIN,MAX, got {text!r}", param_hint=option) from None
    if not a <= b:
        raise click.BadParameter(f"MIN must not exceed MAX, got {text!r}", param_hint=option)
    return a, b


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WIDTHxHEIGHT, got {text!r}", param_hint="--resolution") from None
    if w < 64 or h < 64:
        raise click.BadParameter(f"too small: {text}", param_hint="--resolution")
    return w, h


@click.command("simulate-board")
@click.argument("out", type=click.Path(path_type=Path, file_okay=False))
@click.option("--views", "-n", type=int, default=20, show_default=True, help="Views to render.")
@click.option("--seed", "-s", type=int, default=0, show_default=True, help="Random seed (same seed, same images).")
@click.option(
    "--camera",
    "preset",
    type=click.Choice(["radtan", "fisheye"]),
    default="radtan",
    show_default=True,
    help="Built-in camera: radtan (74x55 deg, k1 = -0.30) or fisheye (equidistant, 153x116 deg).",
)
@click.option(
    "--resolution",
    default="800x600",
    show_default=True,
    metavar="WxH",
    help="Image size of the built-in camera (its intrinsics scale with it).",
)
@click.option(
    "--calib",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    help="Use this calibration instead (any supported format; it must give the image size).",
)
@_board_options
@click.option("--blur", type=float, default=0.7, show_default=True, help="Gaussian blur sigma, px.")
@click.option("--noise", type=float, default=2.0, show_default=True, help="Gaussian noise sigma, grey levels.")
@click.option(
    "--supersample",
    type=int,
    default=2,
    show_default=True,
    help="Samples per pixel along each axis (each box-filtered over its footprint).",
)
@click.option(
    "--fill",
    metavar="MIN,MAX",
    help="Board diagonal as a fraction of the image diagonal [0.35,0.65; fisheye 0.3,0.55].",
)
@click.option(
    "--tilt", metavar="MIN,MAX", help="Board tilt away from facing the camera, degrees [10,50; fisheye 5,35]."
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["opencv", "ros", "kalibr"]),
    default="opencv",
    show_default=True,
    help="Format of the true calibration written (camera_true.yaml).",
)
@click.option("--overwrite", is_flag=True, help="Replace the views of a previous run in OUT.")
def command(
    out,
    views,
    seed,
    preset,
    resolution,
    calib,
    kind,
    cols,
    rows,
    square,
    marker,
    dictionary,
    legacy_pattern,
    blur,
    noise,
    supersample,
    fill,
    tilt,
    fmt,
    overwrite,
):
    """Render VIEWS views of a calibration board into OUT, with the true calibration.

    Writes OUT/images/view_NNN.png, OUT/camera_true.yaml (the camera that
    rendered them) and OUT/truth.yaml (board poses and true corner pixels),
    then prints the `markercl calibrate` command that calibrates them.
    Rendering is exact in the lens distortion (every sample's ray is
    undistorted exactly and intersected with the board): docs/calibrate.md.

    \b
    Example:
      markercl simulate-board /tmp/board --views 20 --seed 1 --cols 9 --rows 6 --square 0.03
    """
    from markercl.io.calibration import load_camera
    from markercl.io.files import check_output_folder
    from markercl.sim.checkerboard import PRESET_POSES, preset_camera, write_board_views

    check_output_folder(out, "OUT")  # before any rendering

    board = make_board(kind, cols, rows, square, marker, dictionary, legacy_pattern)
    if views < 1:
        raise click.BadParameter("must be at least 1", param_hint="--views")
    if supersample < 1:
        raise click.BadParameter("must be at least 1", param_hint="--supersample")
    if blur < 0 or noise < 0:
        raise click.UsageError("--blur and --noise must not be negative")
    if calib is not None and click.get_current_context().get_parameter_source("resolution").name != "DEFAULT":
        raise click.UsageError("--resolution applies to the built-in cameras, not to --calib")
    poses = PRESET_POSES["fisheye" if (calib is None and preset == "fisheye") else "radtan"]
    fill_r = _pair(fill, "--fill") if fill is not None else poses["fill"]
    tilt_r = _pair(tilt, "--tilt") if tilt is not None else poses["tilt_deg"]
    if not (0 < fill_r[0] and fill_r[1] <= 1.5):
        raise click.BadParameter("expected fractions in (0, 1.5]", param_hint="--fill")
    if not (0 <= tilt_r[0] and tilt_r[1] < 85):
        raise click.BadParameter("expected degrees in [0, 85)", param_hint="--tilt")
    if calib is not None:
        cam = load_camera(calib)
        if cam.size is None:
            raise click.UsageError(f"{calib} does not give the image size; the renderer needs it")
    else:
        cam = preset_camera(preset, *_resolution(resolution))
    img_dir = out / "images"
    old = sorted(img_dir.glob("view_*.png")) if img_dir.is_dir() else []
    if old and not overwrite:
        raise click.UsageError(f"{img_dir} already holds {len(old)} views; use --overwrite to replace them")
    for p in old:
        p.unlink()
    try:
        sim = write_board_views(
            out,
            cam,
            board,
            views,
            seed,
            fmt=fmt,
            supersample=supersample,
            blur_px=blur,
            noise=noise,
            fill=fill_r,
            tilt_deg=tilt_r,
        )
    except RuntimeError as exc:  # the board does not fit in the image
        raise click.UsageError(str(exc)) from None
    click.echo(
        f"wrote {len(sim.images)} views to {img_dir}, the true camera to {sim.camera_file}, "
        f"ground truth to {sim.truth_file}"
    )
    click.echo(repr(cam))
    args = [
        "markercl",
        "calibrate",
        str(img_dir),
        "--board",
        kind,
        "--cols",
        str(cols),
        "--rows",
        str(rows),
        "--square",
        f"{square:g}",
    ]
    if kind == "charuco":
        args += ["--marker", f"{board.marker:g}", "--dictionary", board.dictionary]
        if board.legacy:
            args.append("--legacy-pattern")
    if cam.model == "fisheye":
        args += ["--model", "fisheye"]
    args += ["--out", str(out / "cam.yaml")]
    click.echo("calibrate them with:\n  " + shlex.join(args))
