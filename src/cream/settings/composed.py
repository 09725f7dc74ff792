"""The regime and dataset nodes of a composed config, typed against their schemas and checked across keys
(what a type cannot say: a regime's stages and epochs, the dataset's values); cream.settings.checks holds the
checks of single values."""

from __future__ import annotations

import copy
from typing import Any

from omegaconf import DictConfig, OmegaConf

from cream.errors import CreamError
from cream.regime_table import REGIMES, RegimeSpec, regime_spec
from cream.settings.checks import check_regime_values, check_values
from cream.settings.dataset_schemas import DATASET_SCHEMAS
from cream.settings.nodes import missing_keys, to_dict, typed
from cream.settings.ranges import check_dataset_values
from cream.settings.schemas import RegimeConfig
from cream.settings.video_keys import check_video

_TWO_STAGES = " and ".join(n for n, s in REGIMES.items() if len(s.stages) > 1)  # "t and t_tr"


def stage_optims(regime: DictConfig) -> list[dict[str, Any]]:
    """Per stage, the optimiser keys set in regime.stage1/stage2 (unset keys fall back to `optim`)."""
    stages = regime_spec(regime.name).stages
    nodes = [regime.get("stage1"), regime.get("stage2")][: len(stages)]
    return [{k: v for k, v in (to_dict(n) or {}).items() if v is not None} for n in nodes]


def validate(cfg: DictConfig) -> DictConfig:
    """Check the regime and dataset nodes against their schemas; returns a copy of cfg with the typed nodes
    merged in (the composed config itself is left as Hydra made it)."""
    cfg = copy.deepcopy(cfg)
    regime = typed(cfg.regime, RegimeConfig, "regime")
    missing = ", ".join(f"regime.{k}" for k in missing_keys(regime))
    if missing:
        raise CreamError(f"regime config sets no value for {missing}: each conf/regime/*.yaml sets every key")
    spec = REGIMES.lookup(regime.name, where="in regime.name")
    if regime.epochs < 0 or regime.tensor_epochs < 0:
        raise CreamError("regime.epochs and regime.tensor_epochs must be >= 0")
    if spec.tensor_stage and regime.tensor_epochs == 0:
        raise CreamError(f"regime {regime.name} needs regime.tensor_epochs > 0 (its tensor-loss stage)")
    if not spec.tensor_stage and regime.tensor_epochs:
        raise CreamError(
            f"regime.tensor_epochs is only used by {_TWO_STAGES}, not by {regime.name}; set it to 0"
        )
    if regime.epochs + regime.tensor_epochs == 0:
        raise CreamError("regime has no epochs to train: set regime.epochs")
    if spec.tensor_stage and regime.epochs == 0:
        raise CreamError(
            f"regime {regime.name} needs regime.epochs > 0 (its depth stage, N2: the solver is "
            "trained or transplanted there)"
        )
    if regime.distil_align not in ("none", "scale_shift"):
        raise CreamError(
            f"regime.distil_align must be none (a metric teacher) or scale_shift (a relative one), "
            f"got {regime.distil_align!r}"
        )
    stage2 = to_dict(regime.stage2) or {}
    if len(spec.stages) < 2 and any(v is not None for v in stage2.values()):
        raise CreamError(
            f"regime {regime.name} has one stage: regime.stage2.* applies to {_TWO_STAGES} only "
            "(set regime.stage1.* instead)"
        )
    check_regime_values(regime)  # the loss weights and the stages' optimisers: finite, in range
    _type_dataset(cfg)
    _check_no_labels(spec, cfg.dataset)
    check_video(regime, cfg.dataset)  # regime.video.*: its regime, values and a dataset of sequences
    check_values(cfg)  # seed, optim.*, eval's batch_size (the dataset's values: validate_dataset)
    OmegaConf.set_struct(cfg, False)
    cfg.regime = regime
    OmegaConf.set_struct(cfg, True)
    return cfg


def validate_dataset(cfg: DictConfig) -> DictConfig:
    """`cfg.dataset` typed against its dataset's schema and checked (in a copy of cfg, so ${paths.*} still
    resolve); cfg is left as it is."""
    return _type_dataset(copy.deepcopy(cfg))


def _check_no_labels(spec: RegimeSpec, dataset: DictConfig) -> None:
    """dataset.labelled_fraction=0 leaves no depth label: a regime whose stage reads the labelled frames has
    nothing to train on there (the video regimes and kd learn from the rest)."""
    if dataset.get("labelled_fraction") != 0 or spec.all_labels:
        return
    if spec.needs_labels:
        stage = next(st for st in spec.stages if spec.frames(st) == "labelled")
        able = ", ".join(n for n, r in REGIMES.items() if not r.is_teacher and not r.needs_labels)
        raise CreamError(
            f"dataset.labelled_fraction=0 keeps no depth label, but regime={spec.name}'s {stage} stage "
            f"trains on the labelled frames: give it labels (e.g. dataset.labelled_fraction=0.05), or "
            f"choose a regime that learns without them ({able})"
        )


def _type_dataset(cfg: DictConfig) -> DictConfig:
    """Type the dataset node of `cfg` (a copy validate or validate_dataset made) in place; returns it."""
    schema = DATASET_SCHEMAS.lookup(cfg.dataset.get("name"), where="in dataset.name")
    dataset = typed(cfg.dataset, schema, f"dataset '{cfg.dataset.name}'")
    check_dataset_values(dataset)
    if dataset.height % 8 or dataset.width % 8:
        raise CreamError(
            f"dataset.height and dataset.width must be divisible by 8, got {dataset.height}x{dataset.width}"
        )
    OmegaConf.set_struct(cfg, False)
    cfg.dataset = dataset
    OmegaConf.set_struct(cfg, True)
    missing = ", ".join(f"dataset.{k}" for k in missing_keys(cfg.dataset))
    if missing:  # the schema has types only: conf/dataset/<name>.yaml is the one source of values
        raise CreamError(
            f"dataset '{dataset.name}' config sets no value for {missing}: "
            f"conf/dataset/{dataset.name}.yaml must set every key (copy it from the file cream ships)"
        )
    return cfg.dataset
