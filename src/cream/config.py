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

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
REGIMES = ("teacher", "r", "t", "tr", "t_tr")
TENSOR_REGIMES = ("t", "t_tr")  # regimes with a tensor-loss stage
TEACHER_REGIMES = ("t", "tr", "t_tr")  # regimes that need a trained teacher


# The stages of each regime, in order: regime.stage1 sets the first one's optimiser, regime.stage2 the second.
REGIME_STAGES = {
    "teacher": ("depth",),
    "r": ("depth",),
    "t": ("tensor", "depth"),
    "tr": ("depth",),
    "t_tr": ("tensor", "depth"),
}


@dataclass
class StageOptim:
    """One stage's optimiser (a fresh Adam and StepLR per stage); null keeps the optim group's value."""

    lr: float | None = None
    weight_decay: float | None = None
    lr_step_epochs: int | None = None
    lr_gamma: float | None = None


@dataclass
class RegimeConfig:
    name: str = "r"  # one of REGIMES
    epochs: int = 8  # epochs with the depth loss (for t and t_tr: the fine-tune stage, N2)
    tensor_epochs: int = 0  # epochs of tensor loss before the depth stage (t and t_tr only, N1)
    tensor_loss_weight: float = 1.0  # scale of the tensor loss (Eq. 2)
    stage1: StageOptim = dataclasses.field(default_factory=StageOptim)  # the first stage's optimiser
    stage2: StageOptim | None = None  # the second stage's (t and t_tr only)


def stage_optims(regime: DictConfig) -> list[dict[str, Any]]:
    """Per stage, the optimiser keys set in regime.stage1/stage2 (unset keys fall back to `optim`)."""
    stages = REGIME_STAGES[regime.name]
    nodes = [regime.get("stage1"), regime.get("stage2")][: len(stages)]
    return [{k: v for k, v in (to_dict(n) or {}).items() if v is not None} for n in nodes]


# Typed groups: `group.key=value` on the command line must name a field of the group's schema.
# (The dataset's schema depends on the chosen dataset: DATASET_SCHEMAS.)
KEY_SCHEMAS: dict[str, type] = {"regime": RegimeConfig, "hardware": HardwareConfig}


def sweep_key() -> str:
    """`${cream_sweep:}`: the multirun's folder name (one per sweep), or `single` outside a multirun.

    Teacher files of an ablation are keyed by it, so seeds, parallel sweeps and SLURM students never read a
    teacher from another sweep.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return "single"
    return Path(str(HydraConfig.get().sweep.dir)).name


if not OmegaConf.has_resolver("cream_sweep"):
    OmegaConf.register_new_resolver("cream_sweep", sweep_key)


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
        if group == "regime" and sub.startswith("stage"):
            _check_stage_key(sub, chosen.get("regime", "r"))
            continue
        if not sub or "." in sub:
            continue
        schema = KEY_SCHEMAS.get(group)
        if group == "dataset":
            schema = DATASET_SCHEMAS.get(chosen.get("dataset", "synthetic"))
        if schema is not None and sub not in _fields(schema):
            raise CreamError(f"unknown key '{key}' (valid {group} keys: {', '.join(_fields(schema))})")


def _check_stage_key(sub: str, regimes: str) -> None:
    """`regime.stage1.lr=...`: a stage the chosen regime has, and a key of StageOptim."""
    stage, _, field = sub.partition(".")
    for name in regimes.split(","):
        n = len(REGIME_STAGES.get(name, ()))
        if stage not in [f"stage{i + 1}" for i in range(n)] and name in REGIME_STAGES:
            raise CreamError(
                f"regime {name} has {n} stage(s): regime.{stage} does not apply "
                f"(stage2 is the depth stage of t and t_tr)"
            )
    if field not in _fields(StageOptim):
        raise CreamError(f"unknown key 'regime.{sub}' (valid: {', '.join(_fields(StageOptim))})")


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
    if regime.name in TENSOR_REGIMES and regime.epochs == 0:
        raise CreamError(
            f"regime {regime.name} needs regime.epochs > 0 (its depth stage, N2: the solver is "
            "trained or transplanted there)"
        )
    stage2 = to_dict(regime.stage2) or {}
    if len(REGIME_STAGES[regime.name]) < 2 and any(v is not None for v in stage2.values()):
        raise CreamError(
            f"regime {regime.name} has one stage: regime.stage2.* applies to t and t_tr only "
            "(set regime.stage1.* instead)"
        )
    for i, node in enumerate((regime.stage1, regime.stage2), 1):
        for key, value in (to_dict(node) or {}).items():
            if value is None:
                continue
            bad = value < 0 if key == "weight_decay" else value <= 0 or (key == "lr_gamma" and value > 1)
            if bad:
                raise CreamError(f"regime.stage{i}.{key}={value} is out of range (see conf/regime/*.yaml)")
    validate_dataset(cfg)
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
