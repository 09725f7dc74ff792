"""The shared LightningModule: depth training, staged schedules, metrics and logging for every regime."""

from __future__ import annotations

import logging
from typing import Any

import lightning as L
import torch
import torch.nn.functional as F
from torch import nn

from cream.errors import CreamError
from cream.evaluation import split_by_gt
from cream.losses import TensorLoss
from cream.metrics import DepthMetrics
from cream.models.blocks import set_trainable
from cream.models.stats import count_parameters
from cream.regime_table import REGIMES, EpochFrames, RegimeSpec
from cream.transfer.transplant import transplant_solver

log = logging.getLogger(__name__)


def align_scale_shift(target: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Per image, s * target + t with (s, t) the least-squares fit of target to ref over target's finite,
    positive pixels: a relative-depth teacher's output in the student's current scale (MiDaS-style)."""
    mask = torch.isfinite(target) & (target > 0)
    x = torch.where(mask, target, torch.zeros_like(target)).flatten(1)
    y = torch.where(mask, ref, torch.zeros_like(ref)).flatten(1)
    m = mask.flatten(1).float()
    n = m.sum(1).clamp_min(1)
    mx, my = x.sum(1) / n, y.sum(1) / n
    var = ((x - mx[:, None]) ** 2 * m).sum(1)
    s = ((x - mx[:, None]) * (y - my[:, None]) * m).sum(1) / var.clamp_min(1e-12)
    t = my - s * mx
    out = s.view(-1, 1, 1, 1) * target + t.view(-1, 1, 1, 1)
    return torch.where(mask, out, target).detach()


class DepthModule(L.LightningModule):
    """Trains `net` through its regime's stages (cream.regime_table): tensor loss, depth loss, transplant.

    The teacher, where a regime has one, is held outside the module's registered children: it is never
    trained, never in `state_dict()` (so never inside a student checkpoint) and always in eval mode.
    """

    regime = "base"
    # the test split is also scored median-scaled per image (metrics.json test_median_scaled), every regime:
    # the video regimes' depth may lack a metric scale, and the others are compared with them on that footing
    median_scored = True

    def __init__(
        self,
        *,
        net: nn.Module,
        depth_loss: nn.Module,
        optim: dict[str, Any],
        metric_kwargs: dict[str, Any],
        epochs: int,
        tensor_epochs: int = 0,
        tensor_loss_weight: float = 1.0,
        teacher: nn.Module | None = None,
        distil_weight: float = 1.0,
        distil_align: str = "none",
        stage_optims: list[dict[str, Any]] | None = None,
        channels_last: bool = True,
        averaging: str = "image",
        run_config: dict[str, Any] | None = None,
        teacher_tensors: Any = None,
        teacher_depth: Any = None,
    ) -> None:
        super().__init__()
        # Plain containers only, so checkpoints load with weights_only=True.
        self.save_hyperparameters({"regime": self.regime, "config": run_config or {}})
        self.net = net
        self.depth_loss = depth_loss
        self.tensor_loss = TensorLoss()
        self.optim_cfg = dict(optim)
        # Per stage: the recipe with that stage's own overrides (regime.stage1/stage2); each stage starts
        # a fresh optimiser and schedule, so stage 2 never inherits a spent learning rate.
        self.stage_optims = [{**self.optim_cfg, **(o or {})} for o in (stage_optims or [])]
        self.epochs, self.tensor_epochs = int(epochs), int(tensor_epochs)
        self.tensor_loss_weight = float(tensor_loss_weight)
        self.distil_weight, self.distil_align = float(distil_weight), distil_align
        self.channels_last = channels_last
        if teacher is not None:
            set_trainable(teacher.eval(), False)
        self.__dict__["teacher"] = teacher  # bypass nn.Module registration on purpose
        self.teacher_tensors = (
            teacher_tensors  # teacher.cache=true: a TeacherTensors (targets by frame index)
        )
        self.teacher_depth = teacher_depth  # the same for kd's targets, the teacher's depth
        self.val_metrics = DepthMetrics(**metric_kwargs, averaging=averaging)
        self.test_metrics = DepthMetrics(**metric_kwargs, averaging=averaging)
        # the video regimes' depth is up to scale where nothing gives it one: their test split is also scored
        # median-scaled per image (as the self-supervised literature reports), beside the metric scores
        self.median_test_metrics = (
            DepthMetrics(**metric_kwargs, averaging=averaging, median_scaling=True)
            if self.median_scored
            else None
        )
        self.median_scaled_test: dict[str, float] | None = None
        self.val_history: list[dict[str, float]] = []
        self._stage: str | None = None
        self._opt_stage = 0  # index of the stage the current optimiser was built for
        self.start_step = 0  # the optimiser step this fit started from (> 0 after a resume)

    # ----- stages -------------------------------------------------------------------------------
    @property
    def spec(self) -> RegimeSpec:
        return REGIMES[self.regime]

    @property
    def epoch_frames(self) -> EpochFrames:
        """The regime's stages and frames per epoch (the function the DataModule was built with)."""
        return EpochFrames(self.regime, self.epochs, self.tensor_epochs)

    def stages(self) -> list[tuple[str, int]]:
        """(stage name, epochs) in order, from the regime table."""
        return self.epoch_frames.stages()

    def frames_for(self, epoch: int) -> str:
        """Which training frames epoch `epoch` reads ("labelled" or "all"), from the regime table."""
        return self.epoch_frames(epoch)

    @property
    def total_epochs(self) -> int:
        return sum(n for _, n in self.stages())

    def stage_index(self, epoch: int) -> int:
        return self.epoch_frames.stage_index(epoch)

    def stage_at(self, epoch: int) -> str:
        return self.stages()[self.stage_index(epoch)][0]

    def optim_for(self, index: int) -> dict[str, Any]:
        """The optimiser settings of stage `index` (the recipe where no per-stage key is set)."""
        return self.stage_optims[index] if index < len(self.stage_optims) else self.optim_cfg

    def enter_stage(self, stage: str) -> None:
        """Called once when a stage starts (also again after a resume): freeze, unfreeze, transplant.

        A transplanting regime copies the teacher's solver in when its depth stage starts; the tensor stage
        leaves the solver untouched (Eq. 2 sends it no gradient). requires_grad is never toggled otherwise: a
        layer frozen when DDP wraps the model would never have its gradients synchronised after being freed.
        """
        if stage == "depth" and self.spec.transplant:
            transplant_solver(self.teacher, self.net, freeze=True)

    @property
    def stage(self) -> str:
        return self.stage_at(self.current_epoch)

    # ----- set-up -------------------------------------------------------------------------------
    def setup(self, stage: str) -> None:
        if self.channels_last:
            self.net.to(memory_format=torch.channels_last)

    def _teacher_ready(self) -> None:
        if self.teacher is not None:
            self.teacher.to(self.device)
            if self.channels_last:
                self.teacher.to(memory_format=torch.channels_last)
            self.teacher.eval()

    def on_fit_start(self) -> None:
        self._teacher_ready()
        counts = {"params/network": count_parameters(self.net)}
        if self.teacher is not None:
            counts["params/teacher"] = count_parameters(self.teacher)
        for logger in self.loggers:
            logger.log_hyperparams(counts)

    def on_train_start(self) -> None:
        self.start_step = self.global_step  # restored from the checkpoint by now

    def on_train_epoch_start(self) -> None:
        stage = self.stage
        index = self.stage_index(self.current_epoch)
        if index != self._opt_stage:  # a new stage: a fresh optimiser and schedule
            self._opt_stage = index
            self.trainer.strategy.setup_optimizers(self.trainer)
            log.info("stage %s: fresh optimiser, lr %g", stage, self.optim_for(index)["lr"])
        if stage != self._stage:
            self.enter_stage(stage)
            self._stage = stage
        if self.teacher is not None:
            self.teacher.eval()
        self.log("train/stage", float([s for s, _ in self.stages()].index(stage)), on_epoch=True)

    def _image(self, batch: dict) -> torch.Tensor:
        image = batch["image"]
        return image.contiguous(memory_format=torch.channels_last) if self.channels_last else image

    # ----- steps --------------------------------------------------------------------------------
    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.net(image)

    def _depth_loss(self, batch: dict) -> torch.Tensor:
        pred = self.net(self._image(batch)).float()
        return self.depth_loss(pred, batch["depth"], batch["valid"])

    def _tensor_loss(self, batch: dict) -> torch.Tensor:
        image = self._image(batch)
        feats = self.net.features(image).float()
        if self.teacher_tensors is not None:
            target = self.teacher_tensors(batch, feats.device)
        else:
            with torch.no_grad():
                target = self.teacher.features(image).float()
        if feats.shape != target.shape:
            raise CreamError(
                f"student penultimate tensor {tuple(feats.shape)} and teacher's {tuple(target.shape)} "
                "differ: "
                "the tensor loss needs the same channels and resolution"
            )
        return self.tensor_loss_weight * self.tensor_loss(feats, target)

    def _teacher_depth(self, batch: dict, image: torch.Tensor) -> torch.Tensor:
        if self.teacher_depth is not None:
            return self.teacher_depth(batch, image.device)
        with torch.no_grad():
            return self.teacher(image).float()

    def teacher_term(self, batch: dict, image: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
        """The depth loss of `pred` against the teacher's depth of `image` (the cache's, where teacher.cache),
        aligned per image for a relative teacher (distil_align=scale_shift): kd's and video_kd's."""
        target = self._teacher_depth(batch, image)
        if target.shape != pred.shape:
            target = F.interpolate(target, size=pred.shape[-2:], mode="bilinear", align_corners=False)
        if self.distil_align == "scale_shift":
            target = align_scale_shift(target, pred.detach())
        return self.depth_loss(pred, target, None)

    def _distil_loss(self, batch: dict) -> torch.Tensor:
        """kd: the depth loss against the teacher's depth on every frame (aligned per image for a relative
        teacher) plus the depth loss against the ground truth, which only labelled frames have."""
        image = self._image(batch)
        pred = self.net(image).float()
        teacher = self.teacher_term(batch, image, pred)
        truth = self.depth_loss(pred, batch["depth"], batch["valid"])  # zero where no frame has depth
        n = len(pred)
        self.log("train/distil_teacher_loss", teacher, on_step=False, on_epoch=True, batch_size=n)
        self.log("train/distil_truth_loss", truth, on_step=False, on_epoch=True, batch_size=n)
        return truth + self.distil_weight * teacher

    def stage_loss(self, stage: str, batch: dict) -> torch.Tensor:
        """The loss of training stage `stage` (tensor, depth, distil) on one batch: training_step's, and
        prune.py's fine-tunes."""
        step = {"tensor": self._tensor_loss, "depth": self._depth_loss, "distil": self._distil_loss}[stage]
        return step(batch)

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        stage = self.stage
        loss = self.stage_loss(stage, batch)
        if not torch.isfinite(loss):
            ids = batch.get("index")
            ids = ids.tolist() if torch.is_tensor(ids) else ids
            raise CreamError(
                f"non-finite {stage} loss ({loss.item()}) at epoch {self.current_epoch}, step "
                f"{self.global_step}, batch {batch_idx} (samples {ids}); "
                "lower optim.lr or check those samples"
            )
        self.log(f"train/{stage}_loss", loss, on_step=True, on_epoch=True, batch_size=len(batch["image"]))
        self.log(
            "train/loss", loss, on_step=True, on_epoch=True, prog_bar=True, batch_size=len(batch["image"])
        )
        self.log("train/lr", self.trainer.optimizers[0].param_groups[0]["lr"], on_step=True, on_epoch=False)
        return loss

    def _eval_step(self, batch: dict, metrics: DepthMetrics, prefix: str) -> torch.Tensor:
        """Score against the ground truth at its own resolution (a tensor, or a list when sizes vary)."""
        pred = self.net(self._image(batch)).float()
        loss = pred.new_zeros(())
        for p, g, v in split_by_gt(pred, batch):
            if p.shape[-2:] != g.shape[-2:]:  # the prediction is resized, never the ground truth
                p = F.interpolate(p, size=g.shape[-2:], mode="bilinear", align_corners=False)
            loss = loss + self.depth_loss(p, g, v) * len(p) / len(pred)
            metrics.update(p, g, v)
            if prefix == "test" and self.median_test_metrics is not None:
                self.median_test_metrics.update(p, g, v)
        self.log(f"{prefix}/loss", loss, on_epoch=True, sync_dist=True, batch_size=len(pred))
        return pred

    def validation_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        return self._eval_step(batch, self.val_metrics, "val")

    def test_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        return self._eval_step(batch, self.test_metrics, "test")

    def _log_metrics(self, metrics: DepthMetrics, prefix: str) -> dict[str, float]:
        values = {f"{prefix}/{k}": float(v) for k, v in metrics.compute().items()}
        metrics.reset()
        self.log_dict(values, prog_bar=False)  # already reduced across ranks by the metric
        return values

    def on_validation_epoch_end(self) -> None:
        values = self._log_metrics(self.val_metrics, "val")
        if not self.trainer.sanity_checking:
            self.val_history.append({"epoch": self.current_epoch, "stage": self.stage, **values})

    def on_test_start(self) -> None:
        self._teacher_ready()

    def on_test_epoch_end(self) -> None:
        self._log_metrics(self.test_metrics, "test")
        if self.median_test_metrics is not None:  # kept for metrics.json, not logged as test/*
            self.median_scaled_test = {k: float(v) for k, v in self.median_test_metrics.compute().items()}
            self.median_test_metrics.reset()

    def record(self) -> dict[str, Any]:
        """What the regime adds to metrics.json after the fit (and the test, where one ran)."""
        out: dict[str, Any] = {}
        if "distil" in self.spec.stages:
            out["distillation"] = {
                "target": "the teacher's depth on every training frame, plus the depth loss on labelled ones",
                "align": self.distil_align,
                "weight": self.distil_weight,
            }
        if self.median_scaled_test is not None:
            out["test_median_scaled"] = self.median_scaled_test
        return out

    # ----- optimiser and checkpoint state ---------------------------------------------------------
    def trained_parameters(self) -> Any:
        """What the optimiser trains: the network (the video regimes add their pose network)."""
        return self.net.parameters()

    def configure_optimizers(self) -> dict:
        """The optimiser of the current stage (`_opt_stage`); called again at each stage's first epoch."""
        cfg = self.optim_for(self._opt_stage)
        # All parameters: frozen ones have no gradient and Adam skips them, so unfreezing later just works.
        opt = torch.optim.Adam(self.trained_parameters(), lr=cfg["lr"], weight_decay=cfg["weight_decay"])
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg["lr_step_epochs"], gamma=cfg["lr_gamma"])
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["cream"] = {
            "val_history": self.val_history,
            "stage": self.stage,
            "optimizer_stage": self._opt_stage,
            "regime": self.regime,
        }

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        # Called before the optimisers are built on resume: rebuild the saved stage's optimiser so that its
        # state loads into the right one; the next epoch start switches if the saved stage has ended.
        saved = checkpoint.get("cream", {})
        self.val_history = list(saved.get("val_history", []))
        self._opt_stage = int(saved.get("optimizer_stage", 0))
