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

from markercl.errors import InputFileError, OutputError

__all__ = [
    "atomic_open",
    "atomic_write_bytes",
    "atomic_write_text",
    "new_file_mode",
    "read_user_text",
    "check_output_file",
    "check_output_folder",
]


def read_user_text(path: Path, error: type[InputFileError], encoding: str = "utf-8") -> str:
    """The text of a file the user gave.

    Args:
        path: the file.
        error: the :class:`~markercl.errors.InputFileError` class to raise, called ``error(path, problem)``.
        encoding: its encoding.

    Returns:
        The text.

    Raises:
        InputFileError: (``error``) the file cannot be read or is not text (an image given by mistake).
    """
    try:
        return Path(path).read_text(encoding=encoding)
    except UnicodeDecodeError:
        raise error(path, "not a text file (binary content: an image or another binary file?)") from None
    except OSError as exc:
        raise error(path, f"cannot read: {exc.strerror or exc}") from None


def _writable_folder(path: Path, target: Path) -> None:
    """Raise :class:`OutputError` unless a file can be created in ``path`` (an existing folder):
    tried, since permissions (as root), read-only mounts and quotas only show when writing."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".markercl-write-test-", dir=path)
    except OSError as exc:
        raise OutputError(target, f"cannot write in {path}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)


def _existing_ancestor(p: Path, target: Path) -> Path:
    a = p
    while not a.exists():
        if a.parent == a:
            break
        a = a.parent
    if a.exists() and not a.is_dir():
        raise OutputError(target, f"cannot be created: {a} is a file, not a folder")
    return a


def check_output_file(path: str | os.PathLike, what: str = "the output") -> Path:
    """Check, before the work starts, that the file ``path`` can be written.

    Args:
        path: the file to be written (its folders may not exist yet).
        what: how the message names it (e.g. ``"--rrd"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: ``path`` is a folder, a path under a file, or in a folder
            where no file can be created (permissions, read-only file system).
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(p, f"{what} is a folder; it needs a file name")
    _writable_folder(_existing_ancestor(p.parent if str(p.parent) else Path("."), p), p)
    return p


def check_output_folder(path: str | os.PathLike, what: str = "the output folder") -> Path:
    """Check, before the work starts, that files can be written in the folder ``path``.

    Args:
        path: the folder (it may not exist yet).
        what: how the message names it.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: ``path`` is a file, under a file, or cannot be written in.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(p, f"{what} is a file; it needs a folder (created if needed)")
    _writable_folder(_existing_ancestor(p, p), p)
    return p


def new_file_mode() -> int:
    """``0666`` minus the process umask: the mode ``open(..., "w")`` would give.

    Returns:
        The mode bits.
    """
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

    On an exception inside the block the temporary file is removed and ``p`` is
    left as it was. Missing folders are created.

    Args:
        path: the file.
        mode: ``"w"`` (text) or ``"wb"``.
        encoding, newline: as :func:`open` (text mode).
        fsync: force the data to disk before the rename.

    Yields:
        The open temporary file.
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
    """Write ``data`` to ``path`` atomically (:func:`atomic_open`).

    Args:
        path: the file.
        data: its content.
        fsync: force it to disk before the rename.

    Returns:
        ``path``.
    """
    with atomic_open(path, "wb", fsync=fsync) as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, fsync: bool = True) -> Path:
    """Write ``text`` (UTF-8, line endings as given) to ``path`` atomically (:func:`atomic_open`).

    Args:
        path: the file.
        text: its content.
        fsync: force it to disk before the rename.

    Returns:
        ``path``.
    """
    with atomic_open(path, "w", fsync=fsync) as f:
        f.write(text)
    return Path(path)
