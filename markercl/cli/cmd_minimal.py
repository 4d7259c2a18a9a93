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
    to its base system, solved where a solver exists (Systems 1, 2, 5) and
    mapped back. Prints one line of JSON:
    {"system": N, "solutions": [{"p": [x, y, z], "R": [[...], [...], [...]]}, ...]}
    with p robot 2's initial position in robot 1's initial frame and R mapping
    robot-2-initial vectors into robot-1-initial. Format: docs/minimal.md.
    """
    import json

    from markercl.minimal import solve_minimal_file

    result = solve_minimal_file(problem)
    click.echo(json.dumps(result.to_json_dict(all_real=all_real)))
    if not result.feasible:
        click.echo(f"markercl: note: no solution ({result.status}: {result.base.message})", err=True)
