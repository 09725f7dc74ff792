"""The resolvers cream's configs name, registered in one place at start-up (not by importing a module).

`${cream_sweep:}` (conf/experiment/ablation.yaml), `${cream_key:...}` (conf/teacher/*.yaml) and
`${cream_eval_label:...}` (conf/eval.yaml's run folder). register_resolvers() is called by cream.cli.run
before Hydra composes anything, by a submitit job process as it unpickles the task, and by whatever composes
conf/ itself (the tests' hydra_app); calling it again changes nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from cream.errors import CreamError
from cream.registry import Registry
from cream.runtime.checkpoint import folder_name, peek, resolve_ckpt
from cream.settings.run_keys import path_key, sweep_key


def dataset_overrides(overrides: list[str]) -> tuple[str | None, list]:
    """(the `dataset=` group chosen or None, the parsed `dataset.*` key overrides) from the command line."""
    group, keys = None, []
    for ov in OverridesParser.create().parse_overrides(overrides):
        if ov.key_or_group == "dataset" and not ov.is_delete():
            group = str(ov.value())
        elif ov.key_or_group.startswith("dataset."):
            keys.append(ov)
    return group, keys


def eval_label(ckpt: Any, overrides: Any, log_dir: Any = None) -> str:
    """`<regime>_<dataset>` for eval.py's folder name: the checkpoint's regime, the dataset per the rule of
    cream.tasks.evaluate (the `dataset=` given, else the checkpoint's)."""
    if str(ckpt) == "latest" and log_dir is not None:
        try:
            ckpt = resolve_ckpt(ckpt, str(log_dir))
        except CreamError:  # the task says so in one line
            pass
    head = peek(str(ckpt))
    group, _ = dataset_overrides([str(o) for o in (overrides or [])])
    return f"{head['regime'] or 'unknown'}_{folder_name(group) or head['dataset'] or 'unknown'}"


RESOLVERS: Registry[Callable[..., Any]] = Registry(
    "resolver", {"cream_sweep": sweep_key, "cream_key": path_key, "cream_eval_label": eval_label}
)


def register_resolvers() -> None:
    """Register every resolver of RESOLVERS with OmegaConf; idempotent (each registration replaces the same
    function under the same name)."""
    for name, resolver in RESOLVERS.items():
        OmegaConf.register_new_resolver(name, resolver, replace=True)
