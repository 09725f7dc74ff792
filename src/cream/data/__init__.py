"""Datasets and their DataModules, chosen by `dataset.name`."""

from __future__ import annotations

from typing import Any

from cream.data.datamodule import DepthDataModule
from cream.errors import CreamError


def datamodule_classes() -> dict[str, type[DepthDataModule]]:
    from cream.data.folder import FolderDataModule
    from cream.data.kitti import KittiDataModule
    from cream.data.nyu import NyuDataModule
    from cream.data.synthetic_module import SyntheticDataModule
    from cream.data.tum import TumDataModule

    return {
        "synthetic": SyntheticDataModule,
        "nyu": NyuDataModule,
        "kitti": KittiDataModule,
        "tum": TumDataModule,
        "folder": FolderDataModule,
    }


def build_datamodule(cfg, **run: Any) -> DepthDataModule:
    """The DataModule of the dataset settings `cfg`; `run`: DepthDataModule's keywords (seed, frames_for,
    reveal_labels, steps_per_epoch)."""
    modules = datamodule_classes()
    if cfg.name not in modules:
        raise CreamError(f"unknown dataset '{cfg.name}' (valid: {', '.join(modules)})")
    return modules[cfg.name](cfg, **run)
