"""Crash-safe row streaming for long runs, with resume.

A run writes its rows to ``<out>.partial`` (CSV), appending and flushing one
frame at a time, and renames the finished file into place at the end. If the
run is interrupted, the ``.partial`` file holds every frame finished so far;
``resume=True`` reads it, drops a torn last line, and continues appending, so
no finished frame is redone and nothing written is lost.

:class:`RunOutput` holds the rules every streamed run follows (``markercl solve`` and
``markercl detect``): an existing output is replaced only with ``overwrite``; an interrupted
run (``OUT.partial``) is continued only with ``resume``, and only with the settings it was
started with (kept in ``OUT.partial.settings``, written atomically).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from markercl.errors import MarkerclError
from markercl.io.files import atomic_write_text

__all__ = ["RowStream", "RunOutput", "partial_path", "settings_path"]


def partial_path(out: Path) -> Path:
    """``<out>.partial``: where a run streams its rows until it finishes.

    Args:
        out: the final output.

    Returns:
        The path of the partial file beside it.
    """
    return out.with_name(out.name + ".partial")


def settings_path(out: Path) -> Path:
    """Beside ``OUT.partial``: the settings of the interrupted run, so that ``--resume`` does not mix two."""
    p = partial_path(out)
    return p.with_name(p.name + ".settings")


class RowStream:
    """Append-and-flush CSV rows to ``<out>.partial``; ``finish()`` renames it to ``out``.

    Args:
        out: the final path.
        header: the column names; on resume the existing header must match.
        resume: continue an existing ``.partial`` (or a finished ``out``) file.
        key_column: the column whose values identify finished rows (``frame``).
        path: where the rows stream to (default ``<out>.partial``).
        keep: on resume, only the existing rows whose key this accepts are kept (the others are
            dropped from the file: rows of a frame the run had not finished).
    """

    def __init__(
        self,
        out: Path,
        header: Sequence[str],
        resume: bool = False,
        key_column: int = 0,
        path: Path | None = None,
        keep: Callable[[str], bool] | None = None,
    ):
        self.out = Path(out)
        self.header = list(header)
        self.path = partial_path(self.out) if path is None else Path(path)
        self.done: dict[str, list[str]] = {}
        self.out.parent.mkdir(parents=True, exist_ok=True)
        if resume:
            src = self.path if self.path.exists() else (self.out if self.out.exists() else None)
            if src is not None:
                self.done = self._read_existing(src, key_column, keep)
        if not self.done:
            with open(self.path, "w", newline="", encoding="utf-8") as f:
                csv.writer(f, lineterminator="\n").writerow(self.header)
        self._f = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._f, lineterminator="\n")

    def _read_existing(self, src: Path, key_column: int, keep=None) -> dict[str, list[str]]:
        with open(src, "rb") as f:
            data = f.read()
        text = data.decode("utf-8", errors="replace")
        if text and not text.endswith("\n"):
            # a torn last line from an interrupted write: drop it
            text = text[: text.rfind("\n") + 1]
            with open(src, "w", encoding="utf-8", newline="") as f:
                f.write(text)
        rows = list(csv.reader(io.StringIO(text)))
        if not rows:
            return {}
        if rows[0] != self.header:
            from markercl.errors import InputFileError

            raise InputFileError(
                src,
                "cannot resume: its columns differ from this run's "
                f"({','.join(rows[0][:6])}... vs {','.join(self.header[:6])}...)",
            )
        body = [r for r in rows[1:] if r]
        if keep is not None:
            kept = [r for r in body if keep(r[key_column])]
            if len(kept) != len(body):
                body = kept
                buf = io.StringIO()
                csv.writer(buf, lineterminator="\n").writerows([rows[0]] + body)
                text = buf.getvalue()
                src = None  # rewrite below
        if src != self.path:
            with open(self.path, "w", encoding="utf-8", newline="") as f:
                f.write(text)
        return {r[key_column]: r for r in body}

    def write(self, row: Sequence[str]) -> None:
        """Append one row and flush it to the file."""
        self._w.writerow(list(row))
        self._f.flush()

    def close(self) -> None:
        """Flush, fsync and close the partial file (it stays, to be resumed or finished)."""
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()

    def finish(self) -> Path:
        """Close and rename ``<out>.partial`` to ``out``."""
        self.close()
        os.replace(self.path, self.out)
        return self.out

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class RunOutput:
    """The output of a streamed run: the checks before any work, the settings, the resume.

    Args:
        out: the final output file.
        settings: what decides the output rows, one ``key=value`` per line (not the number of
            workers): kept beside ``OUT.partial`` so that a resumed run uses the same.
        resume: continue an interrupted run (``OUT.partial``), or add to a finished ``OUT``.
        overwrite: replace an existing ``OUT`` (and an interrupted run's ``OUT.partial``).
        finished_final: why a finished ``OUT`` cannot be resumed, if it cannot (a file that does
            not say which frames it has done); ``None``: ``resume`` may add to it.

    Raises:
        MarkerclError: ``out`` is a folder; it exists without ``resume`` or ``overwrite``; an
            interrupted run exists without either; or it was started with other settings.
    """

    def __init__(
        self, out: Path, settings: str, *, resume: bool, overwrite: bool, finished_final: str | None = None
    ) -> None:
        self.out = out = Path(out)
        self.settings = settings
        self.resume = resume
        if out.is_dir():
            raise MarkerclError(f"{out} is a folder: the output needs a file name, e.g. {out / 'poses.csv'}")
        if resume and finished_final is not None and out.exists():
            raise MarkerclError(f"{out} exists and {finished_final}")
        if out.exists() and not (resume or overwrite):
            raise MarkerclError(
                f"{out} exists: pass --resume (resume=True) to continue that run or --overwrite "
                "(overwrite=True) to replace it"
            )
        if not resume and partial_path(out).exists():
            if not overwrite:
                raise MarkerclError(
                    f"{partial_path(out)} holds an interrupted run: pass --resume to continue it "
                    "or --overwrite to start again"
                )
            partial_path(out).unlink()
        self.continuing = resume and partial_path(out).exists()
        sp = settings_path(out)
        if self.continuing and sp.exists():
            before = sp.read_text(encoding="utf-8")
            if before != settings:
                raise MarkerclError(
                    f"{partial_path(out)} was started with other settings "
                    f"({settings_diff(before, settings)}): resume with the same options, or pass "
                    "--overwrite to start again"
                )

    def start(self) -> None:
        """Record the settings (atomically) for a later ``--resume``; call it once the run's input
        is known to be usable, just before the first row."""
        if not self.continuing:
            atomic_write_text(settings_path(self.out), self.settings)

    def done(self) -> None:
        """The run finished: its settings file goes with its ``.partial`` file."""
        settings_path(self.out).unlink(missing_ok=True)


def settings_diff(before: str, now: str) -> str:
    """The keys of two settings texts that differ, ``key: A then, B now`` (detector options summarised)."""
    a = dict(line.split("=", 1) for line in before.splitlines() if "=" in line)
    b = dict(line.split("=", 1) for line in now.splitlines() if "=" in line)
    keys = [k for k in dict.fromkeys(list(a) + list(b)) if a.get(k) != b.get(k)]
    return ", ".join(f"{k}: {a.get(k)} then, {b.get(k)} now" if k != "detector" else "detection options" for k in keys)
