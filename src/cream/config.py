"""Typed schemas for the risky config groups, and a pre-check of command-line overrides.

A typo in an ablation must fail loudly: `regime=trr`, `regime.epohcs=3` or a dataset file with an unknown
key stop the run with one line that lists the valid choices, before anything is trained.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from cream.errors import CreamError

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


@dataclass
class DatasetConfig:
    """Keys every dataset shares; each dataset adds its own in a subclass."""

    name: str = "synthetic"
    root: str = "data"  # where the files are (or, for synthetic, the cache)
    height: int = 120  # training resolution
    width: int = 160
    min_depth: float = 1e-3  # evaluation and loss caps, metres
    max_depth: float = 10.0
    crop: list[float] | None = None  # evaluation crop (top, bottom, left, right)
    crop_fractional: bool = False  # crop given as fractions of H, W instead of pixels
    batch_size: int = 12
    eval_batch_size: int = 12
    num_workers: int = 0
    hflip: bool = True  # random horizontal flip in training


@dataclass
class SyntheticDatasetConfig(DatasetConfig):
    seed: int = 0  # world seed: scenes, textures, trajectories
    hfov_deg: float = 60.0
    frames_per_scene: int = 40
    scenes: dict[str, int] = field(default_factory=lambda: {"train": 30, "val": 4, "test": 4})
    rgb_noise: float = 0.01  # std of gaussian RGB noise, [0, 1] units
    depth_noise: float = 0.0  # relative std of depth noise
    fps: float = 2.0  # trajectory frame rate: frames far apart give varied training views
    limit: dict[str, int] = field(default_factory=dict)  # optional cap on frames per split (debug)


DATASET_SCHEMAS: dict[str, type[DatasetConfig]] = {"synthetic": SyntheticDatasetConfig}

# Groups whose options are checked on the command line, and the schema of their keys.
VALIDATED_GROUPS: dict[str, type | None] = {
    "regime": RegimeConfig,
    "dataset": None,  # schema depends on the chosen dataset
    "loss": None,
    "model": None,
    "teacher": None,
    "trainer": None,
    "logger": None,
    "callbacks": None,
    "experiment": None,
    "debug": None,
}


def group_options(group: str, conf_dir: Path = CONF_DIR) -> list[str]:
    return sorted(p.stem for p in (conf_dir / group).glob("*.yaml"))


def _fields(schema: type) -> list[str]:
    return [f.name for f in dataclasses.fields(schema)]


def check_overrides(argv: list[str], conf_dir: Path = CONF_DIR) -> None:
    """Reject unknown group options and misspelt keys of typed groups before Hydra composes anything."""
    chosen: dict[str, str] = {}
    for arg in argv:
        if arg.startswith("-") or "=" not in arg:
            continue
        key, value = arg.split("=", 1)
        key = key.lstrip("+~")
        if key in VALIDATED_GROUPS:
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
        schema = VALIDATED_GROUPS.get(group)
        if group == "dataset":
            schema = DATASET_SCHEMAS.get(chosen.get("dataset", "synthetic"))
        if schema is not None and sub not in _fields(schema):
            raise CreamError(f"unknown key '{key}' (valid {group} keys: {', '.join(_fields(schema))})")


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
    cfg.regime = regime
    cfg.dataset = dataset
    OmegaConf.set_struct(cfg, True)
    return cfg


def to_dict(node: Any) -> Any:
    """Plain python containers (safe for weights_only checkpoints and JSON)."""
    if isinstance(node, DictConfig) or OmegaConf.is_config(node):
        return OmegaConf.to_container(node, resolve=True)
    return node
