"""``markercl info``: what markercl makes of a dataset, a calibration file or a motion-capture file."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("info")
@click.argument("path", type=click.Path(path_type=Path))
def command(path: Path):
    """Describe PATH: a dataset (folder or dataset.yaml), a ROS bag (.bag, .mcap, .db3 or a ROS 2
    bag folder: its topics, types, message counts, rates and time span), a camera calibration
    file (every camera of a Kalibr or stereo file), or a motion-capture file (Motive CSV export,
    TUM, generic CSV).

    The kind of file is recognised from its content.
    """
    from markercl.dataset import is_dataset_file
    from markercl.ros._bag import is_bag_path

    if is_dataset_file(path) or (path.is_dir() and not is_bag_path(path)):
        _dataset(path)
        return
    if is_bag_path(path):
        from markercl.ros import bag_topics, format_topics

        click.echo(format_topics(bag_topics(path)))
        return
    for line in _file_lines(path):
        click.echo(line)


def _file_lines(path: Path) -> list[str]:
    """A calibration or a mocap file's description; when it is neither, why not as each."""
    from markercl.errors import CalibrationError, MarkerclError, MocapFormatError
    from markercl.io.calibration import describe_calibration, read_calibration
    from markercl.io.mocap import describe_mocap, mocap_kind

    if not path.exists():
        raise MarkerclError(f"{path}: not found")
    if not path.is_file():
        raise MarkerclError(f"{path}: not a file or a dataset folder")
    if mocap_kind(path) in ("motive", "poses", "tum"):
        return describe_mocap(path)
    try:
        return describe_calibration(read_calibration(path))
    except CalibrationError as cal_exc:
        try:
            return describe_mocap(path)
        except MocapFormatError as mocap_exc:
            raise MarkerclError(
                f"{path}: not a dataset, a calibration or a motion-capture file: as a calibration, "
                f"{cal_exc.problem}; as motion capture, {mocap_exc.problem}"
            ) from None


def _dataset(path: Path) -> None:
    from markercl.dataset import load_dataset
    from markercl.frames import DatasetSource

    ds = load_dataset(path)
    click.echo(f"dataset: {ds.path}")
    if ds.description:
        click.echo(f"  {ds.description}")
    for src in (ds.a, ds.b):
        click.echo(f"{src.rig!r}")
        click.echo(f"  calibration: {src.camera_source}")
        size = f", {src.image_size[0]}x{src.image_size[1]}" if src.image_size is not None else ""
        if src.is_bag:
            stamp = "" if src.stamp == "header" else f", frames timed by {src.stamp} time"
            click.echo(f"  images: {src.images}: {src.image_topic}{size}{stamp}")
        else:
            click.echo(f"  images: {src.images}{size}")
        if src.mocap_body:
            click.echo(f"  mocap body: {src.mocap_body}")
    source = DatasetSource(ds)
    click.echo(f"frames: {source.report.summary()}")
    if source.error is not None:
        click.echo(f"WARNING: {source.error}")
    if ds.groundtruth:
        click.echo(f"ground truth: {ds.groundtruth}")
    if ds.mocap:
        click.echo(f"mocap: {ds.mocap}")
    for n in ds.notes:
        click.echo(f"note: {n}")
    for w in ds.warnings:
        click.echo(f"WARNING: {w}")
