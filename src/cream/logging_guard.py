"""What hydra.job_logging and hydra.hydra_logging (logging.config.dictConfig input) may do.

Handlers are an allow-list of Python's local ones (nothing that sends records over the network or on to other
handlers); a file handler writes only below this run's own folder, to a new file or appending to an existing
.log file there (Hydra's own job log on a rerun into a fixed hydra.run.dir); every formatter must format a log
record. cream.settings.targets.check_config checks what a composed config already says; the run folder is
known only when Hydra configures logging, so guard_configure_log checks the files then, before any is opened.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import logging
import logging.handlers
import os
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from cream.errors import CreamError, exit_on_error, one_line
from cream.hydra_private import node_key, node_root, wrap_configure_log

FILE_HANDLERS = (
    logging.FileHandler,
    logging.handlers.RotatingFileHandler,
    logging.handlers.TimedRotatingFileHandler,
    logging.handlers.WatchedFileHandler,
)
HANDLERS = (logging.StreamHandler, logging.NullHandler, *FILE_HANDLERS)
HANDLER_NAMES = ", ".join(f"{c.__module__}.{c.__qualname__}" for c in HANDLERS)
NETWORK = ("SocketHandler", "DatagramHandler", "SysLogHandler", "HTTPHandler", "SMTPHandler")
STD_STREAMS = ("ext://sys.stdout", "ext://sys.stderr")
DICTCONFIG_KEYS = ("class", "formatter", "level", "filters", ".")  # not handler constructor arguments
TREES = ("job_logging", "hydra_logging")
UNRESOLVED = object()  # a value that does not resolve yet (${hydra.runtime.output_dir} before the job)
_APPROVED: set[Path] = set()  # files this process already let a handler open (reconfigured per job)
Folder = Callable[[], Path | None]  # the run folder, looked up only where a file handler needs it


def _plain(node: Any) -> Any:
    """node as plain containers, UNRESOLVED where a value does not resolve yet."""
    if not isinstance(node, DictConfig | ListConfig):
        return node
    keys = list(node.keys()) if isinstance(node, DictConfig) else range(len(node))
    out = {}
    for key in keys:
        try:
            out[key] = _plain(node[key])
        except Exception:
            out[key] = UNRESOLVED
    return out if isinstance(node, DictConfig) else list(out.values())


def _logging_class(name: str) -> Any:
    """The object `logging.x.Y` names (check_config already refused names outside logging)."""
    parts = name.split(".")
    obj: Any = importlib.import_module(parts[0]) if parts[0] == "logging" else None
    for attr in parts[1:]:
        obj = getattr(obj, attr, None)
    return obj


def check_logging(hydra: Any) -> None:
    """Both logging trees of a composed `hydra` node, as far as they resolve: a file that resolves already
    must lie in the run's (or the multirun's) folder, where that resolves too; the rest at configure time."""
    if isinstance(hydra, DictConfig):
        for tree in TREES:
            folder = functools.partial(_folder, node_root(hydra), tree, final=False)
            check_tree(_plain(OmegaConf.select(hydra, tree, default=None)), f"hydra.{tree}", folder)


def check_tree(conf: Any, where: str, folder: Folder | None = None, final: bool = False) -> None:
    """One dictConfig tree: formatters format a record, handlers are allowed and name what exists, and
    (given this run's folder) file handlers write only there; final: as Hydra applies it (files too)."""
    if not isinstance(conf, dict):
        return
    formatters = conf.get("formatters") if isinstance(conf.get("formatters"), dict) else {}
    for name, spec in formatters.items():
        if isinstance(spec, dict):
            check_formatter(spec, f"{where}.formatters.{name}")
    handlers = conf.get("handlers") if isinstance(conf.get("handlers"), dict) else {}
    for name, spec in handlers.items():
        if isinstance(spec, dict):
            check_handler(spec, f"{where}.handlers.{name}", formatters, folder, final)
    loggers = conf.get("loggers") if isinstance(conf.get("loggers"), dict) else {}
    for name, spec in [("root", conf.get("root")), *((f"loggers.{k}", v) for k, v in loggers.items())]:
        names = spec.get("handlers") if isinstance(spec, dict) else None
        for handler in names if isinstance(names, list) else []:
            if handler is not UNRESOLVED and handler not in handlers:
                raise CreamError(
                    f"{where}.{name}.handlers names '{handler}', which is not in {where}.handlers "
                    f"(defined: {', '.join(map(str, handlers)) or 'none'})"
                )


def _sample() -> logging.LogRecord:
    return logging.LogRecord("cream", logging.INFO, __file__, 1, "a %s message", ("sample",), None)


def check_formatter(spec: dict, where: str) -> None:
    """A formatter dictConfig builds must format a LogRecord (no unknown field, no malformed %( ... )."""
    fmt, datefmt, style = spec.get("format"), spec.get("datefmt"), spec.get("style", "%")
    if UNRESOLVED in (fmt, datefmt, style, spec.get("validate")):
        return
    if style not in logging._STYLES:  # type: ignore[attr-defined]
        raise CreamError(f"{where}.style {style!r} is not one of {', '.join(logging._STYLES)}")  # type: ignore[attr-defined]
    for key, value in (("format", fmt), ("datefmt", datefmt)):
        if value is not None and not isinstance(value, str):
            raise CreamError(f"{where}.{key} must be a string, got {value!r}")
    try:
        time.strftime(datefmt or "%Y", time.localtime(0))
    except ValueError as err:
        raise CreamError(f"{where}.datefmt {datefmt!r} is not a strftime format ({err})") from None
    try:
        defaults = spec.get("defaults") if isinstance(spec.get("defaults"), dict) else None
        formatter = logging.Formatter(fmt, datefmt, style, spec.get("validate", True), defaults=defaults)
        formatter.format(_sample())
    except Exception as err:
        why = f"no LogRecord field {err}" if isinstance(err, KeyError) else one_line(err)
        raise CreamError(
            f"{where}.format {fmt!r} cannot format a log record ({why}); use LogRecord fields, "
            "e.g. '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'"
        ) from None


def check_handler(spec: dict, where: str, formatters: dict, folder: Folder | None, final: bool) -> None:
    name = spec.get("class")
    if name is UNRESOLVED:
        return  # check_config refuses a class that does not resolve
    if not isinstance(name, str):
        raise CreamError(f"{where} names no handler class (e.g. class: logging.StreamHandler)")
    cls = _logging_class(name)
    if cls not in HANDLERS:
        why = ": it sends logs over the network" if getattr(cls, "__name__", "") in NETWORK else ""
        raise CreamError(
            f"{where}: class '{name}' is not allowed{why} (a log handler may be: {HANDLER_NAMES})"
        )
    if spec.get("formatter") not in (None, UNRESOLVED) and spec["formatter"] not in formatters:
        raise CreamError(
            f"{where}.formatter '{spec['formatter']}' is not in {where.rsplit('.', 2)[0]}.formatters "
            f"(defined: {', '.join(map(str, formatters)) or 'none'})"
        )
    kwargs = {k: v for k, v in spec.items() if k not in DICTCONFIG_KEYS}
    try:
        inspect.signature(cls).bind(**kwargs)
    except TypeError as err:
        valid = ", ".join(inspect.signature(cls).parameters)
        raise CreamError(f"{where}: {err} for {name} (its keys: {valid})") from None
    if cls in FILE_HANDLERS:
        root = folder() if folder is not None and UNRESOLVED not in kwargs.values() else None
        if root is not None:
            check_log_file(kwargs, where, root, final)
    elif cls is logging.StreamHandler and kwargs.get("stream") not in (None, UNRESOLVED, *STD_STREAMS):
        stream = kwargs["stream"]
        raise CreamError(f"{where}.stream {stream!r} is not allowed (use {' or '.join(STD_STREAMS)})")


def check_log_file(kwargs: dict, where: str, folder: Path, final: bool = True) -> None:
    """A file handler's file: below `folder` (symlinks followed), new or an existing .log file appended to
    (final: as the handler is about to open it; before, the run folder need not exist yet)."""
    filename, mode = kwargs.get("filename"), kwargs.get("mode", "a")
    if not isinstance(filename, str) or not filename:
        raise CreamError(f"{where}.filename must be a file path, got {filename!r}")
    if mode not in ("a", "w"):
        raise CreamError(f"{where}.mode {mode!r} is not allowed (a: append, w: write a new file)")
    try:
        path, root = Path(filename).resolve(), folder.resolve()
    except (OSError, RuntimeError, ValueError) as err:
        raise CreamError(f"{where}.filename {filename} cannot be resolved ({err})") from None
    if path == root or not path.is_relative_to(root):
        raise CreamError(
            f"{where}.filename {filename} is outside this run's folder {root}: a config's log files are "
            "written only below it, e.g. ${hydra.runtime.output_dir}/<name>.log"
        )
    if not final:
        return
    if not path.parent.is_dir():
        raise CreamError(f"{where}.filename {filename}: its folder {path.parent} does not exist")
    if path in _APPROVED or not os.path.lexists(path):
        _APPROVED.add(path)
        return
    info = os.lstat(path)
    if not (stat.S_ISREG(info.st_mode) and info.st_nlink == 1 and path.suffix == ".log" and mode == "a"):
        raise CreamError(
            f"{where}.filename {filename} already exists: a log handler may only append (mode a) to an "
            "existing .log file of the run, never write into another file; name a new file"
        )
    _APPROVED.add(path)


def _folder(root: Any, tree: str, final: bool) -> Path | None:
    """Where a tree's files may go: this job's folder (job_logging as Hydra applies it), else the run's or
    the multirun's (whose job folders lie below it). None if it does not resolve before the job."""
    multirun = str(OmegaConf.select(root, "hydra.mode", default="")).endswith("MULTIRUN")
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    key = "hydra.runtime.output_dir" if final and tree == "job_logging" else key
    try:
        return Path(str(OmegaConf.select(root, key, throw_on_missing=True)))
    except Exception as err:
        if not final:
            return None
        why = one_line(err)
        raise CreamError(f"{key} cannot be resolved ({why}): cream cannot check the log files") from None


def _check_configure(log_config: Any) -> None:
    if not isinstance(log_config, DictConfig):
        return  # None: Hydra's default (stdout)
    where = f"hydra.{node_key(log_config)}"
    try:
        conf = OmegaConf.to_container(log_config, resolve=True)
    except Exception as err:
        raise CreamError(f"{where} cannot be resolved ({one_line(err)})") from None
    folder = functools.partial(_folder, node_root(log_config), node_key(log_config), final=True)
    check_tree(conf, where, folder, final=True)


def guard_configure_log() -> None:
    """Check each logging config as Hydra applies it (hydra.core.utils.configure_log, wherever Hydra's modules
    imported it: cream.hydra_private.wrap_configure_log): the run's folder is known then, and no handler has
    opened its file yet."""
    wrap_configure_log(_checked)


def _checked(original: Callable[..., None]) -> Callable[..., None]:
    @functools.wraps(original)
    def configure_checked(log_config: Any, *args: Any, **kwargs: Any) -> None:
        exit_on_error(_check_configure)(log_config)
        original(log_config, *args, **kwargs)

    return configure_checked
