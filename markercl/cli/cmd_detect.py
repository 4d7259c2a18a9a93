"""``markercl detect``: labelled LED centroids of every frame pair of a dataset."""

from __future__ import annotations

from pathlib import Path

import click

from markercl.cli._detector_options import detector_config, detector_options


@click.command("detect")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option(
    "--out",
    "-o",
    type=click.Path(path_type=Path),
    default=Path("centroids.csv"),
    show_default=True,
    help="Centroids CSV to write (frame,camera,marker,u,v,...).",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@click.option("--resume", is_flag=True, help="Continue an interrupted run; finished frames are not redone.")
@click.option(
    "--workers", "-j", type=click.IntRange(min=1), default=None, help="Parallel worker processes. Default: all cores."
)
@detector_options
@click.option(
    "--include-ambiguous",
    is_flag=True,
    help="Also write the best guess of ambiguous frames (status column 'ambiguous').",
)
@click.option(
    "--report",
    type=click.Path(path_type=Path),
    default=None,
    help="Also write every frame's status to this CSV (frame,status,detail,n_blobs_a,n_blobs_b).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no summary.")
@click.option(
    "--explain",
    "explain",
    metavar="FRAME",
    default=None,
    help="Instead of the CSV: detect frame FRAME (its stem, e.g. 000012, or its index in the run) and print "
    "every blob, every rejected candidate with the number that decided it, and the choice.",
)
def command(
    dataset,
    out,
    overwrite,
    resume,
    workers,
    threshold,
    centroid,
    rules,
    led_colors,
    roi,
    distance_range,
    include_ambiguous,
    report,
    quiet,
    explain,
):
    """Detect, choose and label the LEDs of every frame pair of DATASET.

    DATASET is a folder with dataset.yaml, or the YAML file itself; its images may be
    folders, videos or ROS bags (docs/ros.md: frames named by their header stamps in ns).
    Writes one row per labelled LED: frame (file stem), camera (A or B, the
    camera that took the image), marker (L or R, the other rig's LED seen),
    u, v (raw pixels, OpenCV origin), then sigma_px, status, labels_by,
    margin, chi2. Frames without a confident choice get no rows and are
    reported (docs/detection.md); they never stop the run. The rows stream to
    OUT.partial, renamed at the end; --resume continues an interrupted run.
    """
    from markercl.cli._progress import progress_bar
    from markercl.dataset import load_dataset
    from markercl.detect.run import detect_dataset
    from markercl.errors import MarkerclError
    from markercl.io.files import check_output_file

    config = detector_config(threshold, centroid, rules, led_colors, roi, distance_range)
    check_output_file(out, "--out")  # before any work
    if report is not None:
        check_output_file(report, "--report")
    ds = load_dataset(dataset)
    for w in ds.warnings:
        click.echo(f"WARNING: {w}", err=True)
    if explain is not None:
        _explain(ds, explain, config)
        return
    try:
        with progress_bar("detecting", quiet) as progress:
            summary = detect_dataset(
                ds,
                out,
                config,
                include_ambiguous=include_ambiguous,
                overwrite=overwrite,
                resume=resume,
                report=report,
                workers=workers,
                progress=progress,
            )
    except KeyboardInterrupt:
        click.echo(
            f"\ninterrupted: the frames finished so far are kept in {out}.partial; run the same command "
            "with --resume to continue",
            err=True,
        )
        raise SystemExit(130) from None
    except MarkerclError as exc:
        done = getattr(exc, "summary", None)  # a damaged bag: the frames before the damage are written
        if done is not None and not quiet:
            click.echo(done.text(), err=True)
        raise
    if not quiet:
        click.echo(summary.text(), err=True)


def _explain(ds, frame: str, config) -> None:
    """``--explain FRAME``: the blobs and rejections of one frame pair (:func:`markercl.detect.explain`)."""
    from markercl.detect.explain import explain_pair
    from markercl.frames import FrameReadError, VideoReader, check_image, pair_frames, read_image

    pairs = pair_frames(ds).pairs
    match = [p for p in pairs if p.frame == frame]
    if not match and frame.isdigit() and int(frame) < len(pairs):
        match = [pairs[int(frame)]]
    if not match:
        raise click.BadParameter(
            f"no frame {frame!r} in {ds.path} ({len(pairs)} frame pairs, e.g. {pairs[0].frame if pairs else '-'})",
            param_hint="--explain",
        )
    pair = match[0]
    imgs = []
    for which, ref, cam in (("A", pair.a, ds.rig_a.camera), ("B", pair.b, ds.rig_b.camera)):
        if ref is None:
            raise click.ClickException(f"frame {pair.frame}: no image from camera {which}")
        try:
            if ref.is_video:
                r = VideoReader(ref.path)
                try:
                    imgs.append(check_image(r.read(ref.index), f"{ref.path}#{ref.index}", cam.size))
                finally:
                    r.close()
            else:
                imgs.append(read_image(ref.path, cam.size))
        except FrameReadError as exc:
            raise click.ClickException(f"frame {pair.frame}: {exc}") from None
    click.echo(f"frame {pair.frame}: {pair.image_a} | {pair.image_b}")
    _, lines = explain_pair(imgs[0], imgs[1], ds.rig_a, ds.rig_b, config)
    for line in lines:
        click.echo(line)
