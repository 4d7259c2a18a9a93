"""Crash-safe row streaming for long runs, with resume.

A run writes its rows to ``<out>.partial`` (CSV), appending and flushing one
frame at a time, and renames the finished file into place at the end. If the
run is interrupted, the ``.partial`` file holds every frame finished so far;
``resume=True`` reads it, drops a torn last line, and continues appending, so
no finished frame is redone and nothing written is lost.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path

__all__ = ["RowStream", "partial_path"]


def partial_path(out: Path) -> Path:
    """``<out>.partial``: where a run streams its rows until it finishes.

    Args:
        out: the final output.

    Returns:
        The path of the partial file beside it.
    """
    return out.with_name(out.name + ".partial")


class RowStream:
    """Append-and-flush CSV rows to ``<out>.partial``; ``finish()`` renames it to ``out``.

    Args:
        out: the final path.
        header: the column names; on resume the existing header must match.
        resume: continue an existing ``.partial`` (or a finished ``out``) file.
        key_column: the column whose values identify finished rows (``frame``).
    """

    def __init__(self, out: Path, header: Sequence[str], resume: bool = False, key_column: int = 0):
        self.out = Path(out)
        self.header = list(header)
        self.path = partial_path(self.out)
        self.done: dict[str, list[str]] = {}
        self.out.parent.mkdir(parents=True, exist_ok=True)
        if resume:
            src = self.path if self.path.exists() else (self.out if self.out.exists() else None)
            if src is not None:
                self.done = self._read_existing(src, key_column)
        if not self.done:
            with open(self.path, "w", newline="", encoding="utf-8") as f:
                csv.writer(f, lineterminator="\n").writerow(self.header)
        self._f = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._f, lineterminator="\n")

    def _read_existing(self, src: Path, key_column: int) -> dict[str, list[str]]:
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
        if src != self.path:
            with open(self.path, "w", encoding="utf-8", newline="") as f:
                f.write(text)
        return {r[key_column]: r for r in rows[1:] if r}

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
