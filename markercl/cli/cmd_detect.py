"""``markercl detect``: labelled LED centroids of every frame pair of a dataset."""

from __future__ import annotations

from pathlib import Path

import click


def _range(text):
    parts = [p for p in str(text).replace(":", ",").split(",") if p.strip()]
    if len(parts) != 2:
        raise click.BadParameter(f"expected MIN,MAX in metres, got {text!r}")
    try:
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise click.BadParameter(f"expected numbers MIN,MAX, got {text!r}") from None


@click.command("detect")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--out", "-o", type=click.Path(path_type=Path), default=Path("centroids.csv"), show_default=True,
              help="Centroids CSV to write (frame,camera,marker,u,v,...).")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@click.option("--threshold", type=float, default=None,
              help="Fixed detection threshold in grey levels. Default: automatic from the image histogram.")
@click.option("--centroid", type=click.Choice(["windowed", "weighted", "binary", "contour"]), default="windowed",
              show_default=True, help="Centroid estimator (docs/detection.md).")
@click.option("--identify", "rules", default="upright", show_default=True,
              help="L/R rules in order: upright, temporal, color (comma-separated).")
@click.option("--led-colors", default=None,
              help="LED colours for the color rule: L,R of both rigs (e.g. red,green) or A.L,A.R,B.L,B.R.")
@click.option("--roi/--no-roi", default=False, show_default=True,
              help="Search first near the previous frame's LEDs (falls back to the whole frame).")
@click.option("--distance-range", default=None, metavar="MIN,MAX",
              help="Plausible camera-to-camera distances in metres (default 0.3,100).")
@click.option("--include-ambiguous", is_flag=True,
              help="Also write the best guess of ambiguous frames (status column 'ambiguous').")
@click.option("--report", type=click.Path(path_type=Path), default=None,
              help="Also write every frame's status to this CSV (frame,status,detail,n_blobs_a,n_blobs_b).")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no summary.")
def command(dataset, out, overwrite, threshold, centroid, rules, led_colors, roi, distance_range, include_ambiguous,
            report, quiet):
    """Detect, choose and label the LEDs of every frame pair of DATASET.

    Writes one row per labelled LED: frame (file stem), camera (A or B, the
    camera that took the image), marker (L or R, the other rig's LED seen),
    u, v (raw pixels, OpenCV origin), then sigma_px, status, labels_by,
    margin, chi2. Frames without a confident choice get no rows and are
    reported (docs/detection.md); they never stop the run.
    """
    from markercl.dataset import load_dataset
    from markercl.detect import DetectorConfig
    from markercl.detect.identify import parse_led_colors
    from markercl.cli._progress import progress_bar
    from markercl.detect.run import detect_dataset

    kw = dict(centroid=centroid, use_roi=roi)
    if threshold is not None:
        kw["threshold"] = threshold
    ident = tuple(r.strip() for r in rules.split(",") if r.strip())
    kw["identify"] = ident
    if led_colors is not None:
        try:
            kw["led_colors"] = parse_led_colors(led_colors)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--led-colors") from None
    if distance_range is not None:
        kw["distance_range_m"] = _range(distance_range)
    try:
        config = DetectorConfig(**kw)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    ds = load_dataset(dataset)
    with progress_bar("detecting", quiet) as progress:
        summary = detect_dataset(ds, out, config, include_ambiguous=include_ambiguous, overwrite=overwrite,
                                 report=report, progress=progress)
    if not quiet:
        click.echo(summary.text(), err=True)
