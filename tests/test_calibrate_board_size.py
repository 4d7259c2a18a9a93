"""``--cols``/``--rows`` that do not match the board: a pattern found inside a larger board is
recognised as such, and the calibration is refused with the size the views show."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from markercl.calibration import Board, calibrate_images, detect_board
from markercl.calibration.calibrate import BoardSizeError
from markercl.calibration.detect import BoardDetection, board_extent
from markercl.cli import cli
from markercl.sim.checkerboard import PRESET_POSES, preset_camera, simulate_board_views


@pytest.fixture(scope="module")
def views():
    """Views of a 9x6 inner-corner board (10x7 squares) by the k1 = -0.30 camera, corners found."""
    cam = preset_camera("radtan", 800, 600)
    board = Board("checkerboard", 9, 6, 0.03)
    out = []
    for v in simulate_board_views(cam, board, 3, seed=6, supersample=1, **PRESET_POSES["radtan"]):
        det = detect_board(v.image, board)
        assert det.ok and len(det.corner_ids) == 54
        out.append((v.image, det.uv_px))
    return out


def test_the_whole_board_is_its_own_extent(views):
    for img, uv in views:
        assert board_extent(img, uv, 9, 6) == (9, 6)


@pytest.mark.parametrize(
    "rows,cols,size",
    [
        (slice(0, 5), slice(0, 9), (9, 5)),  # the last row of corners left out
        (slice(1, 6), slice(0, 9), (9, 5)),  # the first
        (slice(0, 6), slice(1, 8), (7, 6)),  # a column at each end
        (slice(1, 5), slice(2, 7), (5, 4)),  # a pattern in the middle
    ],
)
def test_a_pattern_inside_the_board_is_seen_to_continue(views, rows, cols, size):
    for img, uv in views:
        sub = uv.reshape(6, 9, 2)[rows, cols].reshape(-1, 2)
        assert board_extent(img, sub, *size) == (9, 6)


def test_calibrate_refuses_cols_rows_that_are_part_of_the_board(views, tmp_path, monkeypatch):
    """As when ``--cols 8`` finds an 8x6 pattern inside a 9x6 board: refused, naming the board's size."""
    import cv2

    import markercl.calibration.calibrate as C

    paths = []
    for k, (img, _) in enumerate(views):
        p = tmp_path / f"view_{k}.png"
        cv2.imwrite(str(p), img)
        paths.append(p)

    def detect_a_part(gray, board, detector="auto"):  # what OpenCV's detector does on some views
        det = detect_board(gray, Board("checkerboard", 9, 6, 0.03), detector)
        sub = det.uv_px.reshape(6, 9, 2)[:, : board.cols].reshape(-1, 2)
        seen = board_extent(gray, sub, board.cols, board.rows)
        return BoardDetection("larger_board", reason="part of a larger board", board_size=seen)

    monkeypatch.setattr(C, "detect_board", detect_a_part)
    with pytest.raises(BoardSizeError, match="at least 9x6 inner corners.*--cols 9 --rows 6"):
        calibrate_images(paths, Board("checkerboard", 8, 6, 0.03))
    r = CliRunner().invoke(
        cli,
        [
            "calibrate",
            str(tmp_path),
            "--cols",
            "8",
            "--rows",
            "6",
            "--square",
            "0.03",
            "--out",
            str(tmp_path / "c.yaml"),
        ],
    )
    assert r.exit_code == 1 and "Traceback" not in r.output and "--cols 9 --rows 6" in r.output
    assert not (tmp_path / "c.yaml").exists()


def test_views_without_the_pattern_say_the_board_size_may_be_wrong(views, tmp_path):
    import cv2

    p = tmp_path / "view.png"
    cv2.imwrite(str(p), views[0][0])
    r = CliRunner().invoke(
        cli, ["calibrate", str(p), "--cols", "11", "--rows", "6", "--square", "0.03", "--out", str(tmp_path / "c.yaml")]
    )
    assert r.exit_code == 1 and "is the board size right?" in r.output and "INNER corners" in r.output
