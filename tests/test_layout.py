"""The package's layout shows its architecture: no subpackage imports the top-level config layer, no task
imports another task, no two modules share a name, every package says what it holds."""

from __future__ import annotations

import ast
import importlib
import inspect
from collections import Counter
from pathlib import Path

from cream.__main__ import COMMANDS
from helpers.config import ROOT

SRC = ROOT / "src/cream"
TOP_LAYER = {"cream.cli", "cream.lineage"}  # they import the subpackages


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
     "cream.regime_table", "cream.metrics", "cream.losses", "cream.evaluation", "cream.locks",
     "cream.hydra_private", "cream.registry"},  # Hydra's and OmegaConf's private API; the registry type
    # the settings layer (schemas, every check of a key, frozen settings); what Hydra runs
    {"cream.settings", "cream.hydra_guard", "cream.logging_guard"},
    {"cream.data", "cream.models"},  # datasets; networks
    {"cream.export", "cream.pose"},  # ONNX, folding, profiles, Jetson bundles; trajectories and SLAM
    {"cream.video"},  # self-supervision from video: warping, photometric loss, pose network, given poses
    {"cream.runtime"},  # reads, writes, runs and times trained networks
    {"cream.transfer"},  # the teacher cache, transplanting
    # the LightningModule; figures; reports; prune.py's search
    {"cream.regimes", "cream.figures", "cream.reporting", "cream.netadapt"},
    # run records, resume claims; the resolvers (eval.py's run folder reads a checkpoint's head)
    {"cream.callbacks", "cream.lineage", "cream.runs", "cream.resolvers"},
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


# ----- Hydra's private API: cream.hydra_private alone (tests/test_hydra_private.py pins its releases) -------
PRIVATE_OWNER = SRC / "hydra_private.py"
# a test that emulates a part of Hydra no public API exposes: the file and the private names it may import
SWEEPER = "hydra._internal.core_plugins.basic_sweeper"
EMULATES_HYDRA = {"tests/test_readme_commands.py": [SWEEPER, f"{SWEEPER}.BasicSweeper"]}  # a multirun's jobs


def private_imports(path: Path) -> list[str]:
    """Modules of hydra, hydra_plugins or omegaconf with a `_`-prefixed part that a file imports (also by
    importlib.import_module("...") with a literal name)."""
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            names.append(node.module or "")
            names += [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
            "import_module",
            "__import__",
        ):
            names += [
                a.value for a in node.args[:1] if isinstance(a, ast.Constant) and isinstance(a.value, str)
            ]
    roots = ("hydra", "hydra_plugins", "omegaconf")
    return sorted(
        {n for n in names if n.split(".")[0] in roots and any(p.startswith("_") for p in n.split(".")[1:])}
    )


def test_only_hydra_private_imports_hydras_private_modules():
    files = [*SRC.rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py"), *ROOT.glob("*.py")]
    offenders = {}
    for path in [*files, *(ROOT / "tests").rglob("*.py")]:
        bad = private_imports(path)
        if path != PRIVATE_OWNER and bad != EMULATES_HYDRA.get(path.relative_to(ROOT).as_posix(), []):
            offenders[str(path.relative_to(ROOT))] = bad
    assert not offenders, (
        f"Hydra's private API goes through cream.hydra_private (its checked releases): {offenders}"
    )
    assert private_imports(PRIVATE_OWNER), (
        "cream.hydra_private imports no private module: is it still needed?"
    )


# ----- public faces: what a package lets others import, and constructors that take keywords ----------------
PACKAGES = sorted(module_name(p) for p in SRC.glob("*/__init__.py"))
OUTSIDE = sorted([*SRC.rglob("*.py"), *(ROOT / "benchmarks").glob("*.py"), *ROOT.glob("*.py")])  # not tests/


def imported_names(path: Path) -> list[tuple[str, str]]:
    """(module, name) for each `from cream.x import name`, and (module, "") for each `import cream.x`."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("cream"):
            found += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            found += [(a.name, "") for a in node.names if a.name.startswith("cream")]
    return found


def face(package: str) -> set[str]:
    return set(importlib.import_module(package).__all__)


def test_every_package_lists_its_public_face_and_each_entry_exists():
    for package in PACKAGES:
        module = importlib.import_module(package)
        assert isinstance(getattr(module, "__all__", None), list), f"{package}/__init__.py has no __all__"
        folder = SRC / package.removeprefix("cream.")
        missing = [n for n in module.__all__ if not hasattr(module, n) and not (folder / f"{n}.py").is_file()]
        assert not missing, f"{package}.__all__ names what it does not hold: {missing}"


def test_other_packages_import_only_a_package_s_public_face_and_no_private_name():
    """From another package, a benchmark or a root script: `from cream.pkg import name` needs name in
    cream.pkg.__all__, `from cream.pkg.module import ...` needs module there, and no name (or module) starts
    with `_` (tests may reach inside: they test the internals)."""
    outside_face, private = [], []
    for path in OUTSIDE:
        where = unit(module_name(path)) if path.is_relative_to(SRC) else str(path.relative_to(ROOT))
        for module, name in imported_names(path):
            if any(part.startswith("_") and part != "__main__" for part in [*module.split("."), name]):
                if unit(module) != where:
                    private.append(f"{path.relative_to(ROOT)}: {module} {name}")
            package = unit(module)
            if package == where or package not in PACKAGES:
                continue
            entry = name if module == package else module.split(".")[2]
            if entry and entry not in face(package):
                outside_face.append(f"{path.relative_to(ROOT)}: {module} {name}")
    assert not private, f"make these public under a good name (or use the public function): {private}"
    assert not outside_face, f"add these to the package's __all__, or import its public face: {outside_face}"


MAX_POSITIONAL = 3  # a constructor with more parameters takes the rest by keyword (`*,`, kw_only, KW_ONLY)
# LatencyTable: latency_table.py runs on the Jetson's own python3 (JetPack 5: 3.8, older than kw_only)
POSITIONAL_ALLOWED = {"cream.netadapt.latency_table.LatencyTable"}


def cream_classes() -> dict[str, type]:
    """Every class cream defines that has its own __init__ (a dataclass's generated one too), by full name."""
    found = {}
    for name in sorted(MODULES):
        module = importlib.import_module(name)
        for value in vars(module).values():
            if inspect.isclass(value) and value.__module__ == name and "__init__" in vars(value):
                found[f"{name}.{value.__qualname__}"] = value
    return found


def test_no_constructor_takes_more_than_three_positional_parameters():
    many = {}
    for name, cls in cream_classes().items():
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]  # without self
        positional = [p.name for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        if len(positional) > MAX_POSITIONAL and name not in POSITIONAL_ALLOWED:
            many[name] = len(positional)
    assert not many, f"make the parameters after the first {MAX_POSITIONAL} keyword-only: {many}"
    from cream.runtime.predictor import DepthPredictor

    kinds = {p.kind for p in inspect.signature(DepthPredictor).parameters.values()}
    assert kinds == {inspect.Parameter.KEYWORD_ONLY}, "DepthPredictor(net=..., min_depth=..., ...)"


# ----- configs end at the task boundary --------------------------------------------------------------------
# Only the tasks, the settings layer, cream.cli and the Hydra glue read composed configs; every other module
# gets frozen settings (cream.settings) in its constructors and functions, so none imports omegaconf.
# (With them: the module that holds Hydra's private API, and the resolvers' registration.)
CONFIG_READERS = (
    "cream.tasks",
    "cream.settings",
    "cream.cli",
    "cream.hydra_guard",
    "cream.logging_guard",
    "cream.hydra_private",
    "cream.resolvers",
)


def imports_omegaconf(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and (node.module or "").split(".")[0] == "omegaconf"
        ):
            return True
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "omegaconf" for a in node.names):
            return True
    return False


def test_only_the_tasks_and_the_settings_layer_import_omegaconf():
    readers = {
        str(path.relative_to(ROOT))
        for name, path in MODULES.items()
        if not any(name == r or name.startswith(r + ".") for r in CONFIG_READERS) and imports_omegaconf(path)
    }
    assert not readers, f"hand these frozen settings, not a config: {sorted(readers)}"
