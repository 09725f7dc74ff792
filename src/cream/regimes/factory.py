"""The regime's LightningModule built from train.py's settings: the network, its loss, the solver's starting
bias, the teacher's distillation point checked, and which split chooses the best checkpoint."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from cream.errors import CreamError
from cream.losses import build_depth_loss
from cream.regimes import REGIME_MODULES, DepthModule
from cream.runtime.checkpoint import build_from_files
from cream.settings.training import TrainSettings

log = logging.getLogger(__name__)


def build_module(
    s: TrainSettings,
    *,
    metric_kwargs: dict[str, Any],
    teacher: nn.Module | None,
    selection: dict[str, Any] | None = None,
    teacher_tensors: Any = None,
    teacher_depth: Any = None,
) -> DepthModule:
    """The regime's module over a fresh network; `teacher_tensors`/`teacher_depth`: the cached teacher
    targets (teacher.cache=true) of the tensor or distillation stage."""
    spec = s.spec
    arch = dict(s.network)
    if arch.get("adapter") == "auto":  # recorded resolved, so the checkpoint rebuilds the same network
        arch["adapter"] = spec.reads_teacher_tensor
    try:
        net = build_from_files(arch)
        if spec.reads_teacher_tensor and teacher is not None:
            check_distillation_point(net, teacher, s.model_name)
        depth_loss = build_depth_loss(s.loss_name, **s.loss_kwargs)
    except (ValueError, TypeError) as err:
        raise CreamError(str(err)) from None
    return REGIME_MODULES[s.regime](
        net=net,
        depth_loss=depth_loss,
        optim=dict(s.optim),
        metric_kwargs=metric_kwargs,
        epochs=s.epochs,
        tensor_epochs=s.tensor_epochs,
        tensor_loss_weight=s.tensor_loss_weight,
        teacher=teacher,
        distil_weight=s.distil_weight,
        distil_align=s.distil_align,
        stage_optims=list(s.stage_optims),
        channels_last=s.channels_last,
        averaging=s.averaging,
        run_config={"arch": arch, **s.run_config, "checkpoint_selection": selection},
        teacher_tensors=teacher_tensors,
        teacher_depth=teacher_depth,
        **({"video": s.video} if s.video is not None else {}),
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


def checkpoint_selection(callbacks: Mapping[str, Any], split: str) -> dict[str, Any]:
    """Which metric on which split chooses best-*.ckpt (stated in metrics.json and the checkpoint)."""
    ckpt = (callbacks or {}).get("model_checkpoint") or {}
    if split == "test":
        log.warning(
            "the validation split is the test split: best-*.ckpt is chosen on test (stated in metrics.json)"
        )
    return {"split": split, "monitor": ckpt.get("monitor"), "mode": ckpt.get("mode")}


@torch.no_grad()
def init_solver_bias(net: nn.Module, depth: float) -> None:
    """Start the linear solver at the training set's median depth instead of 0 m (weights stay MSRA)."""
    net.solver.bias.fill_(depth)
    log.info("solver bias initialised to %.3f m", depth)
