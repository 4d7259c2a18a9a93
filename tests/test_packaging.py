"""The package as a newcomer meets it: the CLI, the README commands, the layering."""

import re
import subprocess
import sys

import pytest
from click.testing import CliRunner

import markercl
from markercl.cli import cli
from tests.conftest import ROOT


def test_version_and_help():
    r = CliRunner().invoke(cli, ["--version"])
    assert r.exit_code == 0 and markercl.__version__ in r.output
    r = CliRunner().invoke(cli, ["--help"])
    assert r.exit_code == 0 and "info" in r.output


def test_every_command_has_help():
    runner = CliRunner()
    names = cli.list_commands(None)
    assert "info" in names
    for name in names:
        r = runner.invoke(cli, [name, "--help"])
        assert r.exit_code == 0, (name, r.output)


def test_user_errors_are_one_line_and_exit_1(tmp_path):
    r = CliRunner().invoke(cli, ["info", str(tmp_path / "missing.yaml")])
    assert r.exit_code == 1
    assert "markercl: error:" in r.output and "missing.yaml" in r.output and "Traceback" not in r.output


def test_ci_runs_exactly_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    cmd = [ln for ln in ci.splitlines() if ln.startswith("python3 -m venv")]
    assert len(cmd) == 1, "the test command is one line of .ci/run"
    assert cmd[0] in readme, "README.md must give the command .ci/run runs"


# Layers point downward: geometry and solvers are pure numpy (no OpenCV, no rerun, no plotting)
PURE = ["markercl.geometry", "markercl.rig", "markercl.camera"]
PURE_OPTIONAL = ["markercl.solver", "markercl.minimal"]


@pytest.mark.parametrize("module", PURE + PURE_OPTIONAL)
def test_pure_layers_do_not_import_opencv_rerun_or_matplotlib(module):
    code = (
        "import importlib, importlib.util, sys\n"
        f"m = {module!r}\n"
        "if importlib.util.find_spec(m) is None: sys.exit(3)\n"
        "importlib.import_module(m)\n"
        "bad = sorted(k for k in ('cv2', 'rerun', 'matplotlib') if k in sys.modules)\n"
        "print(','.join(bad)); sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if r.returncode == 3:
        pytest.skip(f"{module} does not exist yet")
    assert r.returncode == 0, f"{module} pulls in {r.stdout.strip()} {r.stderr[-500:]}"


def test_only_one_module_talks_to_rerun():
    offenders = []
    for p in (ROOT / "markercl").rglob("*.py"):
        if p.name == "rerun_log.py":
            continue
        if re.search(r"^\s*(import rerun|from rerun)", p.read_text(), re.M):
            offenders.append(str(p.relative_to(ROOT)))
    assert offenders == []


def test_cli_help_does_not_import_heavy_modules():
    code = (
        "import sys\nfrom markercl.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print('HEAVY:' + ','.join(k for k in ('rerun', 'matplotlib', 'scipy', 'cv2') if k in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.strip().splitlines()[-1] == "HEAVY:"
