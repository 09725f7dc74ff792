"""Typed schemas for the risky config groups, and a pre-check of command-line overrides.

A typo in an ablation must fail loudly: `regime=trr`, `regime.epohcs=3` or a dataset file with an unknown
key stop the run with one line that lists the valid choices, before anything is trained.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from cream.data.schemas import DATASET_SCHEMAS
from cream.errors import CreamError
from cream.export.profiles import HardwareConfig
from cream.validate import check_dataset_values, check_limit_overrides, check_values

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
REGIMES = ("teacher", "r", "t", "tr", "t_tr")
TENSOR_REGIMES = ("t", "t_tr")  # regimes with a tensor-loss stage
TEACHER_REGIMES = ("t", "tr", "t_tr")  # regimes that need a trained teacher


@dataclass
class RegimeConfig:
    name: str = "r"  # one of REGIMES
    epochs: int = 8  # epochs with the depth loss (for t and t_tr: the fine-tune stage, N2)
    tensor_epochs: int = 0  # epochs of tensor loss before the depth stage (t and t_tr only, N1)
    tensor_loss_weight: float = 1.0  # scale of the tensor loss (Eq. 2)


# Typed groups: `group.key=value` on the command line must name a field of the group's schema.
# (The dataset's schema depends on the chosen dataset: DATASET_SCHEMAS.)
KEY_SCHEMAS: dict[str, type] = {"regime": RegimeConfig, "hardware": HardwareConfig}


def config_groups(conf_dir: Path = CONF_DIR) -> list[str]:
    """Every config group: each folder of conf/ holding option files (hydra/ is Hydra's own)."""
    dirs = (p for p in conf_dir.iterdir() if p.is_dir() and p.name != "hydra")
    return sorted(p.name for p in dirs if any(p.glob("*.yaml")))


def group_options(group: str, conf_dir: Path = CONF_DIR) -> list[str]:
    return sorted(p.stem for p in (conf_dir / group).glob("*.yaml"))


def _fields(schema: type) -> list[str]:
    return [f.name for f in dataclasses.fields(schema)]


def check_overrides(argv: list[str], conf_dir: Path = CONF_DIR) -> None:
    """Reject unknown group options and misspelt keys of typed groups before Hydra composes anything."""
    chosen: dict[str, str] = {}
    groups = config_groups(conf_dir)
    for arg in argv:
        if arg.startswith("-") or "=" not in arg:
            continue
        key, value = arg.split("=", 1)
        key = key.lstrip("+~")
        if key in groups:
            if any(c in value for c in "()[]{}*"):  # a sweep function: let Hydra expand it
                continue
            valid = group_options(key, conf_dir)
            for option in value.split(","):
                if option not in valid and option != "null":
                    raise CreamError(f"unknown {key} '{option}' (valid: {', '.join(valid)})")
            chosen[key] = value.split(",")[0]
    for arg in argv:
        if arg.startswith("-") or "=" not in arg or arg.startswith("+"):
            continue
        key = arg.split("=", 1)[0].lstrip("~")
        group, _, sub = key.partition(".")
        if not sub or "." in sub:
            continue
        schema = KEY_SCHEMAS.get(group)
        if group == "dataset":
            schema = DATASET_SCHEMAS.get(chosen.get("dataset", "synthetic"))
        if schema is not None and sub not in _fields(schema):
            raise CreamError(f"unknown key '{key}' (valid {group} keys: {', '.join(_fields(schema))})")
    check_limit_overrides(argv)


def _typed(node: DictConfig, schema: type, where: str) -> DictConfig:
    try:
        return OmegaConf.merge(OmegaConf.structured(schema), node)
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or getattr(err, "key", "")
        msg = str(err).splitlines()[0]
        raise CreamError(
            f"invalid {where} config: {msg} (key '{key}'; valid keys: {', '.join(_fields(schema))})"
        ) from None


def validate(cfg: DictConfig) -> DictConfig:
    """Check the regime and dataset nodes against their schemas; returns cfg with typed nodes merged in."""
    regime = _typed(cfg.regime, RegimeConfig, "regime")
    if regime.name not in REGIMES:
        raise CreamError(f"unknown regime.name '{regime.name}' (valid: {', '.join(REGIMES)})")
    if regime.epochs < 0 or regime.tensor_epochs < 0:
        raise CreamError("regime.epochs and regime.tensor_epochs must be >= 0")
    if regime.name in TENSOR_REGIMES and regime.tensor_epochs == 0:
        raise CreamError(f"regime {regime.name} needs regime.tensor_epochs > 0 (its tensor-loss stage)")
    if regime.name not in TENSOR_REGIMES and regime.tensor_epochs:
        raise CreamError(
            f"regime.tensor_epochs is only used by t and t_tr, not by {regime.name}; set it to 0"
        )
    if regime.epochs + regime.tensor_epochs == 0:
        raise CreamError("regime has no epochs to train: set regime.epochs")
    validate_dataset(cfg)
    check_values(cfg)  # seed, optim.*, eval's batch_size (the dataset's values: validate_dataset)
    OmegaConf.set_struct(cfg, False)
    cfg.regime = regime
    OmegaConf.set_struct(cfg, True)
    return cfg


def validate_dataset(cfg: DictConfig) -> DictConfig:
    """Type `cfg.dataset` against its dataset's schema (in place, so ${paths.*} still resolve); returns it."""
    schema = DATASET_SCHEMAS.get(cfg.dataset.get("name"))
    if schema is None:
        raise CreamError(
            f"unknown dataset.name '{cfg.dataset.get('name')}' (valid: {', '.join(DATASET_SCHEMAS)})"
        )
    dataset = _typed(cfg.dataset, schema, f"dataset '{cfg.dataset.name}'")
    check_dataset_values(dataset)
    if dataset.height % 8 or dataset.width % 8:
        raise CreamError(
            f"dataset.height and dataset.width must be divisible by 8, got {dataset.height}x{dataset.width}"
        )
    OmegaConf.set_struct(cfg, False)
    cfg.dataset = dataset
    OmegaConf.set_struct(cfg, True)
    return cfg.dataset


def to_dict(node: Any) -> Any:
    """Plain python containers (safe for weights_only checkpoints and JSON)."""
    if isinstance(node, DictConfig) or OmegaConf.is_config(node):
        return OmegaConf.to_container(node, resolve=True)
    return node


# Configs may name classes to build (`_target_`), but only from these modules: a YAML file must never be able
# to run arbitrary code (e.g. `_target_: os.system`).
SAFE_TARGETS = ("lightning.pytorch.callbacks.", "lightning.pytorch.loggers.", "cream.")


def _check_targets(node: Any, where: str) -> None:
    if isinstance(node, dict):
        target = node.get("_target_")
        if target is not None and not str(target).startswith(SAFE_TARGETS):
            raise CreamError(
                f"{where}: _target_ '{target}' is not allowed (cream builds only {', '.join(SAFE_TARGETS)}*)"
            )
        for key, value in node.items():
            _check_targets(value, f"{where}.{key}")
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _check_targets(value, f"{where}[{i}]")


def instantiate_group(cfg: DictConfig, group: str) -> list:
    """Build every entry of a group like `callbacks` or `logger`, refusing targets outside SAFE_TARGETS."""
    from hydra.utils import instantiate

    node = to_dict(cfg.get(group)) or {}
    built = []
    for name, entry in node.items():
        if isinstance(entry, dict) and "_target_" in entry:
            _check_targets(entry, f"{group}.{name}")
            built.append(instantiate(entry))
    return built
