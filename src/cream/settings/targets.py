"""What a config may build: the `_target_` allow-list, and building the callbacks and loggers it names.

A config names objects to build with `_target_` (Hydra's instantiate, here and in Hydra itself) and logging
factories (`()`, `class`). Every such name is resolved to the object it means, without calling anything, and
must be a class cream expects at that place; a YAML file or an override must never be able to run code
(`_target_: os.system`, `cream.io.torch.load`, `cream.export.jetson.shutil.copyfile`, ...). What Hydra runs
besides (the environment, the launcher's shell lines, logging handlers and their files): cream.hydra_guard
and cream.logging_guard, called from check_config.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from cream.errors import CreamError
from cream.hydra_guard import check_hydra_environment, check_launcher
from cream.logging_guard import STD_STREAMS, check_logging
from cream.settings.nodes import to_dict

BUILT_GROUPS = ("callbacks", "logger")  # cream builds every entry of these (instantiate_group)
IMPORT_ROOTS = ("cream", "lightning", "hydra", "hydra_plugins", "logging")  # packages a name may import
LOGGING_TREES = (("hydra", "job_logging"), ("hydra", "hydra_logging"))  # logging.config.dictConfig input
MAX_DEPTH = 48  # deeper than any real config: an interpolation that points at its own parent
BUILD_RULE = "cream builds only Lightning Callback/Logger subclasses and classes defined in cream"


def _defined_in(cls: type, *packages: str) -> bool:
    module = getattr(cls, "__module__", None) or ""
    return any(module == p or module.startswith(p + ".") for p in packages)


def _subclass(cls: type, module: str, name: str) -> bool:
    """issubclass(cls, module.name), without importing module: a subclass needs its base already imported."""
    base = getattr(sys.modules.get(module), name, None)
    return inspect.isclass(base) and issubclass(cls, base)


def _buildable(cls: type) -> bool:
    lightning = _subclass(cls, "lightning.pytorch.callbacks", "Callback") or _subclass(
        cls, "lightning.pytorch.loggers", "Logger"
    )
    return lightning or _defined_in(cls, "cream")


def _logging_class(cls: type) -> bool:
    import logging

    bases = (logging.Handler, logging.Formatter, logging.Filter)
    return _defined_in(cls, "logging") and issubclass(cls, bases)


# kind -> (what is allowed, in words; the test a resolved class must pass)
TARGET_RULES: dict[str, tuple[str, Any]] = {
    "build": (BUILD_RULE, _buildable),
    "hydra_callback": (
        "hydra.callbacks may only name Hydra callbacks defined in cream, e.g. cream.cli.CheckWritable",
        lambda c: _defined_in(c, "cream") and _subclass(c, "hydra.experimental.callback", "Callback"),
    ),
    "launcher": (
        "hydra.launcher must be one of Hydra's launchers (hydra._internal.core_plugins.*, hydra_plugins.*)",
        lambda c: (
            _defined_in(c, "hydra._internal.core_plugins", "hydra_plugins")
            and _subclass(c, "hydra.plugins.launcher", "Launcher")
        ),
    ),
    "sweeper": (
        "hydra.sweeper must be one of Hydra's sweepers (hydra._internal.core_plugins.*, hydra_plugins.*)",
        lambda c: (
            _defined_in(c, "hydra._internal.core_plugins", "hydra_plugins")
            and _subclass(c, "hydra.plugins.sweeper", "Sweeper")
        ),
    ),
    "logging": ("logging handlers and formatters must be classes of Python's logging module", _logging_class),
}


def locate(name: str) -> Any:
    """The object a dotted name like `pkg.module.Class` means, found without calling anything.

    Modules are imported only below IMPORT_ROOTS; any other module must already be loaded (so a name never
    makes cream import a module of its choosing); the rest of the name is read with getattr. LookupError if it
    does not resolve.
    """
    parts = name.split(".")
    if not all(p.isidentifier() and not p.startswith("__") for p in parts):
        raise LookupError("not a dotted name of identifiers")
    missing = None
    for i in range(len(parts), 0, -1):
        module_name = ".".join(parts[:i])
        obj = sys.modules.get(module_name)
        if obj is None and parts[0] in IMPORT_ROOTS:
            try:
                obj = importlib.import_module(module_name)
            except ModuleNotFoundError as err:
                if err.name is None or not module_name.startswith(err.name):
                    raise LookupError(str(err)) from None  # the module exists but lacks a dependency
                missing = f"no module named '{module_name}'"
            except Exception as err:  # the module itself failed to import
                raise LookupError(f"importing {module_name}: {type(err).__name__}: {err}") from None
        if obj is not None:
            break
    else:
        raise LookupError(missing or f"module '{parts[0]}' is not loaded")
    for j, attr in enumerate(parts[i:], start=i):
        try:
            obj = getattr(obj, attr)
        except AttributeError:
            raise LookupError(f"{'.'.join(parts[:j])} has no attribute '{attr}'") from None
    return obj


def _what(obj: Any) -> str:
    if inspect.isclass(obj):
        return f"the class {obj.__module__}.{obj.__qualname__}"
    if inspect.ismodule(obj):
        return f"the module {obj.__name__}"
    if callable(obj):
        name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", type(obj).__name__)
        module = getattr(obj, "__module__", None)
        return f"the function {module}.{name}" if module else f"the callable {name}"
    return f"a {type(obj).__name__}"


def check_target(target: Any, where: str, kind: str = "build", key: str = "_target_") -> type:
    """The class `target` names, if cream builds it at `where` (TARGET_RULES[kind]); else a CreamError."""
    rule, allowed = TARGET_RULES[kind]
    if not isinstance(target, str):
        got = type(target).__name__
        raise CreamError(f"{where}: {key} must be a dotted class name, got a {got} ({rule})")
    root = target.split(".")[0]
    if root not in IMPORT_ROOTS and root not in sys.modules:
        raise CreamError(f"{where}: {key} '{target}' is not allowed ({rule})")
    try:
        obj = locate(target)
    except LookupError as err:
        raise CreamError(f"{where}: {key} '{target}' cannot be resolved ({err})") from None
    if not inspect.isclass(obj) or not allowed(obj):
        raise CreamError(f"{where}: {key} '{target}' is not allowed: it is {_what(obj)} ({rule})")
    return obj


def _target_kind(path: tuple) -> str | None:
    """Which TARGET_RULES apply to a `_target_` in the dict at `path`; None where nothing is built."""
    if len(path) == 3 and path[:2] == ("hydra", "callbacks"):
        return "hydra_callback"
    if path in (("hydra", "launcher"), ("hydra", "sweeper")):
        return path[1]
    if len(path) >= 2 and path[0] in BUILT_GROUPS:
        return "build"
    return None


def _dotted(path: tuple) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if i else str(k)) for i, k in enumerate(path))


def _children(node: Any):
    """(key, resolved value, None) per child, or (key, raw value, error) where it does not resolve (yet)."""
    keys = list(node.keys()) if isinstance(node, DictConfig) else range(len(node))
    for key in keys:
        try:
            yield key, node[key], None
        except Exception as err:
            try:
                raw = node._get_node(key)._value()
            except Exception:
                raw = "?"
            yield key, raw, err


def _refuse_unresolved(path: tuple, raw: Any, err: Exception) -> None:
    first = (str(err).strip().splitlines() or [type(err).__name__])[0]
    raise CreamError(f"{_dotted(path)}: '{raw}' cannot be resolved ({first}), so cream cannot check it")


def check_config(cfg: Any, path: tuple = ()) -> None:
    """Refuse everything a composed config would have Hydra or cream build that cream does not expect.

    With the `hydra` node (as cream.cli checks each config Hydra composes, before Hydra builds anything): a
    `_target_` may sit only in an entry of BUILT_GROUPS (Lightning Callback/Logger subclasses and classes
    defined in cream, nested kwargs included), hydra.callbacks (Hydra callbacks defined in cream) and
    hydra.launcher / hydra.sweeper (Hydra's own); logging configs may not name factories (`()`), attribute
    setters (`.`), classes outside `logging` or ext:// objects other than sys.stdout / sys.stderr;
    `_partial_` and `_args_` are refused everywhere. Interpolations are followed (so `${oc.create:...}` is
    checked too); one that cannot be resolved yet is refused where it could name something to build. Then
    hydra.job.env_set values, the launcher's shell keys (cream.hydra_guard) and the logging handlers and
    formatters (cream.logging_guard).
    """
    if len(path) > MAX_DEPTH:
        raise CreamError(f"{_dotted(path)}: config nested deeper than {MAX_DEPTH} levels (a cycle?)")
    if not path and isinstance(cfg, DictConfig) and "hydra" in cfg:
        check_hydra_environment(cfg.hydra)
    logging_tree = path[:2] in LOGGING_TREES
    built = path[:2] in (("hydra", "callbacks"), ("hydra", "launcher"), ("hydra", "sweeper"))
    built = built or (bool(path) and path[0] in BUILT_GROUPS)
    for key, value, err in _children(cfg):
        here = (*path, key)
        if err is not None:
            raw = str(value)
            if key in ("_target_", "()", "class") or ((built or logging_tree) and _may_build(raw)):
                _refuse_unresolved(here, raw, err)
            continue
        where = _dotted(path) or "config"
        if key in ("_partial_", "_args_"):
            raise CreamError(f"{where}: {key} is not allowed (cream passes keyword arguments only)")
        if key == "_target_" and isinstance(cfg, DictConfig):
            kind = _target_kind(path)
            if kind is None:
                raise CreamError(
                    f"{where}: _target_ '{value}' is not allowed here: cream builds objects only from "
                    f"{', '.join(f'{g}.*' for g in BUILT_GROUPS)} entries (and Hydra's own hydra.callbacks, "
                    "hydra.launcher, hydra.sweeper)"
                )
            check_target(value, where, kind)
        if logging_tree:
            if key in ("()", "."):
                raise CreamError(f"{where}: logging config key '{key}' is not allowed (it calls code)")
            if key == "class":
                check_target(value, where, "logging", key="class")
            if isinstance(value, str) and value.startswith("ext://") and value not in STD_STREAMS:
                raise CreamError(
                    f"{_dotted(here)}: '{value}' is not allowed (logging may name only "
                    f"{' and '.join(STD_STREAMS)})"
                )
        if isinstance(value, DictConfig | ListConfig):
            check_config(value, here)
    if not path and isinstance(cfg, DictConfig) and "hydra" in cfg:  # what Hydra runs before cream's task
        check_launcher(cfg)
        check_logging(cfg.hydra)


def _may_build(raw: str) -> bool:
    """An unresolved value that could turn into something to build once resolved."""
    return "oc.create" in raw or "oc.decode" in raw or "ext://" in raw or "_target_" in raw


def check_entry(entry: Any, where: str) -> None:
    """check_config for one entry (`where` = `group.name`) of a BUILT_GROUPS group, as instantiate sees it."""
    node = OmegaConf.create(to_dict(entry))  # the root instantiate() resolves it from
    check_config(node, tuple(where.split(".", 1)))


def instantiate_group(cfg: DictConfig, group: str) -> list:
    """Build every entry of a group like `callbacks` or `logger`, each checked by check_entry first."""
    return instantiate_entries(to_dict(cfg.get(group)) or {}, group)


def instantiate_entries(node: dict[str, Any], group: str) -> list:
    """Build every entry (plain dicts) of the group `group`, each checked by check_entry first."""
    from hydra.utils import instantiate

    built = []
    for name, entry in node.items():
        if isinstance(entry, dict) and "_target_" in entry:
            check_entry(entry, f"{group}.{name}")
            built.append(instantiate(entry))
    return built
