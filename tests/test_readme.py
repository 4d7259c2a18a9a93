"""The README's Python blocks run as they are written (from the project folder, as the README says)."""

from __future__ import annotations

import os
import re

import pytest

from tests.conftest import ROOT

BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S)


def test_the_readme_has_python_blocks():
    assert BLOCKS


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_python_block_runs(k, tmp_path, monkeypatch, capsys):
    (tmp_path / "data").symlink_to(ROOT / "data", target_is_directory=True)  # the README's relative paths
    monkeypatch.chdir(tmp_path)
    code = compile(BLOCKS[k], f"README.md python block {k + 1}", "exec")
    exec(code, {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert out.strip(), "the block prints what it computed"
    if "solve_dataset" in BLOCKS[k]:
        assert (tmp_path / "poses.csv").is_file() and "ok: 30" in out
        assert os.path.getsize(tmp_path / "poses.csv") > 0
