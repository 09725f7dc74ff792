"""The DataModule every dataset shares: loaders, caps and the evaluation crop come from the dataset config."""

from __future__ import annotations

from typing import Any

import lightning as L
from torch.utils.data import DataLoader, Dataset, default_collate

from cream.data.resumable import ResumableLoader, ResumableSampler
from cream.protocol import Protocol

SPLITS = ("train", "val", "test")
GT_SOURCE_KEYS = ("gt", "gt_source", "depth_source")  # how a dataset config may name its ground truth
NATIVE_KEYS = ("depth", "valid")  # evaluation ground truth stays at its native, possibly varying, size


def collate(samples: list[dict]) -> dict:
    """default_collate, except that ground truth of different sizes is kept as a list of tensors."""
    ragged = {
        k: [s[k] for s in samples]
        for k in NATIVE_KEYS
        if k in samples[0] and len({tuple(s[k].shape) for s in samples}) > 1
    }
    batch = default_collate([{k: v for k, v in s.items() if k not in ragged} for s in samples])
    return {**batch, **ragged}


class DepthDataModule(L.LightningDataModule):
    """Subclasses implement `make_dataset(split)`; batches are dicts (image, depth, valid, K, ...)."""

    def __init__(self, cfg: Any) -> None:
        super().__init__()
        self.cfg = cfg
        self.seed = 0  # the run's seed: the training order is a function of (seed, epoch)
        self.datasets: dict[str, Dataset] = {}

    def make_dataset(self, split: str) -> Dataset:
        raise NotImplementedError

    @property
    def val_split(self) -> str:
        """The split the validation images (which choose best-*.ckpt) come from: 'val', or 'test'."""
        return "val"

    def setup(self, stage: str | None = None) -> None:
        for split in SPLITS:
            if split not in self.datasets:
                self.datasets[split] = self.make_dataset(split)

    def source_protocol(self) -> dict[str, Any]:
        """What the dataset adds to the protocol (its ground-truth kind, layout, ...)."""
        return {}

    def protocol(self, split: str = "test", **settings: Any) -> Protocol:
        """How `split` of this dataset is scored; settings: averaging, images, flip_tta, gt_source, ..."""
        c = self.cfg
        return Protocol(
            dataset=str(c.name),
            min_depth=float(c.min_depth),
            max_depth=float(c.max_depth),
            crop=tuple(c.crop) if c.crop is not None else None,
            crop_fractional=bool(c.crop_fractional),
            split=split,
            input_size=(int(c.height), int(c.width)),
            gt_source=next((c.get(k) for k in GT_SOURCE_KEYS if c.get(k) is not None), None),
            source=self.source_protocol(),
            **settings,
        )

    @property
    def metric_kwargs(self) -> dict[str, Any]:
        """Caps and crop of this dataset's evaluation protocol (for DepthMetrics)."""
        return self.protocol().metric_kwargs

    def _loader(self, split: str, train: bool) -> DataLoader:
        workers = int(self.cfg.num_workers)
        kwargs = {"num_workers": workers, "persistent_workers": workers > 0, "collate_fn": collate}
        if not train:
            return DataLoader(self.datasets[split], batch_size=int(self.cfg.eval_batch_size), **kwargs)
        sampler = ResumableSampler(self.datasets[split], seed=self.seed)
        return ResumableLoader(
            self.datasets[split],
            batch_size=int(self.cfg.batch_size),
            sampler=sampler,
            drop_last=True,
            progress=self._progress,
            **kwargs,
        )

    def _progress(self) -> tuple[int, int]:
        """(epoch, batches finished in it) as the trainer counts them, for mid-epoch resumption."""
        trainer = self.trainer
        if trainer is None:
            return 0, 0
        return trainer.current_epoch, trainer.fit_loop.epoch_loop.batch_progress.current.processed

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)
