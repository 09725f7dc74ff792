"""The DataModule every dataset shares: loaders, caps and the evaluation crop come from the dataset config."""

from __future__ import annotations

from typing import Any

import lightning as L
from torch.utils.data import DataLoader, Dataset

SPLITS = ("train", "val", "test")


class DepthDataModule(L.LightningDataModule):
    """Subclasses implement `make_dataset(split)`; batches are dicts (image, depth, valid, K, ...)."""

    def __init__(self, cfg: Any) -> None:
        super().__init__()
        self.cfg = cfg
        self.datasets: dict[str, Dataset] = {}

    def make_dataset(self, split: str) -> Dataset:
        raise NotImplementedError

    def setup(self, stage: str | None = None) -> None:
        for split in SPLITS:
            if split not in self.datasets:
                self.datasets[split] = self.make_dataset(split)

    @property
    def metric_kwargs(self) -> dict[str, Any]:
        """Caps and crop of this dataset's evaluation protocol (for DepthMetrics)."""
        crop = self.cfg.crop
        return {
            "min_depth": float(self.cfg.min_depth),
            "max_depth": float(self.cfg.max_depth),
            "crop": tuple(crop) if crop is not None else None,
            "crop_fractional": bool(self.cfg.crop_fractional),
        }

    def _loader(self, split: str, train: bool) -> DataLoader:
        workers = int(self.cfg.num_workers)
        return DataLoader(
            self.datasets[split],
            batch_size=int(self.cfg.batch_size if train else self.cfg.eval_batch_size),
            shuffle=train,
            drop_last=train,
            num_workers=workers,
            persistent_workers=workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)
