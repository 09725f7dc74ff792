"""Lightning callbacks and plugins of cream: depth panels and atomic checkpoint writing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.loggers import WandbLogger
from lightning.pytorch.plugins.io import TorchCheckpointIO

from cream.figures.colour import depth_panel, encode_png
from cream.io import atomic_torch_save, atomic_write_bytes, safe_load
from cream.runtime.checkpoint import check_state_dict


class AtomicCheckpointIO(TorchCheckpointIO):
    """Checkpoints go to a temporary file and are renamed into place, so a kill never leaves half a file;
    loading is weights-only, so a checkpoint can never run code."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options: Any | None = None) -> None:
        atomic_torch_save(checkpoint, path)

    def load_checkpoint(
        self, path, map_location: Any | None = None, weights_only: bool | None = None
    ) -> dict:
        checkpoint = safe_load(path, what="checkpoint")
        if "state_dict" in checkpoint:  # Lightning loads it into the module
            check_state_dict(checkpoint["state_dict"], path)
        else:  # ddp_spawn hands the weights back to the main process as a bare state_dict
            check_state_dict(checkpoint, path, key="its weights")
        return checkpoint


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
