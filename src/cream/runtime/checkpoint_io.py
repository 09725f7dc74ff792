"""Lightning's checkpoint plugin for train.py: atomic writes and weights-only reads of its checkpoints."""

from __future__ import annotations

from typing import Any

from lightning.pytorch.plugins.io import TorchCheckpointIO

from cream.io import atomic_torch_save, safe_load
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
