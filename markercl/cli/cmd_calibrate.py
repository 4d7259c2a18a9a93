"""``markercl calibrate``: camera intrinsics from board images, with a quality report."""

from __future__ import annotations

from pathlib import Path

import click


def _board_options(f):
    """The board options, shared with ``simulate-board``."""
    opts = [
        click.option(
            "--board",
            "kind",
            type=click.Choice(["checkerboard", "charuco"]),
            default="checkerboard",
            show_default=True,
            help="Board type.",
        ),
        click.option(
            "--cols",
            type=int,
            required=True,
            help="INNER corners along a row of the board (OpenCV's pattern width; a board of 10x7 "
            "squares has 9x6 inner corners). ChArUco: squares = cols+1.",
        ),
        click.option(
            "--rows",
            type=int,
            required=True,
            help="INNER corners along a column (OpenCV's pattern height). ChArUco: squares = rows+1.",
        ),
        click.option("--square", type=float, required=True, metavar="METRES", help="Side of one square, metres."),
        click.option(
            "--marker", type=float, metavar="METRES", help="ChArUco (required): side of one ArUco marker, metres."
        ),
        click.option("--dictionary", metavar="NAME", help="ChArUco: ArUco dictionary [DICT_5X5_100]."),
        click.option(
            "--legacy-pattern",
            is_flag=True,
            help="ChArUco: OpenCV's pre-4.6 layout (boards with an even number of square rows printed "
            "by old OpenCV or calib.io).",
        ),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def make_board(kind, cols, rows, square, marker, dictionary, legacy_pattern):
    """A :class:`~markercl.calibration.boards.Board` from the options, or a usage error."""
    from markercl.calibration.boards import Board

    if kind == "checkerboard" and (marker is not None or dictionary is not None or legacy_pattern):
        raise click.UsageError("--marker, --dictionary and --legacy-pattern apply to --board charuco only")
    try:
        if kind == "checkerboard":
            return Board(kind, cols, rows, square)
        return Board(kind, cols, rows, square, marker=marker, dictionary=dictionary, legacy=legacy_pattern)
    except ValueError as exc:
        raise click.UsageError(f"board: {exc}") from None


@click.command("calibrate")
@click.argument("images", nargs=-1, required=True)
@_board_options
@click.option(
    "--out", "-o", type=click.Path(path_type=Path, dir_okay=False), required=True, help="Calibration file to write."
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["opencv", "ros", "kalibr"]),
    default="opencv",
    show_default=True,
    help="opencv: OpenCV FileStorage YAML; ros: camera_info YAML; kalibr: camchain.",
)
@click.option(
    "--model",
    type=click.Choice(["radtan", "fisheye"]),
    default="radtan",
    show_default=True,
    help="radtan: OpenCV pinhole with radial-tangential distortion; fisheye: cv::fisheye (equidistant).",
)
@click.option(
    "--coeffs",
    type=click.Choice(["4", "5", "8"]),
    help="radtan distortion coefficients: 4 (k1 k2 p1 p2), 5 (+k3), 8 (rational) [5; 4 for kalibr].",
)
@click.option("--name", help="Camera name written to the file [the file's stem].")
@click.option(
    "--detector",
    type=click.Choice(["auto", "sb", "classic"]),
    default="auto",
    show_default=True,
    help="Checkerboard detector: SB (sector based), classic, or SB then classic.",
)
@click.option(
    "--min-views", type=int, default=3, show_default=True, help="Fewest usable views to attempt a calibration."
)
@click.option("--drop-outliers", is_flag=True, help="Fit again without the outlier images.")
@click.option(
    "--keep-all-corners",
    is_flag=True,
    help="Do not reject single corners far off the fit (5 median errors and 0.5 px).",
)
@click.option(
    "--heatmap",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Coverage heat map PNG [OUT's stem + _coverage.png].",
)
@click.option("--no-heatmap", is_flag=True, help="Do not write the heat map.")
@click.option(
    "--report",
    "report_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Also write the full report as YAML here.",
)
@click.option("--quiet", "-q", is_flag=True, help="Only the warnings and the files written.")
def command(
    images,
    kind,
    cols,
    rows,
    square,
    marker,
    dictionary,
    legacy_pattern,
    out,
    fmt,
    model,
    coeffs,
    name,
    detector,
    min_views,
    drop_outliers,
    keep_all_corners,
    heatmap,
    no_heatmap,
    report_path,
    quiet,
):
    """Calibrate a camera from IMAGES of a checkerboard or ChArUco board.

    IMAGES are image files, folders of images or quoted glob patterns. Images
    where the board is not found, or that cannot be read, are listed and
    skipped. Prints the intrinsics with their standard deviations, the
    reprojection error per image (outliers named), the coverage of the image
    by the corners and warnings; writes OUT, the coverage heat map and, with
    --report, the report. Board conventions and the report: docs/calibrate.md.

    \b
    Example:
      markercl calibrate calib/*.png --cols 9 --rows 6 --square 0.025 --out cam.yaml
    """
    import yaml

    from markercl.calibration import calibrate_images, format_report, write_coverage_png
    from markercl.io.calibration import save_camera
    from markercl.io.files import atomic_write_text, check_output_file

    board = make_board(kind, cols, rows, square, marker, dictionary, legacy_pattern)
    if model == "fisheye" and coeffs is not None:
        raise click.UsageError("--coeffs applies to --model radtan (the fisheye model has 4 coefficients)")
    n_coeffs = int(coeffs) if coeffs is not None else (4 if fmt == "kalibr" else 5)
    if fmt == "kalibr" and model == "radtan" and n_coeffs != 4:
        raise click.UsageError("Kalibr's radtan model has 4 coefficients: use --coeffs 4 with --format kalibr")
    if min_views < 1:
        raise click.UsageError("--min-views must be at least 1")
    if heatmap is not None and no_heatmap:
        raise click.UsageError("--heatmap and --no-heatmap contradict each other")
    heatmap_path = None if no_heatmap else (heatmap or out.with_name(out.stem + "_coverage.png"))
    # every output checked before the images are searched
    for path, what in ((out, "--out"), (heatmap_path, "--heatmap"), (report_path, "--report")):
        if path is not None:
            check_output_file(path, what)

    def progress(k, n, res):
        if not quiet:
            what = f"{res.n_corners} corners" if res.status == "used" else f"{res.status}: {res.reason}"
            click.echo(f"[{k + 1}/{n}] {res.name}: {what}", err=True)

    report = calibrate_images(
        images,
        board,
        model=model,
        n_coeffs=n_coeffs,
        detector=detector,
        min_views=min_views,
        drop_outliers=drop_outliers,
        reject_corners=not keep_all_corners,
        name=name or out.stem,
        on_image=progress,
    )
    if quiet:
        for w in report.warnings:
            click.echo(f"warning: {w}", err=True)
    else:
        click.echo(format_report(report))
    written = [save_camera(report.camera, out, fmt)]
    if heatmap_path is not None:
        written.append(write_coverage_png(report, heatmap_path))
    if report_path is not None:
        written.append(
            atomic_write_text(report_path, yaml.safe_dump(report.to_dict(), sort_keys=False, default_flow_style=None))
        )
    for p in written:
        click.echo(f"wrote {p}")
