"""List the public functions and methods of markercl that lack type annotations or a docstring.

Public: a module-level function, or a method of a module-level class, whose name (and whose
class's name) has no leading underscore; ``__init__`` counts for its parameters' annotations
only. Each needs an annotation on every parameter (``self`` and ``cls`` aside), a return
annotation and a docstring. ``markercl/cli/`` (click commands, documented by their help) is not
checked. The check reads the source (``ast``), it imports nothing.

Usage: ``python scripts/check_annotations.py`` from the repository root; prints one line per
missing item and exits 1 when there is any (``tests/test_packaging.py`` runs :func:`check`).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXCLUDED = ("cli",)


def _public_functions(tree: ast.Module) -> list[tuple[ast.FunctionDef | ast.AsyncFunctionDef, str | None]]:
    out: list[tuple[ast.FunctionDef | ast.AsyncFunctionDef, str | None]] = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out.append((node, None))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            out.extend((m, node.name) for m in node.body if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)))
    return [(f, c) for f, c in out if not f.name.startswith("_") or f.name == "__init__"]


def check(package: Path = ROOT / "markercl", excluded: tuple[str, ...] = EXCLUDED) -> list[str]:
    """The missing annotations and docstrings under ``package``, one line each.

    Args:
        package: the package folder to scan (every ``*.py`` under it).
        excluded: names of sub-packages (folders directly under ``package``) not to scan.

    Returns:
        ``"path:line Class.name miss=[params] ret=ok|- doc=ok|-"`` per incomplete function
        (``-`` marks a missing return annotation or docstring); empty when all are complete.
    """
    problems = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package)
        if rel.parts[0] in excluded:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for f, cls in _public_functions(tree):
            a = f.args
            params = [p for p in a.posonlyargs + a.args + a.kwonlyargs if p.arg not in ("self", "cls")]
            params += [p for p in (a.vararg, a.kwarg) if p is not None]
            missing = [p.arg for p in params if p.annotation is None]
            no_return = f.returns is None and f.name != "__init__"
            no_doc = ast.get_docstring(f) is None and f.name != "__init__"
            if missing or no_return or no_doc:
                where = path.relative_to(package.parent).as_posix()
                name = f"{cls}.{f.name}" if cls else f.name
                problems.append(
                    f"{where}:{f.lineno} {name} miss={missing} ret={'-' if no_return else 'ok'} "
                    f"doc={'-' if no_doc else 'ok'}"
                )
    return problems


def main() -> int:
    """Print the list; 1 when it is not empty."""
    problems = check()
    for line in problems:
        print(line)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
