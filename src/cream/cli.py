"""Hydra entry points with one-line errors: shared by train.py and the other root scripts."""

from __future__ import annotations

import dataclasses
import functools
import re
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from cream import CONF_DIR
from cream.errors import CreamError, cause_of, exit_on_error, one_line
from cream.hydra_guard import check_launcher, take_shell_flag
from cream.hydra_private import args_parser, is_env_copy_error, wrap_composition
from cream.logging_guard import guard_configure_log
from cream.resolvers import register_resolvers
from cream.settings.checks import OWNED_TRAINER_KEYS, owned_trainer_key
from cream.settings.targets import check_config


def run(task: Callable[[DictConfig], object], config_name: str) -> None:
    """Hand over to Hydra (which also handles -m multiruns and composes every sweep job before the first
    runs), checking every config it composes before it builds anything from it."""
    # Lightning 2.6 builds torch's deprecated LeafSpec on each fit and test: torch's warning, not the user's
    warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated")
    register_resolvers()
    sys.argv[1:] = exit_on_error(check_flags)(sys.argv[1:])
    check_compositions()
    guard_configure_log()
    checked = CheckedTask(task)

    @hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name=config_name)
    def main(cfg: DictConfig) -> None:
        checked(cfg)

    main()


class CheckedTask:
    """The task with one-line errors. A submitit job process unpickles it (that process never ran `run`):
    it registers cream's resolvers and guards Hydra's logging there too, before Hydra resolves the job's
    folder and configures its logging."""

    def __init__(self, task: Callable[[DictConfig], object]) -> None:
        self.task = task

    def __call__(self, cfg: DictConfig) -> None:
        exit_on_error(self.task)(cfg)

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        register_resolvers()
        guard_configure_log()


def check_flags(argv: list[str]) -> list[str]:
    """Refuse Hydra's --experimental-rerun (however abbreviated): it unpickles a run folder's config.pickle,
    which can run any code, and skips every check; and pkg:// search paths, which Hydra imports while it
    composes (before check_config could refuse them). Returns argv without allow_launcher_shell=..., which
    only the command line may give (cream.hydra_guard)."""
    args, _ = args_parser().parse_known_args(argv)
    kept = take_shell_flag(list(args.overrides or []))
    flags = set(args.overrides or []) - set(kept)
    if getattr(args, "experimental_rerun", None) is not None:
        raise CreamError(
            f"--experimental-rerun {args.experimental_rerun} is refused: it unpickles a file, which can run "
            "code; rerun with the overrides in <run>/.hydra/overrides.yaml instead"
        )
    for folder in filter(None, (args.config_dir, args.config_path)):  # a primary config of the user's
        for yaml_file in sorted(Path(folder).glob("*.yaml")) if Path(folder).is_dir() else []:
            _refuse_pkg_searchpath(yaml_file)
    for override in kept:  # Hydra imports a pkg:// search path's package as it composes
        key, _, value = str(override).partition("=")
        if key.lstrip("+~").startswith("hydra.searchpath") and "pkg://" in value:
            raise CreamError(
                f"{override} is refused: a pkg:// search path imports a package; use file://<folder> instead"
            )
    return [arg for arg in argv if arg not in flags]


def _refuse_pkg_searchpath(yaml_file: Path) -> None:
    """A primary config's hydra.searchpath, read as plain YAML before Hydra imports any pkg:// package."""
    import yaml

    try:
        spec = yaml.safe_load(yaml_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return  # Hydra reports what it cannot read; only its search path matters here
    paths = ((spec or {}).get("hydra") or {}).get("searchpath") if isinstance(spec, dict) else None
    for entry in paths if isinstance(paths, list) else []:
        if str(entry).startswith("pkg://"):
            raise CreamError(
                f"{yaml_file}: hydra.searchpath entry '{entry}' is refused: a pkg:// search path imports a "
                "package; use file://<folder> instead"
            )


def check_compositions() -> None:
    """Run cream.settings.targets.check_config on every config Hydra composes (the run's or the multirun's,
    each sweep job's, the one behind --cfg/--help) the moment it is composed: Hydra builds hydra.callbacks,
    its logging handlers, the launcher and the sweeper from it before cream's task starts, so this is the one
    place to refuse them (Hydra has no public hook there: cream.hydra_private.wrap_composition). A refusal is
    one line and exit code 2, before anything is built."""
    wrap_composition(_checked)


def _checked(load: Callable[..., DictConfig]) -> Callable[..., DictConfig]:
    @functools.wraps(load)
    def load_checked(*args: Any, **kwargs: Any) -> DictConfig:
        cfg = exit_on_error(_compose_one_line(load))(*args, **kwargs)
        exit_on_error(check_config)(cfg)
        return cfg

    return load_checked


def _compose_one_line(load: Callable[..., DictConfig]) -> Callable[..., DictConfig]:
    """Hydra's composition errors (a key not in the config, a bad override, a type) as one CreamError line."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    @functools.wraps(load)
    def composed(*args: Any, **kwargs: Any) -> DictConfig:
        try:
            return load(*args, **kwargs)
        except (HydraException, OmegaConfBaseException) as err:
            raise CreamError(composition_error(err)) from None
        except AssertionError as err:  # OmegaConf's own, for an override below a null node
            if "Unexpected type for root: NoneType" not in str(err):
                raise
            raise CreamError(
                "an override sets a key below a node this config leaves null (regime.video.* is set by the "
                "video regimes alone: video, video_given, video_kd, t_video_kd): choose the regime or group "
                "that has the key"
            ) from None
        except KeyError as err:  # hydra.job.env_copy names a variable this environment does not set
            if not is_env_copy_error(err):
                raise
            raise CreamError(
                f"hydra.job.env_copy names {err.args[0]}, which is not set in this environment: set it in "
                "the shell that starts cream, or remove it from hydra.job.env_copy"
            ) from None

    return composed


def composition_error(err: BaseException) -> str:
    """One line from Hydra's multi-line composition error: an unknown group option or key lists the valid
    ones (the keys from the group's ConfigStore schema), a bad value names its key, and a trainer key cream
    sets itself (`trainer.max_epochs=5`) names the key to use instead."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

    text = str(err) or type(err).__name__
    missing = re.search(
        r"Could not find '(.+)/([^/']+)'\n\nAvailable options in '[^']+':\n((?:\t.*\n)*)", text
    )
    if missing:
        group, option, listed = missing.groups()
        return f"unknown {group} '{option}' (valid: {', '.join(listed.split())})"
    owned = re.search(r"\+trainer\.(\w+)=(\S*)", text)
    if owned and owned.group(1) in OWNED_TRAINER_KEYS:
        return owned_trainer_key(*owned.groups())
    cause = cause_of(err, OmegaConfBaseException)
    if cause is not None and getattr(cause, "full_key", None):
        key, schema = cause.full_key, getattr(cause, "object_type", None)
        if isinstance(cause, ConfigAttributeError | ConfigKeyError):
            parent = key.rpartition(".")[0] or "config"
            where = f" in {file.group(1)}.yaml" if (file := re.match(r"In '([^']+)': ", text)) else ""
            if dataclasses.is_dataclass(schema):
                valid = ", ".join(f.name for f in dataclasses.fields(schema))
                return f"unknown key '{key}'{where} (valid {parent} keys: {valid})"
            return (
                f"unknown key '{key}'{where}: {parent} has no such key (check the spelling; +{key}= adds one)"
            )
        return f"{key}: {one_line(cause)}"
    lines = [line.strip().rstrip(".") for line in text.splitlines() if line.strip() and not line[0].isspace()]
    return "; ".join([lines[0], *(line[:1].lower() + line[1:] for line in lines[1:])])


class CheckWritable(Callback):
    """Hydra callback: stop with one line if the run folder cannot be written, before Hydra makes it."""

    def _check(self, config: DictConfig, key: str) -> None:
        HydraConfig.instance().set_config(config)  # so ${hydra:...} in the folder name resolves
        folder = Path(str(OmegaConf.select(config, key)))
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                pass
        except OSError as err:
            print(
                f"error: output folder {folder} is not writable ({err.strerror or err}); "
                "set paths.log_dir=<a writable folder> (or hydra.run.dir=...)",
                file=sys.stderr,
                flush=True,
            )
            sys.exit(2)

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config, "hydra.sweep.dir")


class CheckLauncher(Callback):
    """Hydra callback: before a multirun launches, the launcher's values fully resolved (cream.hydra_guard),
    and SLURM's launcher only where SLURM is (submitit's own check is a traceback)."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        exit_on_error(self._check)(config)

    @staticmethod
    def _check(config: DictConfig) -> None:
        import shutil

        target = str(OmegaConf.select(config, "hydra.launcher._target_", default=""))
        if target.endswith(".SlurmLauncher") and shutil.which("srun") is None:
            raise CreamError(
                "hydra/launcher=slurm needs SLURM, and SLURM is not here (no srun on PATH): run it on a "
                "SLURM login node, or use hydra/launcher=submitit_local to run the jobs on this machine"
            )
        HydraConfig.instance().set_config(config)  # so ${hydra:...} in a launcher value resolves
        check_launcher(config, strict=True)
