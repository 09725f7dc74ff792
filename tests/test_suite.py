"""The suite's own layout: shared code in tests/helpers/ and tests/conftest.py, never in a test module."""

from __future__ import annotations

import ast

from helpers.config import ROOT

TESTS = ROOT / "tests"


def imported_modules(path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_no_test_module_imports_another_or_conftest():
    local = {p.stem for p in TESTS.glob("test_*.py")} | {"conftest"}
    offenders = {
        str(p.relative_to(TESTS)): sorted(imported_modules(p) & local)
        for p in sorted(TESTS.rglob("*.py"))
        if imported_modules(p) & local
    }
    assert not offenders, f"import shared code from tests/helpers/ instead: {offenders}"
