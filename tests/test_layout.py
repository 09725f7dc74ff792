"""The package's layout shows its architecture: no subpackage imports the top-level config layer, no task
imports another task, no two modules share a name, every package says what it holds."""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

from cream.__main__ import COMMANDS
from helpers.config import ROOT

SRC = ROOT / "src/cream"
TOP_LAYER = {"cream.config", "cream.cli", "cream.validate", "cream.lineage"}  # they import the subpackages


def cream_imports(path: Path) -> set[str]:
    """Modules of cream a file imports (at any depth, also inside functions)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("cream"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names if a.name.startswith("cream")}
    return names


def modules(package: str) -> list[Path]:
    return sorted((SRC / package).rglob("*.py"))


def test_no_subpackage_imports_the_config_layer():
    offenders = {}
    for package in (
        "data",
        "export",
        "models",
        "pose",
        "regimes",
        "transfer",
        "figures",
        "reporting",
        "runtime",
    ):
        for path in modules(package):
            bad = sorted(i for i in cream_imports(path) if i in TOP_LAYER)
            if bad:
                offenders[str(path.relative_to(SRC))] = bad
    assert not offenders, offenders


def test_no_task_imports_another_task():
    tasks = {module for module, _, _ in COMMANDS.values()}  # a command's task (tasks/resume.py is a helper)
    offenders = {}
    for task in sorted(tasks):
        path = SRC / (task.removeprefix("cream.").replace(".", "/") + ".py")
        others = sorted(i for i in cream_imports(path) if i in tasks and i != task)
        if others:
            offenders[path.name] = others
    assert not offenders, f"move what tasks share out of cream/tasks/: {offenders}"


def test_no_two_modules_share_a_name_and_every_package_says_what_it_holds():
    names = Counter(p.stem for p in SRC.rglob("*.py") if p.stem not in ("__init__", "__main__"))
    assert [n for n, c in names.items() if c > 1] == []
    for init in SRC.rglob("__init__.py"):
        assert ast.get_docstring(ast.parse(init.read_text())), f"{init.relative_to(SRC)} has no docstring"
