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
    tasks = {module for module, _, _ in COMMANDS.values()}  # a command's task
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


# ----- the floors: each imports only its own floor and those below it -------------------------------------
FLOORS = (
    # ground: pure data and device facts
    {"cream", "cream.errors", "cream.typed", "cream.io", "cream.device", "cream.colour", "cream.protocol",
     "cream.regime_table", "cream.metrics", "cream.losses", "cream.evaluation", "cream.locks"},
    {"cream.data", "cream.models"},  # datasets; networks
    {"cream.export", "cream.pose"},  # ONNX, folding, profiles, Jetson bundles; trajectories and SLAM
    {"cream.video"},  # self-supervision from video: warping, photometric loss, pose network, given poses
    {"cream.runtime"},  # reads, writes, runs and times trained networks
    {"cream.transfer"},  # the teacher cache, transplanting
    # the LightningModule; figures; reports; prune.py's search
    {"cream.regimes", "cream.figures", "cream.reporting", "cream.netadapt"},
    {"cream.callbacks", "cream.lineage", "cream.validate", "cream.runs"},  # run records, resume claims
    # composed configs; what Hydra runs; bench.py and eval.py settings
    {"cream.config", "cream.hydra_guard", "cream.logging_guard", "cream.task_settings"},
    {"cream.cli"},
    {"cream.tasks"},  # glue: one module per command
    {"cream.__main__"},
)  # fmt: skip


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit(module: str) -> str:
    """The floor unit of a module: a subpackage (cream.data) or a top-level module (cream.io)."""
    return ".".join(module.split(".")[:2])


def floor(module: str) -> int:
    return next(i for i, units in enumerate(FLOORS) if unit(module) in units)


def imports_by_place(path: Path) -> tuple[set[str], set[str]]:
    """(modules of cream imported at module level, those imported inside a function)."""
    top, inner = set(), set()

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            names: list[str] = []
            if (
                isinstance(child, ast.ImportFrom)
                and child.level == 0
                and (child.module or "").startswith("cream")
            ):
                names = [f"{child.module}.{a.name}" for a in child.names] + [child.module]
            elif isinstance(child, ast.Import):
                names = [a.name for a in child.names if a.name.startswith("cream")]
            (inner if nested else top).update(n for n in names if n in MODULES)
            visit(child, nested)

    visit(ast.parse(path.read_text(), str(path)), False)
    name = module_name(path)
    return top - {name}, inner - {name}


MODULES = {module_name(p): p for p in SRC.rglob("*.py")}


def top_level_graph() -> dict[str, set[str]]:
    """Module -> the modules its import runs (a submodule's import runs its packages' __init__ too)."""
    graph = {}
    for name, path in MODULES.items():
        targets = imports_by_place(path)[0]
        for t in list(targets):
            parts = t.split(".")
            targets |= {".".join(parts[:k]) for k in range(2, len(parts)) if ".".join(parts[:k]) in MODULES}
        graph[name] = {t for t in targets if not name.startswith(t + ".") and t != name}
    return graph


def reaches(graph: dict[str, set[str]], start: str, goal: str) -> bool:
    seen, todo = set(), [start]
    while todo:
        node = todo.pop()
        if node == goal:
            return True
        if node not in seen:
            seen.add(node)
            todo.extend(graph.get(node, ()))
    return False


def test_every_module_has_a_floor_and_imports_none_above_its_own():
    unplaced = sorted(m for m in MODULES if not any(unit(m) in units for units in FLOORS))
    assert not unplaced, f"give these a floor in FLOORS: {unplaced}"
    upward = {}
    for name, path in MODULES.items():
        top, inner = imports_by_place(path)
        bad = sorted(t for t in top | inner if floor(t) > floor(name))
        if bad:
            upward[name] = bad
    assert not upward, f"imports from a lower floor to a higher one: {upward}"


def test_no_import_circle_and_no_import_inside_a_function_to_dodge_one():
    graph = top_level_graph()
    circles = sorted(m for m in graph if any(reaches(graph, t, m) for t in graph[m]))
    assert not circles, f"modules on an import circle: {circles}"
    dodges = {}
    for name, path in MODULES.items():
        bad = sorted(t for t in imports_by_place(path)[1] if reaches(graph, t, name))
        if bad:
            dodges[name] = bad
    assert not dodges, f"imports inside functions that would close a circle at module level: {dodges}"


# Where files are deserialised: cream.io's safe_load, called from runtime/ alone (cream's own formats, and a
# pretrained source's weights: cream.runtime.checkpoint.build_from_files).


def calls(path: Path, names: set[str]) -> set[str]:
    """The names among `names` that a file calls (`f(...)` or `mod.f(...)`)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Call):
            fn = node.func
            name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", None)
            owner = getattr(fn.value, "id", None) if isinstance(fn, ast.Attribute) else None
            if name in names and owner != "yaml":
                found.add(name)
    return found


def test_only_io_and_the_runtime_deserialise_files():
    readers = {name for name, path in MODULES.items() if calls(path, {"safe_load"})}
    torch_load = {
        name
        for name, path in MODULES.items()
        if "torch.load(" in path.read_text().replace("cream.io.torch.load", "")
    }
    assert torch_load <= {"cream.io", "cream.runtime.checkpoint"}, torch_load
    outside = sorted(r for r in readers if r != "cream.io" and unit(r) != "cream.runtime")
    assert not outside, f"read files through cream.runtime: {outside}"


TASK_LINES = 250  # a task is glue: what it composes lives in the floors below


def test_tasks_are_glue():
    long = {
        p.name: n for p in (SRC / "tasks").glob("*.py") if (n := len(p.read_text().splitlines())) > TASK_LINES
    }
    assert not long, f"tasks over {TASK_LINES} lines: {long}"
