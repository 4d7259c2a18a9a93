"""Streaming output: append + flush per row, torn-line recovery, resume without redoing rows."""

import pytest

from markercl.errors import InputFileError
from markercl.io.stream import RowStream, partial_path

HEADER = ["frame", "status", "x"]


def test_rows_stream_to_partial_and_finish_renames(tmp_path):
    out = tmp_path / "poses.csv"
    s = RowStream(out, HEADER)
    s.write(["0", "ok", "1.5"])
    # already on disk before the run finishes
    assert partial_path(out).read_text() == "frame,status,x\n0,ok,1.5\n"
    assert not out.exists()
    s.write(["1", "leds_not_found", ""])
    s.finish()
    assert out.read_text() == "frame,status,x\n0,ok,1.5\n1,leds_not_found,\n"
    assert not partial_path(out).exists()


def test_resume_after_interruption_drops_torn_line_and_skips_done(tmp_path):
    out = tmp_path / "poses.csv"
    s = RowStream(out, HEADER)
    s.write(["0", "ok", "1"])
    s.write(["1", "ok", "2"])
    s.close()  # the run dies here ...
    with open(partial_path(out), "a") as f:
        f.write("2,o")  # ... in the middle of a line
    s = RowStream(out, HEADER, resume=True)
    assert set(s.done) == {"0", "1"}
    s.write(["2", "ok", "3"])
    s.finish()
    assert out.read_text().splitlines() == ["frame,status,x", "0,ok,1", "1,ok,2", "2,ok,3"]


def test_resume_of_a_finished_file_and_header_mismatch(tmp_path):
    out = tmp_path / "poses.csv"
    out.write_text("frame,status,x\n0,ok,1\n")
    s = RowStream(out, HEADER, resume=True)
    assert set(s.done) == {"0"}
    s.finish()
    assert out.read_text().splitlines() == ["frame,status,x", "0,ok,1"]
    out.write_text("a,b,c\n")
    with pytest.raises(InputFileError, match="cannot resume"):
        RowStream(out, HEADER, resume=True)


def test_run_output_rules(tmp_path):
    from markercl.errors import MarkerclError
    from markercl.io.stream import RunOutput, settings_path

    out = tmp_path / "p.csv"
    with pytest.raises(MarkerclError, match="is a folder"):
        RunOutput(tmp_path, "a=1\n", resume=False, overwrite=True)
    run = RunOutput(out, "a=1\n", resume=False, overwrite=False)
    run.start()
    assert settings_path(out).read_text() == "a=1\n"
    RowStream(out, HEADER).close()  # interrupted
    with pytest.raises(MarkerclError, match="interrupted run"):
        RunOutput(out, "a=1\n", resume=False, overwrite=False)
    with pytest.raises(MarkerclError, match="a: 1 then, 2 now"):
        RunOutput(out, "a=2\n", resume=True, overwrite=False)
    run = RunOutput(out, "a=1\n", resume=True, overwrite=False)
    assert run.continuing
    run.done()
    assert not settings_path(out).exists()
    RunOutput(out, "a=2\n", resume=False, overwrite=True)  # starts again: the interrupted run is dropped
    assert not partial_path(out).exists()
    out.write_text("frame,status,x\n")
    with pytest.raises(MarkerclError, match="exists: pass --resume"):
        RunOutput(out, "a=1\n", resume=False, overwrite=False)
    with pytest.raises(MarkerclError, match="cannot go on"):
        RunOutput(out, "a=1\n", resume=True, overwrite=False, finished_final="cannot go on")


def test_resume_keeps_only_the_rows_it_is_told_to(tmp_path):
    out = tmp_path / "c.csv"
    s = RowStream(out, HEADER)
    for row in (["0", "ok", "1"], ["0", "ok", "2"], ["1", "ok", "3"]):
        s.write(row)
    s.close()
    s = RowStream(out, HEADER, resume=True, keep={"0"}.__contains__)
    assert set(s.done) == {"0"}
    s.finish()
    assert out.read_text().splitlines() == ["frame,status,x", "0,ok,1", "0,ok,2"]
