"""Lightning callbacks of cream: depth panels, throughput in the log, the student's export at the end of
training (the atomic checkpoint plugin is cream.runtime.checkpoint_io's)."""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.loggers import WandbLogger

from cream.colour import depth_panel, encode_png
from cream.export.onnx_export import ExportInfo
from cream.export.pipeline import export_all
from cream.export.profiles import check_profile, check_resolutions, load_profile
from cream.io import atomic_write_bytes
from cream.regime_table import is_teacher
from cream.runtime.checkpoint import resolve_student

log = logging.getLogger(__name__)


class DepthPanels(L.Callback):
    """After each validation: RGB | ground truth | prediction for the first images, as PNG and to W&B."""

    def __init__(self, num_images: int = 4, every_n_epochs: int = 1) -> None:
        self.num_images, self.every_n_epochs = num_images, every_n_epochs
        self._batch: dict | None = None

    def on_validation_batch_end(
        self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0
    ) -> None:
        if batch_idx == 0 and trainer.is_global_zero and outputs is not None:
            n = self.num_images
            self._batch = {
                "image": batch["image"][:n].float().cpu(),
                "depth": batch["depth"][:n].cpu(),
                "valid": batch["valid"][:n].cpu(),
                "pred": outputs[:n].detach().float().cpu(),
            }

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if self._batch is None or trainer.sanity_checking or trainer.current_epoch % self.every_n_epochs:
            return
        b, self._batch = self._batch, None
        panel = depth_panel(b["image"], b["depth"], b["pred"], b["valid"])
        out = Path(trainer.default_root_dir) / "panels" / f"epoch{trainer.current_epoch:03d}.png"
        atomic_write_bytes(out, encode_png(panel))
        for logger in trainer.loggers:
            if isinstance(logger, WandbLogger):
                logger.log_image("val/depth_panels", [panel], caption=["RGB | ground truth | prediction (m)"])


class ThroughputLog(L.Callback):
    """Training images/s and an ETA in the log every `every_s` seconds (the first after `first_s`), where
    stdout is not a terminal and so shows no progress bar (CI, nohup, SLURM); `always`: on a terminal too."""

    def __init__(self, every_s: float = 30.0, first_s: float = 15.0, always: bool = False) -> None:
        self.every_s, self.first_s, self.always = float(every_s), float(first_s), bool(always)
        self._t0 = self._last = self._start = self._busy = 0.0
        self._images = self._steps = 0

    def on_train_start(self, trainer, pl_module) -> None:
        self._t0 = time.perf_counter()
        self._last, self._images, self._steps = self._t0 - self.every_s + self.first_s, 0, 0
        self._busy = 0.0  # seconds spent in training batches (validation and saving excluded)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        self._start = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        now = time.perf_counter()
        self._busy += now - self._start
        self._images += len(batch["image"])
        self._steps += 1
        if now - self._last < self.every_s or not trainer.is_global_zero:
            return
        if sys.stdout.isatty() and not self.always:  # the progress bar shows it
            return
        self._last = now
        per_epoch = trainer.num_training_batches
        total = per_epoch * trainer.max_epochs if trainer.max_epochs and per_epoch != float("inf") else None
        done = trainer.current_epoch * per_epoch + batch_idx + 1 if total else None
        wall = now - self._t0
        eta = ""
        if total:
            left = (total - done) * wall / max(self._steps, 1)  # wall per step so far: validation included
            eta = f", ETA {int(left // 60)}:{int(left % 60):02d} (step {done}/{total})"
        log.info(
            "epoch %d/%d: %.1f images/s training (%.1f counting validation and saving)%s",
            trainer.current_epoch + 1, trainer.max_epochs, self._images / max(self._busy, 1e-9),
            self._images / max(wall, 1e-9), eta,
        )  # fmt: skip


class ExportOnTrainEnd(L.Callback):
    """Export the trained student (never a teacher run) for one hardware profile, cheaply.

    Args:
        hardware: a profile: train.py's `hardware` node, or a name in conf/hardware/ (tx2, xavier_nx, ...).
        resolutions: [[H, W], ...] to export; None = the profile's resolutions.
        parity_tol: ONNX Runtime vs PyTorch tolerance in metres; None skips the parity run.
        bundle: also write the profile's trtexec timing bundle (run.sh + parser) beside the ONNX files.
    """

    def __init__(
        self,
        *,
        hardware: Any = "tx2",
        resolutions: list[list[int]] | None = None,
        parity_tol: float | None = 1e-4,
        bundle: bool = True,
    ) -> None:
        self.profile = load_profile(hardware)  # a bad profile fails before training, not after
        check_profile(self.profile)
        if resolutions is not None:
            check_resolutions(resolutions)
        self.resolutions, self.parity_tol, self.bundle = resolutions, parity_tol, bundle
        self.result: dict | None = None

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        regime = pl_module.hparams.get("regime", "?") if hasattr(pl_module, "hparams") else "?"
        if not trainer.is_global_zero or is_teacher(regime) or trainer.sanity_checking:
            return
        started = time.time()
        best = getattr(trainer.checkpoint_callback, "best_model_path", "") or None
        if best:
            net, info, dataset = resolve_student(best, "")
        else:  # no checkpoint callback: the weights in memory
            data = (pl_module.hparams.get("config") or {}).get("dataset", {})
            net = pl_module.net
            info = ExportInfo(
                regime=regime,
                dataset=data.get("name"),
                min_depth=data.get("min_depth"),
                max_depth=data.get("max_depth"),
            )
        out = Path(trainer.default_root_dir) / "export" / self.profile.name
        self.result = export_all(
            net,
            profile=self.profile,
            out_dir=out,
            info=info,
            resolutions=self.resolutions,
            parity_tol=self.parity_tol,
            bundle=self.bundle,
        )
        log.info("exported the student for %s to %s in %.1f s", self.profile.name, out, time.time() - started)
