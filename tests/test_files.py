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
