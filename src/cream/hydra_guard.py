"""What a composed config may make Hydra run before cream's task: the environment and the launcher's shell.

cream.settings.targets.check_config calls these on every config Hydra composes (cream.cli's hook), before
Hydra builds anything from it; each refusal is one CreamError line. Logging configs: cream.logging_guard.
"""

from __future__ import annotations

import logging
import re
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from cream.errors import CreamError

log = logging.getLogger(__name__)

# ----- hydra.job.env_set ----------------------------------------------------------------------------------
THREAD_COUNTS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
WANDB_MODES = ("online", "offline", "disabled", "dryrun")
_DEVICE = re.compile(r"\d+|(GPU|MIG)-[0-9A-Za-z/-]+")  # an index or an NVIDIA UUID (nvidia-smi -L)


def _positive_int(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    return value > 0 if isinstance(value, int) else bool(re.fullmatch(r"[1-9]\d*", str(value)))


def _devices(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | str):
        return False
    text = str(value).strip()
    return text == "" or all(_DEVICE.fullmatch(part.strip()) for part in text.split(","))


# name -> (what its value must be, in words; the test): thread counts, the CUDA device choice, W&B's mode
ENV_SET_RULES: dict[str, tuple[str, Any]] = {
    **{name: ("a positive integer, e.g. 4", _positive_int) for name in THREAD_COUNTS},
    "CUDA_VISIBLE_DEVICES": ("a comma list of device indices or GPU UUIDs (e.g. 0,1), or empty", _devices),
    "WANDB_MODE": (", ".join(WANDB_MODES[:-1]) + f" or {WANDB_MODES[-1]}", lambda v: str(v) in WANDB_MODES),
    "WANDB_SILENT": ("true or false", lambda v: str(v).lower() in ("true", "false")),
}
ENV_SET_ALLOWED = tuple(ENV_SET_RULES)


def check_hydra_environment(hydra: Any) -> None:
    """hydra.job.env_set may set only ENV_SET_ALLOWED (PYTHONPATH, LD_PRELOAD and the like run code in every
    process the run starts), each to a value its variable takes; hydra.searchpath may not name pkg://
    entries (they import a package)."""
    if not isinstance(hydra, DictConfig):
        return
    env = OmegaConf.select(hydra, "job.env_set", default=None)
    for key in env or {}:
        if str(key) not in ENV_SET_ALLOWED:
            raise CreamError(
                f"hydra.job.env_set.{key} is not allowed (a run may set only {', '.join(ENV_SET_ALLOWED)}); "
                "set other variables in the shell that starts cream"
            )
        rule, valid = ENV_SET_RULES[str(key)]
        try:
            value = env[key]
        except Exception as err:
            first = (str(err).strip().splitlines() or [type(err).__name__])[0]
            raise CreamError(
                f"hydra.job.env_set.{key} cannot be resolved ({first}): set it to {rule}"
            ) from None
        if not valid(value):
            raise CreamError(f"hydra.job.env_set.{key}={value!r} is not allowed: {key} must be {rule}")
    for entry in OmegaConf.select(hydra, "searchpath", default=None) or []:
        if str(entry).startswith("pkg://"):
            raise CreamError(
                f"hydra.searchpath entry '{entry}' is not allowed (pkg:// imports a package); "
                "use file://<folder> for extra configs"
            )


# ----- the launcher's shell -------------------------------------------------------------------------------
# Keys of hydra-submitit-launcher whose values end up in the job's shell script or command line (submitit's
# local controller runs `setup` through a shell; its sbatch script pastes setup/teardown lines, the srun
# arguments and every additional sbatch option): legitimate on a cluster, so a user may type them, but a
# config file alone must never run them.
SHELL_KEYS = {
    "setup": "shell lines run before the job",
    "teardown": "shell lines run after the job",
    "srun_args": "options of the job's srun command",
    "additional_parameters": "sbatch options of the job script",
}
ALLOW_SHELL = "allow_launcher_shell"
LINE_BREAKS = {"\n": "a newline", "\r": "a carriage return", "\0": "a NUL character"}
_TYPED = {ALLOW_SHELL: False}  # set by take_shell_flag from the command line only, never from a config
_WARNED: set[str] = set()


def take_shell_flag(overrides: list[str]) -> list[str]:
    """The overrides without `allow_launcher_shell=true|false` (Hydra never sees it, so no config file can
    set it), remembering whether it was typed true."""
    typed, rest = False, []
    for override in overrides:
        key, eq, value = str(override).partition("=")
        if not eq or key.lstrip("+") != ALLOW_SHELL:
            rest.append(override)
            continue
        if value.strip().lower() not in ("true", "false"):
            raise CreamError(f"{override}: {ALLOW_SHELL} must be true or false")
        typed = value.strip().lower() == "true"
    _TYPED[ALLOW_SHELL] = typed
    return rest


def shell_allowed() -> bool:
    """Whether the command line cream last checked typed allow_launcher_shell=true."""
    return _TYPED[ALLOW_SHELL]


def _resolved(node: Any, key: Any, path: str, strict: bool) -> tuple[Any, bool]:
    """(the plain value of node[key], True) or (its raw text, False) where it does not resolve yet."""
    try:
        value = node[key]
        if isinstance(value, DictConfig | ListConfig):
            value = OmegaConf.to_container(value, resolve=True)
        return value, True
    except Exception as err:
        if strict:
            first = (str(err).strip().splitlines() or [type(err).__name__])[0]
            raise CreamError(f"{path} cannot be resolved ({first}), so cream cannot check it") from None
        try:  # the value as written (an interpolation's text)
            raw = OmegaConf.to_container(node, resolve=False)[key]  # type: ignore[index]
            return (raw if isinstance(raw, dict | list) else str(raw)), False
        except Exception:
            return "", False


def _line_breaks(value: Any, path: str) -> None:
    """Refuse a newline, CR or NUL anywhere in a launcher value or key: each becomes one job-script line."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in items:
        _line_breaks(key, path)
        _line_breaks(child, f"{path}.{key}" if isinstance(value, dict) else f"{path}[{key}]")
    if isinstance(value, str):
        for char, name in LINE_BREAKS.items():
            if char in value:
                raise CreamError(
                    f"{path} holds {name} ({value[:80]!r}): each launcher value is one line of the job "
                    "script, so it would add a shell line; remove it (refused even with allow_launcher_shell)"
                )


def _source(cfg: DictConfig, key: str) -> str:
    """Where hydra.launcher.<key> came from, for the fix: the command line or the chosen config files."""
    typed = OmegaConf.select(cfg, "hydra.overrides.hydra", default=None) or []
    for override in typed:
        name = str(override).partition("=")[0].lstrip("+~")
        if name == f"hydra.launcher.{key}" or name.startswith(f"hydra.launcher.{key}."):
            return f"the command line ({override})"
    choices = OmegaConf.select(cfg, "hydra.runtime.choices", default=None) or {}
    files = [f"{g}={choices[g]}" for g in ("hydra/launcher", "experiment") if choices.get(g)]
    return f"the config that sets it ({', '.join(files) or 'the primary config'})"


def check_launcher(cfg: DictConfig, strict: bool = False) -> None:
    """hydra.launcher's SHELL_KEYS run only with allow_launcher_shell=true typed on the command line (then
    one warning lists them); no launcher value may hold a line break. strict: every value must resolve (as
    at launch); otherwise a value that does not resolve yet is checked as written."""
    configured = _resolved(cfg, ALLOW_SHELL, ALLOW_SHELL, strict=False)[0] if ALLOW_SHELL in cfg else None
    if configured not in (None, False) and not shell_allowed():
        raise CreamError(
            f"{ALLOW_SHELL}={str(configured).lower()} is set in a config file: it counts only typed on the "
            f"command line (python <script>.py ... {ALLOW_SHELL}=true); remove it from the config"
        )
    launcher = OmegaConf.select(cfg, "hydra.launcher", default=None)
    if not isinstance(launcher, DictConfig):
        return
    shell = {}
    for key in launcher:
        path = f"hydra.launcher.{key}"
        _line_breaks(str(key), path)
        value, resolved = _resolved(launcher, key, path, strict or str(key) in SHELL_KEYS)
        _line_breaks(value, path)
        if resolved and str(key) in SHELL_KEYS and value not in (None, "", [], {}):
            shell[str(key)] = value
    if shell and not shell_allowed():
        key, value = next(iter(shell.items()))
        raise CreamError(
            f"hydra.launcher.{key} sets {SHELL_KEYS[key]} ({str(value)[:200]}): type {ALLOW_SHELL}=true on "
            f"the command line to allow them, or remove them from {_source(cfg, key)}"
        )
    if shell:
        lines = "; ".join(f"hydra.launcher.{k}={v}" for k, v in shell.items())
        if lines not in _WARNED:  # once, though Hydra composes the config again for every job
            _WARNED.add(lines)
            log.warning("%s=true: the launcher runs %s", ALLOW_SHELL, lines)
