"""The package layering, checked on every module's imports (ast, so function-level and
TYPE_CHECKING imports count too):

    sim  <-  controllers  <-  planners  <-  episode  <-  policies  <-  bench

A package may import itself and the packages its rule lists, never one above it.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {
    "sim": {"sim"},
    "controllers": {"sim", "controllers"},
    "planners": {"sim", "controllers", "planners"},
    "episode": {"sim", "controllers", "planners", "episode"},
    "policies": {"sim", "controllers", "planners", "episode", "policies"},
    "bench": {"sim", "controllers", "planners", "episode", "policies", "bench"},
}
PROJECT = set(ALLOWED)


def imported_packages(path: Path) -> set[tuple[str, int]]:
    """(top-level project package, line) of every import in a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            if top in PROJECT:
                found.add((top, node.lineno))
    return found


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_no_import_reaches_up(package):
    assert modules(package), f"no modules in {package}/"
    bad = [
        f"{path.relative_to(ROOT)}:{line} imports {top}"
        for path in modules(package)
        for top, line in sorted(imported_packages(path))
        if top not in ALLOWED[package]
    ]
    assert not bad, "layering broken:\n" + "\n".join(bad)


def test_the_checker_sees_function_level_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from policies.residual import load_policy\n")
    assert imported_packages(f) == {("policies", 2)}
