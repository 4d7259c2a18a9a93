"""The package as a newcomer meets it: the CLI, the README commands, the layering."""

import ast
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


# Which modules talk to OpenCV (docs/development.md, "Layout"). The math layers never import
# cv2 and importing them does not load it; the camera model imports it lazily, inside the one
# function that uses it (the first guess of the undistortion in Camera.rays_from_pixels), so the
# solver works on rays without OpenCV and reaches it from pixels only through the camera.
# Entries are modules or whole packages (every module below them).
OPENCV_ALLOWED = {
    "markercl.camera": "first guess of the undistortion (cv2.undistortPoints), imported lazily",
    "markercl.detect": "thresholding, connected components, image statistics",
    "markercl.calibration": "board detection and camera calibration",
    "markercl.frames": "image and video decoding",
    "markercl.io.calibration": "OpenCV FileStorage calibration files (cv2.FileStorage)",
    "markercl.evaluation.alignment": "OpenCV's hand-eye methods (cv2.calibrateRobotWorldHandEye)",
    "markercl.frameloop": "one OpenCV thread per worker process (cv2.setNumThreads)",
    "markercl.rerun_log": "JPEG encoding of the images logged to the viewer",
    "markercl.ros": "decoding of bag images (debayering, compressed images)",
    "markercl.sim": "image encoding of simulated boards",
}
# pure numpy (and scipy): no cv2, rerun or matplotlib import anywhere in their source
PURE = ["markercl.geometry", "markercl.rig", "markercl.solver", "markercl.minimal"]
# importing these must not load cv2, rerun or matplotlib (the camera imports cv2 lazily)
IMPORT_LIGHT = PURE + ["markercl.camera"]


def _module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path):
    """Top-level names of every module imported anywhere in a file (function bodies included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def _under(module, entries):
    return [e for e in entries if module == e or module.startswith(e + ".")]


def _importers(name):
    return sorted(_module_name(p) for p in (ROOT / "markercl").rglob("*.py") if name in _imports(p))


def test_only_the_listed_modules_talk_to_opencv():
    users = _importers("cv2")
    assert [m for m in users if not _under(m, OPENCV_ALLOWED)] == [], "cv2 outside the modules allowed to use it"
    # the list is exact: an entry nothing under it needs any more is dropped (here and in docs/development.md)
    assert [e for e in OPENCV_ALLOWED if not any(_under(m, [e]) for m in users)] == []
    layout = (ROOT / "docs" / "development.md").read_text()
    for e in OPENCV_ALLOWED:
        path = e.removeprefix("markercl.").replace(".", "/")
        assert f"`{path}.py`" in layout or f"`{path}/`" in layout, f"docs/development.md does not name {e}"


def test_pure_layers_never_import_opencv_rerun_or_matplotlib():
    files = [p for p in (ROOT / "markercl").rglob("*.py") if _under(_module_name(p), PURE)]
    assert len(files) > 20
    bad = {_module_name(p): sorted(_imports(p) & {"cv2", "rerun", "matplotlib"}) for p in files}
    assert {m: v for m, v in bad.items() if v} == {}


@pytest.mark.parametrize("module", IMPORT_LIGHT)
def test_importing_the_math_layers_loads_no_opencv_rerun_or_matplotlib(module):
    code = (
        "import importlib, sys\n"
        f"importlib.import_module({module!r})\n"
        "bad = sorted(k for k in ('cv2', 'rerun', 'matplotlib') if k in sys.modules)\n"
        "print(','.join(bad)); sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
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


def _check_annotations():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from check_annotations import check
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return check


def test_public_functions_are_annotated_and_documented():
    # every public function and method outside cli/ has annotated parameters, a
    # return annotation and a docstring (scripts/check_annotations.py prints the same list)
    assert len(list((ROOT / "markercl").rglob("*.py"))) > 50
    assert _check_annotations()(ROOT / "markercl") == []


def test_the_annotation_check_finds_what_is_missing(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "cli").mkdir(parents=True)
    (pkg / "cli" / "c.py").write_text("def skipped(x): pass\n")
    src = [
        "def ok(x: int) -> int:",
        '    """Doc."""',
        "    return x",
        "def bad(x, *a, **k: int):",
        "    return x",
        "def _private(x): pass",
        "class _Hidden:",
        "    def f(self, x): pass",
        "class C:",
        "    def __init__(self, y): pass",
        "    @property",
        "    def p(self) -> int:",
        "        return 1",
    ]
    (pkg / "m.py").write_text("\n".join(src) + "\n")
    assert _check_annotations()(pkg) == [
        "pkg/m.py:4 bad miss=['x', 'a'] ret=- doc=-",
        "pkg/m.py:10 C.__init__ miss=['y'] ret=ok doc=ok",
        "pkg/m.py:12 C.p miss=[] ret=ok doc=-",
    ]
