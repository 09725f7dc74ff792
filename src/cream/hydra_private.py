"""Every use cream makes of Hydra's and OmegaConf's private API, in this one module.

cream uses Hydra by its public API (hydra.main, hydra.compose, the Callback hooks, the override parser,
HydraConfig, the ConfigStore) wherever that serves. What is left below has no public form in the releases
named by CHECKED_HYDRA and CHECKED_OMEGACONF, and each use says why. tests/test_hydra_private.py fails on any
other installed release (re-check each use here, then add the release); pyproject.toml pins the range; and
tests/test_layout.py refuses an import of `hydra._internal` (or of any `_`-prefixed module of hydra or
omegaconf) anywhere but here.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from typing import Any

from omegaconf import DictConfig

# The releases each use below was checked against (tests/test_hydra_private.py runs them on the installed one)
CHECKED_HYDRA = ("1.3.8",)
CHECKED_OMEGACONF = ("2.3.1",)

# Where Hydra defines its own launcher and sweeper (hydra/launcher=basic, hydra/sweeper=basic): a module
# prefix the `_target_` allow-list names (cream.settings.targets' TARGET_RULES, as text), never imported
CORE_PLUGINS = "hydra._internal.core_plugins"

Wrapper = Callable[[Callable[..., Any]], Callable[..., Any]]
_ORIGINALS: dict[str, Any] = {}  # what wrap_* replaced, for restore()
_MARK = "cream_wrapped"


def args_parser() -> argparse.ArgumentParser:
    """hydra.main's own command-line parser. Hydra has no public one, and cream.cli.check_flags must read the
    command line exactly as hydra.main will (every flag, every abbreviation argparse accepts) before Hydra
    composes anything: a parser of cream's own would drift from Hydra's flags."""
    from hydra._internal.utils import get_args_parser

    return get_args_parser()


def wrap_composition(wrapper: Wrapper) -> None:
    """Hydra's composition (ConfigLoaderImpl.load_configuration) replaced by wrapper(original), once per
    process. Every config Hydra composes passes there: the run's, the multirun's, each sweep job's
    (load_sweep_config) and the one behind --cfg/--help. No public hook runs between composing a config and
    building what it names: Hydra instantiates hydra.callbacks from the composed config itself (a Callback
    only runs after that, and has no on_compose_config in 1.3), then its logging, launcher and sweeper."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    load = ConfigLoaderImpl.load_configuration
    if getattr(load, _MARK, False):
        return
    _ORIGINALS.setdefault("load_configuration", load)
    wrapped = wrapper(load)
    setattr(wrapped, _MARK, True)
    ConfigLoaderImpl.load_configuration = wrapped  # type: ignore[method-assign]


def is_env_copy_error(err: KeyError) -> bool:
    """Whether Hydra's composition raised err copying hydra.job.env_copy: Hydra reads `os.environ[key]` in its
    private ConfigLoaderImpl._load_configuration_impl and lets the bare KeyError out (no Hydra exception type
    says so), so the raising frames are the only sign."""
    frames, tb = [], err.__traceback__
    while tb is not None:
        frames.append(tb.tb_frame.f_code.co_name)
        tb = tb.tb_next
    return frames[-2:] == ["_load_configuration_impl", "__getitem__"]


# Hydra's modules that call configure_log by a name they imported (hydra.core.utils defines it)
CONFIGURE_LOG_CALLERS = (
    "hydra.core.utils",
    "hydra._internal.hydra",
    "hydra._internal.core_plugins.basic_launcher",
)


def wrap_configure_log(wrapper: Wrapper) -> None:
    """hydra.core.utils.configure_log replaced by wrapper(original) wherever Hydra's modules (and its
    plugins', e.g. submitit's) imported it, once per process. No public hook runs between Hydra knowing the
    job's folder and applying hydra.job_logging: Callback.on_job_start runs after run_job configured the
    logging (and hydra.hydra_logging is applied before any callback)."""
    import hydra.core.utils

    original = hydra.core.utils.configure_log
    if getattr(original, _MARK, False):
        return
    _ORIGINALS.setdefault("configure_log", original)
    wrapped = wrapper(original)
    setattr(wrapped, _MARK, True)
    for name in CONFIGURE_LOG_CALLERS:
        importlib.import_module(name)
    for name, module in list(sys.modules.items()):
        if name.startswith("hydra") and getattr(module, "configure_log", None) is original:
            module.configure_log = wrapped  # type: ignore[attr-defined]


def restore() -> None:
    """Hydra as it was before wrap_composition and wrap_configure_log (tests that run cream.cli.run, so later
    tests in the process compose with Hydra's own loader)."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    if "load_configuration" in _ORIGINALS:
        ConfigLoaderImpl.load_configuration = _ORIGINALS["load_configuration"]  # type: ignore[method-assign]
    original = _ORIGINALS.get("configure_log")
    for name, module in list(sys.modules.items()) if original is not None else []:
        if name.startswith("hydra") and getattr(getattr(module, "configure_log", None), _MARK, False):
            module.configure_log = original  # type: ignore[attr-defined]


# ----- OmegaConf: a node's place in its config ------------------------------------------------------------
def node_key(node: DictConfig) -> str:
    """The key of node in its parent (hydra.core.utils.configure_log receives `cfg.hydra.job_logging` or
    `cfg.hydra.hydra_logging`, and only its key says which): OmegaConf 2.3 has no public accessor."""
    return str(node._key())


def node_root(node: DictConfig) -> DictConfig:
    """The whole config node belongs to (the run's folder, where log files may go, is selected from it):
    OmegaConf 2.3 has no public accessor of a node's root or parent."""
    return node._get_root()
