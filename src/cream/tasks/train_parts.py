"""What train.py composes before it fits: the regime's LightningModule, the callbacks the config leaves in,
the precision that runs, which split chooses the best checkpoint, the solver's starting bias."""

from __future__ import annotations

import logging
from typing import Any

import torch
from omegaconf import DictConfig, open_dict
from torch import nn

from cream.device import training_precision
from cream.errors import CreamError
from cream.losses import build_depth_loss
from cream.regimes import REGIME_MODULES, REGIMES, DepthModule
from cream.runtime.checkpoint import build_from_files
from cream.settings.composed import stage_optims
from cream.settings.nodes import to_dict
from cream.settings.targets import instantiate_group
from cream.tasks.teacher_supply import arch_of

log = logging.getLogger(__name__)


def build_module(
    cfg: DictConfig,
    metric_kwargs: dict[str, Any],
    teacher: nn.Module | None,
    selection: dict[str, Any] | None = None,
) -> DepthModule:
    spec = REGIMES[cfg.regime.name]
    arch = arch_of(cfg[spec.network])
    if arch.get("adapter") == "auto":  # recorded resolved, so the checkpoint rebuilds the same network
        arch["adapter"] = spec.reads_teacher_tensor
    loss_kwargs = {k: v for k, v in to_dict(cfg.loss).items() if k != "name"}
    try:
        net = build_from_files(arch)
        if spec.reads_teacher_tensor and teacher is not None:
            check_distillation_point(net, teacher, cfg.model.name)
        depth_loss = build_depth_loss(cfg.loss.name, **loss_kwargs)
    except (ValueError, TypeError) as err:
        raise CreamError(str(err)) from None
    return REGIME_MODULES[cfg.regime.name](
        net=net,
        depth_loss=depth_loss,
        optim=to_dict(cfg.optim),
        metric_kwargs=metric_kwargs,
        epochs=cfg.regime.epochs,
        tensor_epochs=cfg.regime.tensor_epochs,
        tensor_loss_weight=cfg.regime.tensor_loss_weight,
        teacher=teacher,
        distil_weight=cfg.regime.distil_weight,
        distil_align=cfg.regime.distil_align,
        stage_optims=stage_optims(cfg.regime),
        channels_last=cfg.channels_last,
        averaging=cfg.metrics_averaging,
        run_config={"arch": arch, **to_dict(cfg), "checkpoint_selection": selection},
    )


def check_distillation_point(net: nn.Module, teacher: nn.Module, name: str) -> None:
    """The student's declared distillation point, features() and the solver that reads it, must exist and be
    as wide as the teacher's for T and TR."""
    solver = getattr(net, "solver", None)
    if not isinstance(solver, nn.Conv2d) or solver.in_channels != getattr(net, "feature_channels", None):
        raise CreamError(
            f"model={name}: {type(net).__name__} declares no distillation point (a `solver` Conv2d reading "
            "its `feature_channels`-wide features()), so T and TR cannot reach it; give the network both"
        )
    mine, theirs = getattr(net, "feature_channels", None), getattr(teacher, "feature_channels", None)
    if mine != theirs:
        raise CreamError(
            f"model={name}: its distillation point (features(), the solver's input) has {mine} channels, the "
            f"teacher's {theirs}; set model.adapter=true (or auto) to bridge it with a learnt 1x1 adapter"
        )


def resolve_trainer_precision(cfg: DictConfig) -> dict[str, str]:
    """trainer.precision=auto becomes what the hardware runs natively (cream.device); printed at the start
    and recorded in metrics.json and run.json."""
    trainer = cfg.trainer
    value, why = training_precision(trainer.get("precision", "32-true"), trainer.get("accelerator", "auto"))
    with open_dict(cfg):
        trainer.precision = value
    print(f"precision: {value} ({why})", flush=True)
    return {"trainer": value, "why": why}


def checkpoint_selection(cfg: DictConfig, split: str) -> dict[str, Any]:
    """Which metric on which split chooses best-*.ckpt (stated in metrics.json and the checkpoint)."""
    ckpt = (cfg.get("callbacks") or {}).get("model_checkpoint") or {}
    if split == "test":
        log.warning(
            "the validation split is the test split: best-*.ckpt is chosen on test (stated in metrics.json)"
        )
    return {"split": split, "monitor": ckpt.get("monitor"), "mode": ckpt.get("mode")}


@torch.no_grad()
def init_solver_bias(net: nn.Module, depth: float) -> None:
    """Start the linear solver at the training set's median depth instead of 0 m (weights stay MSRA)."""
    net.solver.bias.fill_(depth)
    log.info("solver bias initialised to the median training depth, %.3f m", depth)


def trainer_callbacks(cfg: DictConfig, loggers: list) -> list:
    """The callbacks group, less those the rest of the config switches off.

    `debug=fast callbacks=default`: debug=fast turns off the progress bar and model summary
    (trainer.enable_*=false) and the logger (logger=none); Lightning then refuses a progress-bar callback
    and an LR monitor. The trainer flags and the logger choice win; the other callbacks (checkpoints,
    panels, export) stay.
    """
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelSummary, ProgressBar

    off: list[tuple[type, str]] = [
        (kind, f"trainer.{flag}=false")
        for flag, kind in (("enable_progress_bar", ProgressBar), ("enable_model_summary", ModelSummary))
        if cfg.trainer.get(flag) is False
    ]
    if not loggers:
        off.append((LearningRateMonitor, "no logger"))
    kept = []
    for cb in instantiate_group(cfg, "callbacks"):
        why = next((reason for kind, reason in off if isinstance(cb, kind)), None)
        if why is None:
            kept.append(cb)
        else:
            log.info("callbacks: leaving out %s (%s)", type(cb).__name__, why)
    return kept
