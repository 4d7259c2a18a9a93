"""Atomic writes: ordinary file modes, no partial file on failure."""

import os
import stat

import pytest

from markercl.camera import Camera
from markercl.io.calibration import save_camera
from markercl.io.files import atomic_open, atomic_write_text, new_file_mode


def test_atomic_files_get_the_ordinary_mode_not_mkstemps(tmp_path):
    old = os.umask(0o022)
    try:
        p = atomic_write_text(tmp_path / "a.txt", "x")
        assert stat.S_IMODE(p.stat().st_mode) == 0o644 == new_file_mode()
        c = save_camera(Camera(K=[[100.0, 0, 10], [0, 100, 10], [0, 0, 1]], dist=[]), tmp_path / "c.yaml")
        assert stat.S_IMODE(c.stat().st_mode) == 0o644
    finally:
        os.umask(old)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "keep.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_open(p) as f:
            f.write("new, half")
            raise RuntimeError("disk full")
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["keep.txt"]


def test_detect_and_solve_write_their_csv_with_the_same_ordinary_mode(tmp_path):
    from click.testing import CliRunner

    from markercl.cli import cli
    from tests.test_solve import small_copy

    ds = small_copy(tmp_path, 1)
    old = os.umask(0o022)
    try:
        for args in (["detect", ds, "--out", tmp_path / "c.csv"], ["solve", ds, "--out", tmp_path / "p.csv"]):
            r = CliRunner().invoke(cli, [str(a) for a in args] + ["-q"])
            assert r.exit_code == 0, r.output
    finally:
        os.umask(old)
    modes = {stat.S_IMODE((tmp_path / f).stat().st_mode) for f in ("c.csv", "p.csv")}
    assert modes == {0o644}  # not tempfile.mkstemp's 0600
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporary left
