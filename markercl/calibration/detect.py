"""Board corners in one image, refined to sub-pixel accuracy.

Checkerboard: the corners are *found* with OpenCV's sector-based detector
``cv2.findChessboardCornersSB`` (robust to blur, noise and strong
distortion), falling back to the classic ``cv2.findChessboardCorners``;
either way they are *refined* with ``cv2.cornerSubPix`` in a window sized
from the local corner spacing. On rendered views with exact ground truth
(``scripts/study_calibrate.py``) the refinement matters: SB's own sub-pixel
positions are off by 0.1-0.7 px RMS on tilted boards with 12-30 px squares,
the refined ones by about 0.02-0.04 px (``docs/calibrate.md``). On small
squares (under about 10 px) SB occasionally returns a corner several
pixels off that the refinement cannot pull back; every refined corner is
therefore checked (:func:`validate_corners`: a corner must look the same
turned by 180 degrees, and must not coincide with another) and dropped if
it fails, leaving a partial view.

ChArUco: ``cv2.aruco.CharucoDetector`` finds the markers, interpolates the
chessboard corners between them and refines them with windows that stay
clear of the markers (OpenCV >= 4.7 API). A second refinement with the
checkerboard's windows would reach into the markers and is worse (measured:
0.26-0.33 px RMS against OpenCV's 0.16 px at 9-30 px squares); ChArUco
corners are therefore less accurate than checkerboard corners at the same
square size in pixels.

Pixel convention (``docs/conventions.md``): the centre of the top-left pixel
is ``(0, 0)``, as in OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from markercl.calibration.boards import Board

__all__ = [
    "BoardDetection",
    "DETECTORS",
    "corner_spacing_px",
    "detect_board",
    "board_extent",
    "is_junction",
    "refine_corners",
    "symmetry_score",
    "validate_corners",
]

DETECTORS = ("auto", "sb", "classic")
# cornerSubPix: half window = this fraction of the distance to the nearest neighbouring corner
_WIN_FRACTION = 0.4
_WIN_MIN, _WIN_MAX = 2, 12
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
# fewest corners a view must show to be used (ChArUco, or a checkerboard after validation)
MIN_CHARUCO_CORNERS = 6
MIN_CORNERS = MIN_CHARUCO_CORNERS
# corners less point-symmetric than this are dropped (see symmetry_score)
MAX_SYMMETRY_SCORE = 0.2


@dataclass(frozen=True)
class BoardDetection:
    """The board corners found in one image.

    Attributes:
        status: ``"ok"``, ``"not_found"``, ``"too_few_corners"`` (ChArUco) or
            ``"larger_board"`` (the pattern found is part of a board with more
            inner corners: ``--cols``/``--rows`` do not match it).
        uv_px: ``(N, 2)`` corner pixels (``N = 0`` unless ``ok``).
        corner_ids: ``(N,)`` indices into :attr:`Board.object_points`.
        method: which detector found them (``"sb"``, ``"classic"``, ``"charuco"``).
        reason: why not, where not ``ok``.
        n_dropped: corners found but dropped by :func:`validate_corners`.
        board_size: ``larger_board``: the inner corners the view shows at least, ``(cols, rows)``.
    """

    status: str
    uv_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    corner_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    method: str = ""
    reason: str = ""
    n_dropped: int = 0
    board_size: tuple[int, int] | None = None

    @property
    def ok(self) -> bool:
        """True when the board was found (``status == "ok"``)."""
        return self.status == "ok"


def refine_corners(gray: np.ndarray, uv_px: np.ndarray, neighbours_px: np.ndarray) -> np.ndarray:
    """``cv2.cornerSubPix`` on each corner with a window scaled to its neighbours.

    Args:
        gray: ``(H, W)`` uint8 image.
        uv_px: ``(N, 2)`` initial corners.
        neighbours_px: ``(N,)`` distance from each corner to its nearest
            neighbouring corner, pixels; the half window is 40 % of it
            (2 to 12 px), so that no other corner falls inside the window.

    Returns:
        ``(N, 2)`` float64 refined corners.
    """
    uv = np.asarray(uv_px, dtype=np.float32).reshape(-1, 1, 2).copy()
    half = np.clip(np.floor(_WIN_FRACTION * np.asarray(neighbours_px)), _WIN_MIN, _WIN_MAX).astype(int)
    for w in np.unique(half):
        sel = np.flatnonzero(half == w)
        pts = np.ascontiguousarray(uv[sel])
        uv[sel] = cv2.cornerSubPix(gray, pts, (int(w), int(w)), (-1, -1), _SUBPIX_CRITERIA)
    return uv.reshape(-1, 2).astype(np.float64)


def symmetry_score(gray: np.ndarray, uv_px: np.ndarray, half_px: np.ndarray) -> np.ndarray:
    """How far each corner's neighbourhood is from point symmetry, ``(N,)``.

    A checkerboard corner (an X junction) looks the same turned by 180
    degrees about itself, under any local affine map (perspective, lens
    distortion); a point on an edge looks inverted. The score is
    ``sum (P - rot180(P))^2 / sum (P - mean P)^2`` over the ``(2h+1)^2``
    patch ``P`` around the corner (bilinear samples): about 0 at a corner,
    about 2 on an edge. Measured on rendered views (``scripts/study_calibrate.py``):
    at most 0.04 for corners within 0.3 px of the truth, 0.24 and more for
    corners left 4-8 px off on an edge. (The centre of a square is
    point-symmetric too; such a corner, rarer still, is left to the
    calibration's corner rejection.)
    """
    f = gray.astype(np.float32)
    out = np.empty(len(uv_px))
    for k, ((u, v), h) in enumerate(zip(np.asarray(uv_px, dtype=np.float64), np.asarray(half_px))):
        g = np.arange(-int(h), int(h) + 1, dtype=np.float32)
        X, Y = np.meshgrid(g, g)
        P = cv2.remap(
            f, (u + X).astype(np.float32), (v + Y).astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).astype(np.float64)
        den = np.sum((P - P.mean()) ** 2)
        out[k] = np.sum((P - P[::-1, ::-1]) ** 2) / den if den > 0 else np.inf
    return out


def validate_corners(gray: np.ndarray, uv_px: np.ndarray, corner_ids: np.ndarray, cols: int) -> np.ndarray:
    """Mask of the corners to keep: point-symmetric (:func:`symmetry_score` below
    :data:`MAX_SYMMETRY_SCORE`) and not coinciding with another detected corner
    (closer than half the median corner spacing, which happens when the detector
    assigns one image corner to two grid positions; both are dropped)."""
    uv = np.asarray(uv_px, dtype=np.float64)
    if len(uv) < 2:
        return np.ones(len(uv), dtype=bool)
    spacing = corner_spacing_px(uv, corner_ids, cols)
    d = np.linalg.norm(uv[:, None, :] - uv[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    dup = d.min(axis=1) < 0.5 * np.median(spacing)
    # the duplicates shrink their own spacing estimate; size windows from the median of the rest
    ref = np.where(dup, np.median(spacing[~dup]) if np.any(~dup) else np.median(spacing), spacing)
    half = np.clip(np.floor(_WIN_FRACTION * ref), _WIN_MIN, _WIN_MAX)
    return ~dup & (symmetry_score(gray, uv, half) <= MAX_SYMMETRY_SCORE)


def is_junction(gray: np.ndarray, uv_px: np.ndarray, half_px: float) -> np.ndarray:
    """Which points are checkerboard X junctions, ``(N,) bool``.

    An X junction looks the same turned by 180 degrees (:func:`symmetry_score` at most
    :data:`MAX_SYMMETRY_SCORE`) and inverted turned by 90 degrees (the patch correlates with
    its quarter turn below -0.5); a flat area, an edge, an L or T corner of the board's
    border and the middle of a square fail one or the other.
    """
    f = gray.astype(np.float32)
    h = int(max(_WIN_MIN, half_px))
    g = np.arange(-h, h + 1, dtype=np.float32)
    X, Y = np.meshgrid(g, g)
    out = np.zeros(len(uv_px), dtype=bool)
    sym = symmetry_score(gray, uv_px, np.full(len(uv_px), h))
    for k, (u, v) in enumerate(np.asarray(uv_px, dtype=np.float64)):
        P = cv2.remap(f, (u + X).astype(np.float32), (v + Y).astype(np.float32), cv2.INTER_LINEAR).astype(np.float64)
        P -= P.mean()
        Q = np.rot90(P)
        den = math.sqrt(float(np.sum(P * P)) * float(np.sum(Q * Q)))
        out[k] = den > 0 and float(np.sum(P * Q)) / den < -0.2 and sym[k] <= MAX_SYMMETRY_SCORE
    return out


def _extra_lines(gray: np.ndarray, grid: np.ndarray, spacing: float) -> int:
    """How many more lines of X junctions continue the grid beyond its last line ``grid[-1]``.

    ``grid`` is ``(m, n, 2)``: ``m`` lines of ``n`` corners, the last one outermost. Each next line is
    extrapolated from the last three (second order: it follows perspective and lens distortion),
    its points snapped with ``cv2.cornerSubPix`` and tested with :func:`is_junction`; it counts when
    at least 3 of its points lie in the image and 75 % of those are junctions near the prediction.
    """
    H, W = gray.shape
    lines = [line for line in grid[-3:]]
    found = 0
    while found < 30:
        if len(lines) >= 3:
            nxt = 3 * lines[-1] - 3 * lines[-2] + lines[-3]
        else:
            nxt = 2 * lines[-1] - lines[-2]
        m = spacing
        inside = (nxt[:, 0] > m) & (nxt[:, 0] < W - 1 - m) & (nxt[:, 1] > m) & (nxt[:, 1] < H - 1 - m)
        if int(inside.sum()) < 3:
            break
        pts = nxt[inside]
        snapped = refine_corners(gray, pts, np.full(len(pts), spacing))
        near = np.linalg.norm(snapped - pts, axis=1) < 0.35 * spacing
        ok = near & is_junction(gray, snapped, _WIN_FRACTION * spacing)
        if ok.mean() < 0.6:
            break
        line = nxt.copy()
        line[inside] = np.where(ok[:, None], snapped, pts)
        lines.append(line)
        found += 1
    return found


def board_extent(gray: np.ndarray, uv_px: np.ndarray, cols: int, rows: int) -> tuple[int, int]:
    """The inner corners a view shows at least, ``(cols, rows)``.

    The detected ``cols x rows`` pattern's lines that are lines of X junctions (a detector may take
    the board's outer edge for one), plus the lines of X junctions that continue it on each side:
    a pattern smaller than the board (``--cols``/``--rows`` too small) is found as a part of it.

    Args:
        gray: ``(H, W)`` uint8 image.
        uv_px: ``(cols * rows, 2)`` the detected corners, row by row (OpenCV's order).
        cols, rows: the pattern size they were detected with.

    Returns:
        ``(cols, rows)`` seen, at least the pattern's own where it is all junctions.
    """
    g = np.asarray(uv_px, dtype=np.float64).reshape(rows, cols, 2)
    spacing = float(np.median(corner_spacing_px(g.reshape(-1, 2), np.arange(rows * cols), cols)))
    junction = is_junction(gray, g.reshape(-1, 2), _WIN_FRACTION * spacing).reshape(rows, cols)
    valid_cols = int(np.sum(junction.mean(axis=0) >= 0.6))
    valid_rows = int(np.sum(junction.mean(axis=1) >= 0.6))
    by_col = np.swapaxes(g, 0, 1)
    extra_c = _extra_lines(gray, by_col, spacing) + _extra_lines(gray, by_col[::-1], spacing)
    extra_r = _extra_lines(gray, g, spacing) + _extra_lines(gray, g[::-1], spacing)
    return valid_cols + extra_c, valid_rows + extra_r


def corner_spacing_px(uv_px: np.ndarray, corner_ids: np.ndarray, cols: int) -> np.ndarray:
    """Local corner spacing in pixels: for each corner, the smallest pixel distance to
    another detected corner divided by their distance on the board grid (in squares).

    Shapes: ``(N, 2), (N,) -> (N,)``. Missing neighbours (ChArUco) do not
    inflate it, so a window scaled to it never reaches another corner.
    """
    uv = np.asarray(uv_px, dtype=np.float64)
    ids = np.asarray(corner_ids)
    g = np.stack([ids % cols, ids // cols], axis=1).astype(np.float64)
    d_px = np.linalg.norm(uv[:, None, :] - uv[None, :, :], axis=-1)
    d_grid = np.linalg.norm(g[:, None, :] - g[None, :, :], axis=-1)
    np.fill_diagonal(d_grid, 1.0)
    ratio = d_px / d_grid
    np.fill_diagonal(ratio, np.inf)
    return ratio.min(axis=1)


def detect_board(gray: np.ndarray, board: Board, detector: str = "auto") -> BoardDetection:
    """Find and refine the corners of ``board`` in one grey image.

    Args:
        gray: ``(H, W)`` uint8 image.
        board: the board.
        detector: checkerboard only: ``"auto"`` (SB, then classic),
            ``"sb"`` or ``"classic"``.

    Returns:
        A :class:`BoardDetection`; a board that is not found is a status,
        not an exception.
    """
    if detector not in DETECTORS:
        raise ValueError(f"unknown detector {detector!r}; expected one of {DETECTORS}")
    gray = np.ascontiguousarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"expected an (H, W) uint8 image, got {gray.shape} {gray.dtype}")
    if board.kind == "charuco":
        return _detect_charuco(gray, board)
    size = board.pattern_size
    found, corners, method = False, None, ""
    if detector in ("auto", "sb"):
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
        found, corners = cv2.findChessboardCornersSB(gray, size, flags=flags)
        method = "sb"
    if not found and detector in ("auto", "classic"):
        # FAST_CHECK: a failed search costs 0.01 s instead of 1-4 s (measured on 800x600 fisheye views)
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
        found, corners = cv2.findChessboardCorners(gray, size, flags=flags)
        method = "classic"
    if not found or corners is None or len(corners) != board.n_corners:
        tried = {"auto": "SB and classic detectors", "sb": "SB detector", "classic": "classic detector"}[detector]
        return BoardDetection(
            "not_found", reason=f"no {board.cols}x{board.rows} inner-corner checkerboard found ({tried})"
        )
    uv = corners.reshape(-1, 2).astype(np.float64)
    ids = np.arange(board.n_corners)
    uv = refine_corners(gray, uv, corner_spacing_px(uv, ids, board.cols))
    seen = board_extent(gray, uv, board.cols, board.rows)
    if seen[0] > board.cols or seen[1] > board.rows:
        return BoardDetection(
            "larger_board",
            reason=f"the {board.cols}x{board.rows} pattern found is part of a board with at least "
            f"{seen[0]}x{seen[1]} inner corners",
            method=method,
            board_size=seen,
        )
    keep = validate_corners(gray, uv, ids, board.cols)
    n_bad = int((~keep).sum())
    if n_bad:
        uv, ids = uv[keep], ids[keep]
        if len(ids) < max(MIN_CORNERS, board.n_corners // 2):
            return BoardDetection(
                "too_few_corners",
                reason=f"{n_bad} of {board.n_corners} corners failed validation (not an X junction or found twice)",
                method=method,
                n_dropped=n_bad,
            )
    return BoardDetection("ok", uv, ids, method, n_dropped=n_bad)


def _detect_charuco(gray: np.ndarray, board: Board) -> BoardDetection:
    cv_board = board.cv_charuco_board()
    det = cv2.aruco.CharucoDetector(cv_board)
    corners, ids, marker_corners, marker_ids = det.detectBoard(gray)
    n_markers = 0 if marker_ids is None else len(marker_ids)
    if corners is None or ids is None or len(ids) == 0:
        if n_markers == 0:
            return BoardDetection("not_found", reason=f"no {board.dictionary} markers found")
        return BoardDetection(
            "not_found",
            reason=(
                f"{n_markers} {board.dictionary} markers found but no ChArUco corners: check --cols/--rows "
                f"(inner corners; this board has {board.squares[0]}x{board.squares[1]} squares) and the legacy "
                f"layout switch"
            ),
        )
    ids = ids.reshape(-1).astype(np.intp)
    uv = corners.reshape(-1, 2).astype(np.float64)
    if len(ids) < MIN_CHARUCO_CORNERS:
        return BoardDetection(
            "too_few_corners", reason=f"only {len(ids)} ChArUco corners (need {MIN_CHARUCO_CORNERS})", method="charuco"
        )
    if cv_board.checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
        return BoardDetection(
            "too_few_corners", reason=f"the {len(ids)} ChArUco corners found lie on one line", method="charuco"
        )
    order = np.argsort(ids)
    ids, uv = ids[order], uv[order]
    # no second refinement: the window of cornerSubPix must stay inside the white gap between a
    # corner and the nearest markers, which OpenCV's detector already sizes per corner
    return BoardDetection("ok", uv, ids, "charuco")
