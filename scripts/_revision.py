"""Another git revision's ``markercl`` beside the checkout's, in one process (``compare_detect.py``,
``compare_speed.py``, ``compare_solve.py``).

:func:`load_revision` imports every module of the revision from a ``git archive`` of its
``markercl`` package; :func:`use` makes a revision's modules (or the checkout's,
:func:`markercl_modules`) the ``markercl`` of ``sys.modules``. Call it before each call of that
revision's functions: they import others at call time (``from markercl.solver import ...`` inside a
function), which resolves in ``sys.modules``; without it the old code would run the checkout's.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_revision(rev: str) -> dict:
    """Every module of revision ``rev``'s ``markercl`` package (imported from a ``git archive`` of it),
    by name, with the checkout's put back in ``sys.modules`` after.

    All of them, not just ``markercl.pipeline`` and ``markercl.detect``: their functions import
    others at call time (``from markercl.solver import ...`` inside a function), which resolves in
    ``sys.modules``; :func:`use` puts a revision's set there before each timed call.
    """
    import importlib
    import pkgutil
    import subprocess
    import tempfile

    import markercl

    mine_names = [m.name for m in pkgutil.walk_packages(markercl.__path__, "markercl.") if "__main__" not in m.name]
    for n in mine_names:
        try:
            importlib.import_module(n)
        except Exception:  # an optional part that does not import here (e.g. a missing extra)
            pass
    tmp = tempfile.mkdtemp(prefix="markercl_rev_")
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "markercl"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
    mine = markercl_modules()
    for k in mine:
        del sys.modules[k]
    sys.path.insert(0, tmp)
    try:
        import markercl as old_pkg

        for m in pkgutil.walk_packages(old_pkg.__path__, "markercl."):
            if "__main__" in m.name:  # a command line entry point runs on import
                continue
            try:
                importlib.import_module(m.name)
            except Exception:
                pass
        old = markercl_modules()
    finally:
        for k in markercl_modules():
            del sys.modules[k]
        sys.path.remove(tmp)
        sys.modules.update(mine)
    return old


def markercl_modules() -> dict:
    return {k: v for k, v in sys.modules.items() if k == "markercl" or k.startswith("markercl.")}


def use(mods: dict) -> None:
    """Make ``mods`` (a revision's, or the checkout's) the ``markercl`` modules of ``sys.modules``."""
    sys.modules.update(mods)
