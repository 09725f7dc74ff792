"""Datasets and their DataModules, chosen by `dataset.name`."""

from __future__ import annotations

from cream.data.base import DepthDataModule
from cream.errors import CreamError


def build_datamodule(cfg) -> DepthDataModule:
    from cream.data.synthetic_module import SyntheticDataModule

    modules = {"synthetic": SyntheticDataModule}
    if cfg.name not in modules:
        raise CreamError(f"unknown dataset '{cfg.name}' (valid: {', '.join(modules)})")
    return modules[cfg.name](cfg)
