"""The ``markercl`` command line.

Each command lives in its own module ``markercl/cli/cmd_<name>.py`` that
defines a click command named ``command`` (underscores in ``<name>`` are
hyphens on the command line: ``cmd_simulate_board.py`` is
``markercl simulate-board``); the group finds them by file name
and imports a module only when its command runs, so ``markercl --help`` stays
fast and a command never pulls in what it does not use (rerun, matplotlib).

A command parses its options, calls one library function and writes the
result; it does no math. Errors caused by the input
(:class:`~markercl.errors.MarkerclError`) become one line on stderr and exit
code 1.
"""

from __future__ import annotations

import os

# markercl's linear algebra is many small matrices: one BLAS thread per
# process is fastest, and --workers parallelises across frames instead.
# (Set before numpy is imported; an explicit user setting wins.)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib  # noqa: E402
import pkgutil  # noqa: E402
import sys  # noqa: E402

import click  # noqa: E402

from markercl import __version__  # noqa: E402
from markercl.errors import MarkerclError  # noqa: E402

_PREFIX = "cmd_"


class _LazyGroup(click.Group):
    def list_commands(self, ctx):
        import markercl.cli as pkg

        # an underscore in the module name is a hyphen in the command: cmd_simulate_board -> simulate-board
        names = [
            m.name[len(_PREFIX) :].replace("_", "-")
            for m in pkgutil.iter_modules(pkg.__path__)
            if m.name.startswith(_PREFIX)
        ]
        return sorted(names)

    def get_command(self, ctx, name):
        if name not in self.list_commands(ctx):
            return None
        mod = importlib.import_module(f"markercl.cli.{_PREFIX}{name.replace('-', '_')}")
        return mod.command

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except MarkerclError as exc:
            click.echo(f"markercl: error: {exc}", err=True)
            ctx.exit(1)
        except OSError as exc:  # a disk that filled up or went read-only while writing
            click.echo(f"markercl: error: {os_error_text(exc)}", err=True)
            ctx.exit(1)


def os_error_text(exc: OSError) -> str:
    """``path: reason`` of an :class:`OSError` (the path it names, if any)."""
    where = exc.filename if exc.filename is not None else None
    reason = exc.strerror or str(exc)
    return f"{where}: {reason}" if where is not None else f"cannot write or read a file: {reason}"


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "-V", "--version", prog_name="markercl")
def cli():
    """markercl: 6-DoF relative pose of two robots that watch each other.

    Each rig carries one camera and two LEDs (L, R). From a pair of images
    taken at the same moment, markercl finds the LEDs, solves the
    mutual-bearing problem (Dugas et al.) and reports the pose of rig B in
    rig A's camera frame. Conventions: docs/conventions.md.
    """


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    try:
        cli.main(args=argv, prog_name="markercl", standalone_mode=True)
    except MarkerclError as exc:  # raised outside a command's invoke
        click.echo(f"markercl: error: {exc}", err=True)
        sys.exit(1)
