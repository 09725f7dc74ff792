"""Datasets and their DataModules, chosen by `dataset.name`."""

from __future__ import annotations

import functools
from typing import Any

from cream.data.datamodule import DepthDataModule
from cream.registry import Registry


@functools.cache
def datamodule_classes() -> Registry[type[DepthDataModule]]:
    """dataset.name -> its DataModule (imported on first use: NYU's readers bring h5py and scipy)."""
    from cream.data.bag_source import BagDataModule
    from cream.data.folder import FolderDataModule
    from cream.data.kitti import KittiDataModule
    from cream.data.nyu import NyuDataModule
    from cream.data.synthetic_module import SyntheticDataModule
    from cream.data.tum import TumDataModule

    return Registry(
        "dataset",
        {
            "synthetic": SyntheticDataModule,
            "nyu": NyuDataModule,
            "kitti": KittiDataModule,
            "tum": TumDataModule,
            "folder": FolderDataModule,
            "bag": BagDataModule,
        },
    )


def build_datamodule(cfg, **run: Any) -> DepthDataModule:
    """The DataModule of the dataset settings `cfg`; `run`: DepthDataModule's keywords (seed, frames_for,
    reveal_labels, steps_per_epoch)."""
    return datamodule_classes().lookup(cfg.name)(cfg, **run)


__all__ = [
    "DepthDataModule",
    "build_datamodule",
    "datamodule_classes",
    # the modules other packages may import (cream.data.<module>); any other module is the package's own
    "bag",
    "bag_decode",
    "bag_poses",
    "bag_source",
    "check",
    "datamodule",
    "kitti",
    "pairing",
    "readers",
    "real",
    "rigid",
    "synthetic",
    "transforms",
    "tum",
    "unlabelled",
    "windows",
]
