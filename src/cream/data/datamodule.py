"""The DataModule every dataset shares: loaders, caps and the evaluation crop come from the dataset config."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import lightning as L
from torch.utils.data import DataLoader, Dataset, default_collate

from cream.data.readers import pixel_cap
from cream.data.resumable import ResumableLoader, ResumableSampler
from cream.data.unlabelled import TrainingFrames, labelled_count, read_unlabelled, unlabelled_K
from cream.data.windows import VideoFrames
from cream.protocol import Protocol
from cream.settings.ranges import SPLITS

log = logging.getLogger(__name__)

GT_SOURCE_KEYS = ("gt", "gt_source", "depth_source")  # how a dataset config may name its ground truth
NATIVE_KEYS = ("depth", "valid")  # evaluation ground truth stays at its native, possibly varying, size


def say_rounded_fraction(fraction: float, labelled: int, frames: int, unit: int) -> None:
    """One warning where dataset.labelled_fraction labels another number of frames than it says: the labelled
    part is whole units (the synthetic world's scenes), at least one (1e-9 once labelled a quarter unsaid)."""
    if fraction >= 1 or not frames or labelled == round(fraction * frames):
        return
    whole = f"whole scenes of {unit} frames, at least one" if unit > 1 else "at least one frame"
    log.warning(
        "dataset.labelled_fraction=%g labels %d of the %d training frames, a fraction of %.3g (%s); "
        "metrics.json records the real count (frames.labelled)",
        fraction, labelled, frames, labelled / frames, whole,
    )  # fmt: skip


def labelled_only(epoch: int) -> str:
    """Every epoch reads the labelled frames (a regime module's frames_for replaces this)."""
    return "labelled"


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

    def __init__(
        self,
        cfg: Any,
        *,
        seed: int = 0,
        frames_for: Callable[[int], str] = labelled_only,
        reveal_labels: bool = False,
        steps_per_epoch: int | None = None,
        windows: tuple[int, ...] | None = None,
        given_poses: bool = False,
    ) -> None:
        """`cfg`: the dataset's settings. From the run (train.py, from the regime table): the seed (the
        training order is a function of (seed, epoch)), which frames ("labelled" or "all") epoch e reads
        (picklable: DDP spawn pickles the module), whether the hidden labels are used (r_all), and a fixed
        number of steps per epoch (compute matching); the video regimes' window offsets
        (regime.video.offsets: each target frame comes with its source frames, cream.data.windows) and
        whether their poses are read."""
        super().__init__()
        self.cfg = cfg
        self.seed = int(seed)
        self.datasets: dict[str, Dataset] = {}
        self.frames_for = frames_for
        self.reveal_labels = reveal_labels
        self.steps_per_epoch = steps_per_epoch
        self.windows = tuple(windows) if windows else None
        self.given_poses = given_poses  # regime.video.poses=given: every window must have its poses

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
        train = self.datasets["train"]
        if self.has_unlabelled and not isinstance(train, TrainingFrames):
            c = self.cfg
            extra = None
            if c.get("unlabelled"):
                size, step = (int(c.height), int(c.width)), int(c.unlabelled_step)
                extra = read_unlabelled(
                    c.unlabelled, *size, step, pixel_cap(c), topic=c.get("unlabelled_topic"),
                    rectify=c.get("unlabelled_intrinsics") is None,
                )  # fmt: skip
            fraction = float(c.get("labelled_fraction", 1.0))
            labelled = labelled_count(len(train), fraction, self.label_unit())
            say_rounded_fraction(fraction, labelled, len(train), self.label_unit())
            self.datasets["train"] = TrainingFrames(
                train, labelled=labelled, extra=extra, reveal=self.reveal_labels
            )
        train = self.datasets["train"]
        if self.windows and not isinstance(train, VideoFrames):
            if not isinstance(train, TrainingFrames):  # every frame labelled
                train = TrainingFrames(train, labelled=len(train), extra=None)
            c = self.cfg
            extra_K = None  # dataset.unlabelled's camera (given, or a bag's): then one more sequence
            if c.get("unlabelled") and train.extra is not None:
                given = c.get("unlabelled_intrinsics")
                extra_K = unlabelled_K(
                    c.unlabelled, None if given is None else list(given), int(c.height), int(c.width),
                    topic=c.get("unlabelled_topic"),
                )  # fmt: skip
            self.datasets["train"] = VideoFrames(
                train, offsets=self.windows, given_poses=self.given_poses, extra_K=extra_K
            )

    @property
    def has_unlabelled(self) -> bool:
        """Training frames without depth: part of the split unlabelled, or extra frames."""
        return float(self.cfg.get("labelled_fraction", 1.0)) < 1 or bool(self.cfg.get("unlabelled"))

    def label_unit(self) -> int:
        """Frames per labelled unit: a split's labelled part is whole units (the synthetic world: scenes)."""
        return 1

    def frame_counts(self) -> dict[str, int]:
        """Training frames with and without depth (metrics.json, the report's label-efficiency curve)."""
        train = self.datasets["train"]
        if not isinstance(train, TrainingFrames):
            return {"labelled": len(train), "unlabelled": 0}
        counts = {"labelled": train.n_labelled, "unlabelled": len(train) - train.n_labelled}
        return counts | ({"windows": train.n_windows} if isinstance(train, VideoFrames) else {})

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

    def _loader(self, split: str, train: bool, frames_for: Callable[[int], str] | None = None) -> DataLoader:
        workers = int(self.cfg.num_workers)
        kwargs = {"num_workers": workers, "persistent_workers": workers > 0, "collate_fn": collate}
        if not train:
            return DataLoader(self.datasets[split], batch_size=int(self.cfg.eval_batch_size), **kwargs)
        data = self.datasets[split]
        pool = None
        if isinstance(data, TrainingFrames):
            frames = frames_for or self.frames_for
            pool = lambda: data.pool(frames(self._progress()[0]))  # noqa: E731
        steps = self.steps_per_epoch
        sampler = ResumableSampler(
            data,
            seed=self.seed,
            pool=pool,
            samples=steps * int(self.cfg.batch_size) if steps else None,
            epoch=lambda: self._progress()[0],
        )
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

    def labelled_train_dataloader(self) -> DataLoader:
        """The training loader over the labelled frames alone, whatever the regime reads (the median depth
        train.py starts the solver's bias at)."""
        return self._loader("train", True, frames_for=labelled_only)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)
