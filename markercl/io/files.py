"""Atomic file writes (a temporary file beside the target, renamed into place), and reading a
text file the user gave with an error that says what is wrong with it.

A reader never sees a half-written file, and an interrupted write leaves the
previous version (or nothing). The file gets the mode an ordinary new file
would (``0666`` minus the umask), not ``tempfile.mkstemp``'s ``0600``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "new_file_mode", "read_user_text"]


def read_user_text(path: Path, error, encoding: str = "utf-8") -> str:
    """The text of ``path``; ``error(path, problem)`` (an :class:`markercl.errors.InputFileError`
    class) is raised for a file that cannot be read or is not text (an image given by mistake)."""
    try:
        return Path(path).read_text(encoding=encoding)
    except UnicodeDecodeError:
        raise error(path, "not a text file (binary content: an image or another binary file?)") from None
    except OSError as exc:
        raise error(path, f"cannot read: {exc.strerror or exc}") from None


def new_file_mode() -> int:
    """``0666`` minus the process umask: the mode ``open(..., "w")`` would give."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike,
    mode: str = "w",
    *,
    encoding: str | None = "utf-8",
    newline: str | None = "",
    fsync: bool = True,
) -> Iterator[IO]:
    """``with atomic_open(p) as f: f.write(...)`` writes ``p`` atomically.

    ``mode`` is ``"w"`` (text) or ``"wb"``; on an exception inside the block the
    temporary file is removed and ``p`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError("mode must be 'w' or 'wb'")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + p.name + ".", suffix=".tmp", dir=p.parent)
    try:
        kw = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb", fsync=fsync) as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, fsync: bool = True) -> Path:
    """Write ``text`` (UTF-8, line endings as given) to ``path`` atomically."""
    with atomic_open(path, "w", fsync=fsync) as f:
        f.write(text)
    return Path(path)
