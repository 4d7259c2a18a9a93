"""Calibration boards: what is printed, and where its corners are.

Convention (one for both kinds of board):

* ``cols`` and ``rows`` count **inner corners**, the points where four
  squares meet, along the board's ``x`` axis (one row of corners) and its
  ``y`` axis (one column of corners). This is OpenCV's chessboard
  ``patternSize = (cols, rows) = (points_per_row, points_per_column)``. A
  board of 10 x 7 *squares* has 9 x 6 inner corners: ``cols=9, rows=6``.
* A ChArUco board with ``cols x rows`` inner corners has
  ``(cols + 1) x (rows + 1)`` squares, which is the size OpenCV's
  ``cv2.aruco.CharucoBoard((cols + 1, rows + 1), ...)`` and most board
  generators (OpenCV's ``generate_pattern.py``, calib.io) ask for.
* The board frame has its origin at the first inner corner, ``x`` along a
  row of corners, ``y`` along a column, ``z = x cross y`` (into the board
  for a board seen from the front). Corner ``k = j * cols + i`` (row-major,
  OpenCV's order) lies at ``(i * square, j * square, 0)`` metres.
* The squares therefore cover ``x`` in ``[-square, cols * square]`` and
  ``y`` in ``[-square, rows * square]``. The top-left square (around the
  board-frame point ``(-square/2, -square/2)``) is black on a
  checkerboard; on a ChArUco board its colour is OpenCV's (it depends on
  the legacy-pattern switch for an even number of squares per column).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import cv2

__all__ = ["Board", "BOARD_KINDS", "DEFAULT_DICTIONARY", "aruco_dictionary_names"]

BOARD_KINDS = ("checkerboard", "charuco")
DEFAULT_DICTIONARY = "DICT_5X5_100"


def aruco_dictionary_names() -> list[str]:
    """Names of the predefined ArUco dictionaries of the installed OpenCV (``DICT_*``)."""
    import cv2

    if not hasattr(cv2, "aruco"):
        return []
    names = {n for n in dir(cv2.aruco) if n.startswith("DICT_") and n == n.upper()}
    return sorted(names)


@dataclass(frozen=True)
class Board:
    """A planar calibration board.

    Attributes:
        kind: ``"checkerboard"`` or ``"charuco"``.
        cols: inner corners along the board's ``x`` axis (OpenCV's pattern width).
        rows: inner corners along the board's ``y`` axis (OpenCV's pattern height).
        square: side of one square, metres.
        marker: ChArUco only (required), side of one ArUco marker, metres (``< square``).
            Markers of at most 0.6 of the square leave room for accurate corners
            (``docs/calibrate.md``).
        dictionary: ChArUco only, the ArUco dictionary name (``DICT_5X5_100``, ...).
        legacy: ChArUco only, OpenCV's pre-4.6 layout for an even number of
            square rows (``CharucoBoard.setLegacyPattern``), as printed by
            old OpenCV versions and some third-party generators.

    Raises:
        ValueError: a size that cannot be a board, or a ChArUco option that
            the installed OpenCV does not provide.
    """

    kind: str = "checkerboard"
    cols: int = 9
    rows: int = 6
    square: float = 0.025
    marker: float | None = None
    dictionary: str | None = None
    legacy: bool = False

    def __post_init__(self):
        if self.kind not in BOARD_KINDS:
            raise ValueError(f"unknown board {self.kind!r}; expected one of {', '.join(BOARD_KINDS)}")
        for attr in ("cols", "rows"):
            v = getattr(self, attr)
            if isinstance(v, bool) or int(v) != v:
                raise ValueError(f"{attr} must be an integer (inner corners), got {v!r}")
            object.__setattr__(self, attr, int(v))
        low = 3 if self.kind == "checkerboard" else 2
        if self.cols < low or self.rows < low:
            raise ValueError(
                f"a {self.kind} needs at least {low} inner corners each way "
                f"(cols and rows count inner corners, not squares); got {self.cols} x {self.rows}"
            )
        if not (np.isfinite(self.square) and self.square > 0):
            raise ValueError(f"square must be a positive length in metres, got {self.square!r}")
        object.__setattr__(self, "square", float(self.square))
        if self.kind == "checkerboard":
            if self.marker is not None or self.dictionary is not None or self.legacy:
                raise ValueError("marker, dictionary and legacy apply to a ChArUco board only")
            return
        if self.marker is None:
            raise ValueError("a ChArUco board needs the side of its markers (marker, metres)")
        if not (np.isfinite(self.marker) and 0 < self.marker < self.square):
            raise ValueError(
                f"the marker side must be positive and smaller than the square ({self.square} m), got {self.marker!r}"
            )
        object.__setattr__(self, "marker", float(self.marker))
        if self.dictionary is None:
            object.__setattr__(self, "dictionary", DEFAULT_DICTIONARY)
        names = aruco_dictionary_names()
        if not names:
            raise ValueError("this OpenCV has no aruco module: ChArUco boards are not available")
        if self.dictionary not in names:
            raise ValueError(f"unknown ArUco dictionary {self.dictionary!r}; this OpenCV knows {', '.join(names)}")
        need = self.n_markers
        have = self._dictionary_size()
        if need > have:
            raise ValueError(
                f"a ChArUco board of {self.squares[0]} x {self.squares[1]} squares needs {need} "
                f"markers but {self.dictionary} has only {have}"
            )

    # ----------------------------------------------------------------- sizes
    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's chessboard pattern size ``(cols, rows)`` of inner corners."""
        return (self.cols, self.rows)

    @property
    def squares(self) -> tuple[int, int]:
        """Number of squares ``(along x, along y)``: ``(cols + 1, rows + 1)``."""
        return (self.cols + 1, self.rows + 1)

    @property
    def n_corners(self) -> int:
        """The number of inner corners, ``cols * rows``."""
        return self.cols * self.rows

    @property
    def n_markers(self) -> int:
        """ChArUco: number of ArUco markers (one in every white square); 0 for a checkerboard."""
        if self.kind != "charuco":
            return 0
        nx, ny = self.squares
        return (nx * ny) // 2

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the squares in the board frame, metres."""
        s = self.square
        return (-s, self.cols * s, -s, self.rows * s)

    @cached_property
    def object_points(self) -> np.ndarray:
        """``(cols * rows, 3)`` corner positions in the board frame, metres, in OpenCV's order."""
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        pts = np.stack([i.ravel() * self.square, j.ravel() * self.square, np.zeros(i.size)], axis=1)
        pts.setflags(write=False)
        return pts

    def describe(self) -> str:
        """One line for reports: kind, corners, squares, sizes."""
        nx, ny = self.squares
        text = (
            f"{self.kind} {self.cols}x{self.rows} inner corners ({nx}x{ny} squares), square {self.square * 1000:g} mm"
        )
        if self.kind == "charuco":
            text += f", marker {self.marker * 1000:g} mm, {self.dictionary}" + (
                ", legacy layout" if self.legacy else ""
            )
        return text

    def to_dict(self) -> dict:
        """The board's parameters as a plain dict (kind, size, square; ChArUco: marker, dictionary)."""
        d = {"kind": self.kind, "cols": self.cols, "rows": self.rows, "square": self.square}
        if self.kind == "charuco":
            d.update(marker=self.marker, dictionary=self.dictionary, legacy=self.legacy)
        return d

    # ---------------------------------------------------------------- OpenCV
    def _dictionary_size(self) -> int:
        return int(self.cv_dictionary().bytesList.shape[0])

    def cv_dictionary(self) -> cv2.aruco.Dictionary:
        """The ``cv2.aruco.Dictionary`` of a ChArUco board."""
        import cv2

        if self.kind != "charuco":
            raise ValueError("a checkerboard has no ArUco dictionary")
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def cv_charuco_board(self) -> cv2.aruco.CharucoBoard:
        """The equivalent ``cv2.aruco.CharucoBoard`` (OpenCV >= 4.7 API).

        OpenCV's ChArUco corner ``k`` is our corner ``k``; OpenCV puts it at
        ``((i + 1) * square, (j + 1) * square)``, one square further from
        the origin than :attr:`object_points` (its origin is the board's
        outer corner).
        """
        import cv2

        if self.kind != "charuco":
            raise ValueError("not a ChArUco board")
        board = cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, self.cv_dictionary())
        board.setLegacyPattern(bool(self.legacy))
        return board
