"""The one exception hierarchy of markercl.

Every error a user can cause with their input (a file, an option) is a
:class:`MarkerclError`; the command line turns it into one clear message and
exit code 1. Programming errors stay ordinary Python exceptions.
"""

from __future__ import annotations

from os import PathLike


class MarkerclError(Exception):
    """Base class of every error caused by the user's input."""


class InputFileError(MarkerclError):
    """A file the user gave is missing, unreadable or malformed.

    The message always names the file and, where there is one, the key or
    line at fault.
    """

    def __init__(self, path: str | PathLike | None, problem: str, key: str | None = None) -> None:
        self.path = None if path is None else str(path)
        self.problem = problem
        self.key = key
        where = self.path if self.path is not None else "<input>"
        if key is not None:
            msg = f"{where}: {key}: {problem}"
        else:
            msg = f"{where}: {problem}"
        super().__init__(msg)


class CalibrationError(InputFileError):
    """A camera calibration file cannot be used."""


class DatasetError(InputFileError):
    """A dataset description (``dataset.yaml``) or its folders cannot be used."""


class MocapFormatError(InputFileError):
    """A motion-capture export cannot be read."""


class OutputError(MarkerclError):
    """An output that cannot be written: a path under a file, a folder without write permission,
    a read-only or full disk. The message names the path and the reason."""

    def __init__(self, path: str | PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class GeometryError(MarkerclError):
    """Input geometry that admits no answer (degenerate, ill-conditioned)."""


class NotSupportedError(MarkerclError):
    """A valid request that markercl does not implement (yet)."""
