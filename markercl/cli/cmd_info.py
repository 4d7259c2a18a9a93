"""``markercl info``: what markercl makes of a dataset or a calibration file."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("info")
@click.argument("path", type=click.Path(path_type=Path))
def command(path: Path):
    """Describe a dataset (folder or dataset.yaml) or a camera calibration file."""
    from markercl.dataset import DATASET_FILE, load_dataset
    from markercl.frames import pair_frames
    from markercl.io.calibration import load_camera

    if path.is_dir() or path.name == DATASET_FILE:
        ds = load_dataset(path)
        click.echo(f"dataset: {ds.path}")
        if ds.description:
            click.echo(f"  {ds.description}")
        for src in (ds.a, ds.b):
            click.echo(f"{src.rig!r}")
            click.echo(f"  images: {src.images}")
        click.echo(f"frames: {pair_frames(ds).summary()}")
        if ds.groundtruth:
            click.echo(f"ground truth: {ds.groundtruth}")
        if ds.mocap:
            click.echo(f"mocap: {ds.mocap}")
    else:
        cam = load_camera(path)
        click.echo(repr(cam))
        if cam.size is not None:
            import math

            click.echo(f"diagonal field of view: {math.degrees(cam.diagonal_fov()):.2f} deg")
