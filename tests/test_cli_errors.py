"""Errors, not tracebacks, in every command (issue 13, section 3): outputs checked before the work,
a full disk named, unreachable viewers a warning, workers capped, a line when no frame solved,
evaluate's --out rule."""

from __future__ import annotations

import errno
import json
import os
import socket
import sys
from dataclasses import replace

import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.io.calibration import load_camera, save_camera
from markercl.io.poses import read_poses
from tests.conftest import ROOT
from tests.test_solve import small_copy

SAMPLE = ROOT / "data" / "sample"


def run(*args, **kw):
    return CliRunner().invoke(cli, [str(a) for a in args], **kw)


def one_line_error(r, *needles):
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output and r.output.startswith("markercl: error:"), r.output
    assert r.output.strip().count("\n") == 0, r.output
    for n in needles:
        assert n in r.output, (n, r.output)


@pytest.fixture(scope="module")
def poses_and_mocap(tmp_path_factory):
    """The sample's poses (solved once) and its Motive file."""
    d = tmp_path_factory.mktemp("pm")
    r = run("solve", SAMPLE, "--out", d / "poses.csv", "-q", "--workers", "1")
    assert r.exit_code == 0, r.output
    return d / "poses.csv", SAMPLE / "mocap.csv"


# --- outputs that cannot be written, before the work ---------------------------------------------


def _commands(ds, poses, mocap, bad):
    """Every command with one output at ``bad`` (a path that cannot be written)."""
    board = ["--cols", "9", "--rows", "6", "--square", "0.03"]
    return [
        ("solve", ["solve", ds, "--out", bad]),
        ("solve --rrd", ["solve", ds, "--out", ds.parent / "p.csv", "--rrd", bad]),
        ("detect", ["detect", ds, "--out", bad]),
        ("detect --report", ["detect", ds, "--out", ds.parent / "c.csv", "--report", bad]),
        ("evaluate", ["evaluate", poses, mocap, "--body-b", "RigB", "--out", bad, "--no-plots"]),
        ("evaluate --rrd", ["evaluate", poses, mocap, "--body-b", "RigB", "--out", ds.parent / "e", "--rrd", bad]),
        (
            "evaluate --save-alignment",
            ["evaluate", poses, mocap, "--body-b", "RigB", "--out", ds.parent / "e2", "--save-alignment", bad],
        ),
        ("calibrate", ["calibrate", ds / "a", *board, "--out", bad]),
        ("simulate", ["simulate", bad, "--frames", "1"]),
        ("simulate-board", ["simulate-board", bad, "--views", "1", *board]),
    ]


def test_an_output_under_a_file_is_refused_before_the_work_by_every_command(tmp_path, poses_and_mocap):
    ds = small_copy(tmp_path, 2)
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    bad = a_file / "out" / "x.csv"
    for name, args in _commands(ds, *poses_and_mocap, bad):
        r = run(*args)
        one_line_error(r, str(a_file), "is a file, not a folder")
        assert "position error" not in r.output, name  # evaluate printed its metrics before dying
    assert not (tmp_path / "p.csv").exists() and not (tmp_path / "e").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/sys is Linux's")
def test_an_output_in_a_folder_nobody_can_write_is_refused(tmp_path, poses_and_mocap):
    ds = small_copy(tmp_path, 2)
    for name, args in _commands(ds, *poses_and_mocap, "/sys/markercl-test-output"):
        r = run(*args)
        assert r.exit_code == 1, name
        one_line_error(r, "/sys/markercl-test-output", "cannot write in /sys")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes in read-only folders")
def test_an_output_in_a_read_only_folder_is_refused(tmp_path):
    ds = small_copy(tmp_path, 1)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        one_line_error(run("solve", ds, "--out", ro / "p.csv"), str(ro), "cannot write in")
    finally:
        ro.chmod(0o700)


def test_a_disk_that_fills_up_is_one_line_and_the_finished_files_stay(tmp_path, poses_and_mocap, monkeypatch):
    import markercl.evaluation.plots as plots

    def full(result, out_dir, dpi=120):
        raise OSError(errno.ENOSPC, "No space left on device", str(out_dir / "topview_xz.png"))

    monkeypatch.setattr(plots, "save_figures", full)
    out = tmp_path / "e"
    r = run("evaluate", *poses_and_mocap, "--body-b", "RigB", "--out", out)
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert r.output.splitlines()[-1] == f"markercl: error: {out / 'topview_xz.png'}: No space left on device"
    assert json.loads((out / "metrics.json").read_text())["n_frames"] == 30 and (out / "errors.csv").is_file()


def test_solve_on_a_disk_that_fills_up_keeps_the_rows_written(tmp_path, monkeypatch):
    import markercl.io.stream as stream

    ds = small_copy(tmp_path, 4)
    original = stream.RowStream.write
    calls = []

    def write(self, row):
        calls.append(1)
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        original(self, row)

    monkeypatch.setattr(stream.RowStream, "write", write)
    out = tmp_path / "p.csv"
    r = run("solve", ds, "--out", out, "-q", "--workers", "1")
    one_line_error(r, "p.csv.partial", "No space left on device")
    assert len((tmp_path / "p.csv.partial").read_text().splitlines()) == 1 + 2  # header and the two frames


# --- viewers that cannot be reached ----------------------------------------------------------------


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_spawn_without_a_display_warns_and_the_run_completes(tmp_path, monkeypatch):
    pytest.importorskip("rerun")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("markercl.rerun_log.VIEWER_PORT", _closed_port())  # no viewer of a previous run
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux's")
    ds = small_copy(tmp_path, 3)
    out = tmp_path / "p.csv"
    r = run("solve", ds, "--out", out, "-q", "--workers", "1", "--spawn")
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert "WARNING: --spawn: no display" in r.output and "going on without a viewer" in r.output
    assert read_poses(out).status == ["ok"] * 3


def test_connect_to_nothing_warns_and_the_run_and_its_recording_complete(tmp_path):
    pytest.importorskip("rerun")
    ds = small_copy(tmp_path, 3)
    addr = f"rerun+http://127.0.0.1:{_closed_port()}/proxy"
    out, rrd = tmp_path / "p.csv", tmp_path / "run.rrd"
    r = run("solve", ds, "--out", out, "-q", "--workers", "1", "--connect", addr, "--rrd", rrd)
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert f"WARNING: --connect {addr}: nothing listens" in r.output
    assert read_poses(out).status == ["ok"] * 3 and rrd.stat().st_size > 0
    r = run("solve", ds, "--out", out, "-q", "--overwrite", "--connect", "not-an-address")
    assert r.exit_code == 0 and "cannot read the address" in r.output


def test_evaluate_connect_to_nothing_warns(tmp_path, poses_and_mocap):
    pytest.importorskip("rerun")
    addr = f"rerun+http://127.0.0.1:{_closed_port()}/proxy"
    r = run("evaluate", *poses_and_mocap, "--body-b", "RigB", "--out", tmp_path / "e", "--no-plots", "--connect", addr)
    assert r.exit_code == 0 and "nothing listens" in r.output and (tmp_path / "e" / "metrics.json").is_file()


# --- workers, summaries ----------------------------------------------------------------------------


def test_workers_above_the_cores_are_capped_with_a_note(tmp_path):
    from markercl.cli.cmd_solve import usable_cores

    ds = small_copy(tmp_path, 4)
    r = run("solve", ds, "--out", tmp_path / "p.csv", "--workers", "64")
    assert r.exit_code == 0, r.output
    cores = usable_cores()
    assert f"note: --workers 64 is more than the {cores} usable cores: using {cores}" in r.output
    assert f"({min(cores, 4)} worker" in r.output


def _wrong_size_dataset(tmp_path, n=3):
    """The sample's frames with calibrations that say 1600x1200 (the images are 800x600)."""
    ds = small_copy(tmp_path, n)
    text = (ds / "dataset.yaml").read_text()
    for name in ("cam_a", "cam_b"):
        cam = load_camera(ROOT / "calib" / f"{name}.yaml")
        save_camera(replace(cam, width=1600, height=1200), ds / f"{name}.yaml")
        text = text.replace(str(ROOT / "calib" / f"{name}.yaml"), f"{name}.yaml")
    (ds / "dataset.yaml").write_text(text)
    return ds


def test_quiet_solve_says_when_every_frame_failed_the_same_way(tmp_path):
    ds = _wrong_size_dataset(tmp_path)
    r = run("solve", ds, "--out", tmp_path / "p.csv", "-q")
    assert r.exit_code == 0 and "Traceback" not in r.output
    lines = r.output.strip().splitlines()
    assert lines[-1].startswith("markercl: no frame solved: 3 wrong_image_size (e.g. frame 000000:")
    assert "the calibration is for 1600x1200" in lines[-1]
    assert sum("WARNING: rigs." in ln and "every frame will be wrong_image_size" in ln for ln in lines) == 2
    assert read_poses(tmp_path / "p.csv").status == ["wrong_image_size"] * 3


def test_info_reports_images_of_another_size_than_the_calibration(tmp_path):
    ds = _wrong_size_dataset(tmp_path, 1)
    r = run("info", ds)
    assert r.exit_code == 0, r.output
    assert "WARNING: rigs.A.camera: the images are 800x600 but cam_a.yaml is a calibration for 1600x1200" in r.output


# --- evaluate --out follows solve's rule -----------------------------------------------------------


def test_evaluate_out_holding_an_evaluation_needs_overwrite(tmp_path, poses_and_mocap):
    out = tmp_path / "e"
    args = ["evaluate", *poses_and_mocap, "--body-b", "RigB", "--out", out]
    assert run(*args).exit_code == 0
    figures = sorted(p.name for p in out.glob("*.png"))
    assert len(figures) == 5
    before = (out / "metrics.json").read_text()
    r = run(*args, "--align", "umeyama")
    one_line_error(r, str(out), "holds an evaluation already", "--overwrite")
    assert (out / "metrics.json").read_text() == before
    r = run(*args, "--align", "umeyama", "--overwrite", "--no-plots")
    assert r.exit_code == 0, r.output
    assert json.loads((out / "metrics.json").read_text())["alignment"]["method"] == "umeyama"
    assert not list(out.glob("*.png")), "figures of the earlier evaluation would not match its numbers"
    al = tmp_path / "al.yaml"
    assert run(*args, "--overwrite", "--no-plots", "--save-alignment", al).exit_code == 0
    one_line_error(run(*args, "--no-plots", "--out", tmp_path / "e3", "--save-alignment", al), "al.yaml", "exists")


@pytest.mark.skipif(os.name != "posix", reason="a shell script stands in for the viewer")
def test_a_viewer_that_exits_at_once_is_a_warning_not_a_wait(tmp_path, monkeypatch):
    pytest.importorskip("rerun")
    fake = tmp_path / "rerun"
    fake.write_text("#!/bin/sh\necho 'Failed to open connection to X server' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr("markercl.rerun_log.VIEWER_PORT", _closed_port())
    monkeypatch.setattr("markercl.rerun_log._viewer_executable", lambda: str(fake))
    ds = small_copy(tmp_path, 2)
    r = run("solve", ds, "--out", tmp_path / "p.csv", "-q", "--workers", "1", "--spawn")
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert "WARNING: --spawn: the viewer exited at once (code 1; is the display ':99' usable?)" in r.output
    assert read_poses(tmp_path / "p.csv").status == ["ok", "ok"]
