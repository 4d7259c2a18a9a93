"""``markercl minimal PROBLEM.json``: solve a Zhou-Roumeliotis minimal problem."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("minimal")
@click.argument("problem", type=click.Path(path_type=Path), metavar="PROBLEM.json")
@click.option(
    "--all-real",
    is_flag=True,
    help="Also print real solutions with a negative distance (the bearings reversed), "
    "which the paper counts among the real solutions but which contradict the measurements.",
)
def command(problem: Path, all_real: bool):
    """Relative pose of two robots from a minimal set of ranges and bearings.

    PROBLEM.json gives both robots' poses per time step in their own initial
    frames and the measurements (d, b1, b2) at some steps; any minimal
    combination of the 14 families of Zhou & Roumeliotis is accepted, reduced
    to its base system, solved and mapped back. Prints one line of JSON:
    {"system": N, "solutions": [{"p": [x, y, z], "R": [[...], [...], [...]]}, ...]}
    with p robot 2's initial position in robot 1's initial frame and R mapping
    robot-2-initial vectors into robot-1-initial. Systems 3 and 4 fix the pose
    only up to a rotation about a line: no solutions, and a "family" key
    (R0, p0, axis, point). Format: docs/minimal.md.
    """
    import json

    import numpy as np

    from markercl.minimal import solve_minimal_file

    result = solve_minimal_file(problem)
    click.echo(json.dumps(result.to_json_dict(all_real=all_real)))
    if result.family is not None:
        f = result.family
        click.echo(
            f"markercl: note: System {result.system} determines the pose only up to a rotation about the line "
            f"through {np.round(f.point, 6).tolist()} along {np.round(f.axis, 6).tolist()} (robot 1's frame): "
            f'every angle fits; see "family" (length mismatch {f.inconsistency:.3g} m). '
            "Add one measurement at any step to fix the angle.",
            err=True,
        )
    elif not result.feasible:
        click.echo(f"markercl: note: no solution ({result.status}: {result.base.message})", err=True)
