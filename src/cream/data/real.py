"""What the real datasets share: an inventory of a split, a Dataset over it, and the DataModule.

A dataset is a `Source`: `inventory(split)` lists the frames of a split (and what is missing, unpaired or
without ground truth), `load(record)` decodes one frame at its native resolution, in metres. Everything else
(augmentation, tensors, corrupt-sample handling, error policy) is here, once.
"""

from __future__ import annotations

import logging
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from cream.data.datamodule import DepthDataModule
from cream.data.readers import SampleError
from cream.data.transforms import AugmentSpec, Frame, eval_transform, train_transform
from cream.errors import CreamError
from cream.protocol import in_caps
from cream.settings.nodes import to_dict

log = logging.getLogger(__name__)
SHOW = 3  # paths named in a message


@dataclass
class Record:
    """One frame of a split: `key` names it in messages (a path, or `file.mat[i]`)."""

    key: str
    rgb: Any  # a path, or an index into a container file
    depth: Any
    _: KW_ONLY  # the fields below take keywords
    meta: dict = field(default_factory=dict)


@dataclass
class Inventory:
    split: str
    records: list[Record]
    missing: list[str] = field(default_factory=list)  # files a list names that do not exist
    _: KW_ONLY  # the fields below take keywords
    unpaired: list[str] = field(default_factory=list)  # images without depth (or depth without image)
    no_gt: list[str] = field(default_factory=list)  # frames without ground truth: skipped, reported
    source: str = ""  # what the split was read from (list file, folder, .mat)


def first(paths: list[str]) -> str:
    more = f", ... (+{len(paths) - SHOW})" if len(paths) > SHOW else ""
    return ", ".join(paths[:SHOW]) + more


class Source:
    """Base of the dataset readers; `cfg` is the plain-dict dataset config."""

    name = ""

    def __init__(self, cfg: dict) -> None:
        self.cfg = cfg

    def inventory(self, split: str) -> Inventory:
        raise NotImplementedError

    def load(self, record: Record) -> Frame:
        raise NotImplementedError

    def protocol(self) -> dict[str, Any]:
        """What the dataset adds to the evaluation protocol (cream.protocol.Protocol.source): its
        ground-truth kind and the like; the caps and the crop are the protocol's own."""
        return {}


class FrameDataset(Dataset):
    """cream samples (image, depth, valid, K, pose, index, path) from a Source's records."""

    def __init__(self, source: Source, records: list[Record], train: bool) -> None:
        c = source.cfg
        self.source, self.records, self.train = source, records, train
        self.height, self.width = int(c["height"]), int(c["width"])
        self.min_depth, self.max_depth = float(c["min_depth"]), float(c["max_depth"])
        aug = dict(c.get("augment") or {})
        if aug.pop("enabled", True):
            self.spec = AugmentSpec(
                **{**aug, "scale": tuple(aug.get("scale", (1.0, 1.15)))}, hflip=bool(c["hflip"])
            )
        else:  # deterministic: the whole frame resized to (height, width)
            self.spec = AugmentSpec(
                scale=(1.0, 1.0),
                hflip=False,
                rotate_deg=0.0,
                brightness=0.0,
                contrast=0.0,
                saturation=0.0,
                gamma=0.0,
            )
        self.skip_corrupt = bool(c.get("skip_corrupt", False)) and train
        self.skipped = 0

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, i: int) -> dict:
        for attempt in range(len(self.records)):
            j = (i + attempt) % len(self.records)
            try:
                return self.sample(j)
            except CreamError as err:
                if not self.skip_corrupt:
                    raise SampleError(str(err)) from None
                self.skipped += 1  # per process: each loader worker counts its own
                log.warning("skipped corrupt sample (%d so far in this process): %s", self.skipped, err)
        raise SampleError(f"{self.source.name}: every sample of the split is corrupt")

    # ----- a sequence of frames (the video regimes' windows, cream.data.windows) --------------------------
    def scenes(self) -> np.ndarray:
        """The sequence of each record (records of a sequence are consecutive, in time order)."""
        names = [r.meta.get("sequence") for r in self.records]
        if any(n is None for n in names):
            raise CreamError(f"dataset '{self.source.name}' does not record which sequence a frame is of")
        ids = {n: k for k, n in enumerate(dict.fromkeys(names))}
        return np.array([ids[n] for n in names], np.int64)

    def frame_numbers(self) -> np.ndarray | None:
        """Each record's frame number in its sequence (KITTI: the drive's frame); None where the records do
        not say (they are then their sequence's frames in order: cream.data.windows counts them)."""
        if not self.records or any("number" not in r.meta for r in self.records):
            return None
        return np.array([int(r.meta["number"]) for r in self.records], np.int64)

    @property
    def poses(self) -> np.ndarray:
        """Camera-to-world poses (N, 4, 4) of the records (NaN where the dataset has none)."""
        nan = np.full((4, 4), np.nan)
        return np.stack([np.asarray(r.meta.get("pose", nan), np.float64) for r in self.records])

    def window(self, indices: list[int]) -> list[dict]:
        """Records `indices` (a video window: the target, then its sources) as samples seen one way: in
        training one draw of the augmentation (zoom, crop, flip, roll, colour) for all of them, so their
        intrinsics agree and the photometric loss compares like with like; each sample's pose is its view's
        (flip and roll applied; NaN where the dataset has none)."""
        seed = int(torch.randint(0, 2**62, (1,))) if self.train else None
        return [self.sample(j, seed, pose=True) for j in indices]

    def sample(self, i: int, seed: int | None = None, *, pose: bool = False) -> dict:
        """Record i as a cream sample; in training augmented at random (`seed`: one given draw). `pose`: it
        carries the record's camera-to-world pose as the view sees it (NaN where the dataset has none)."""
        record = self.records[i]
        frame = self.source.load(record)
        if pose and frame.pose is None:
            frame.pose = np.asarray(record.meta.get("pose", np.full((4, 4), np.nan)), np.float64).copy()
        if self.train:
            # torch's generator is seeded per loader worker (seed_everything(workers=True)): reproducible,
            # and different for every sample and epoch.
            seed = int(torch.randint(0, 2**62, (1,))) if seed is None else seed
            frame = train_transform(frame, self.height, self.width, self.spec, np.random.default_rng(seed))
        else:
            frame = eval_transform(frame, self.height, self.width)
        return self.to_tensors(frame, i, record.key)

    def to_tensors(self, f: Frame, index: int, key: str) -> dict:
        # numpy, not torch: tiny elementwise torch ops pay for their thread pool in every loader process
        depth = np.ascontiguousarray(f.depth, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            valid = in_caps(depth, self.min_depth, self.max_depth)
        out = {
            "image": torch.from_numpy(np.ascontiguousarray(f.rgb.transpose(2, 0, 1), dtype=np.float32)),
            "depth": torch.from_numpy(np.where(valid, depth, np.float32(0)))[None],
            "valid": torch.from_numpy(valid)[None],
            "index": index,
            "path": key,
        }
        if f.K is not None:
            out["K"] = torch.from_numpy(f.K.astype(np.float32))
        if f.pose is not None:
            out["pose"] = torch.from_numpy(f.pose.astype(np.float32))
        return out


def checked_records(inv: Inventory, name: str, skip_missing: bool) -> list[Record]:
    """The records to use, after the error policy: missing files stop the run unless skipping is on."""
    if inv.missing:
        count = f"{len(inv.missing)} listed file(s) missing"
        msg = f"{name} {inv.split}: {count} (from {inv.source}): {first(inv.missing)}"
        if not skip_missing:
            raise CreamError(
                msg + "; fix dataset.root or the list, or set dataset.skip_corrupt=true to skip them"
            )
        log.warning("%s; skipped (dataset.skip_corrupt=true)", msg)
    if inv.unpaired:
        log.info(
            "%s %s: %d image(s) without a matching depth map: %s",
            name,
            inv.split,
            len(inv.unpaired),
            first(inv.unpaired),
        )
    if inv.no_gt:
        log.warning(
            "%s %s: %d frame(s) have no ground truth and are skipped: %s",
            name,
            inv.split,
            len(inv.no_gt),
            first(inv.no_gt),
        )
    if not inv.records:
        raise CreamError(f"{name} {inv.split} split is empty (read from {inv.source})")
    return inv.records


class RealDataModule(DepthDataModule):
    """A DepthDataModule over a Source; subclasses only name their Source class."""

    source_cls: type[Source] = Source

    def __init__(self, cfg: Any, **run: Any) -> None:
        super().__init__(cfg, **run)
        self.source = self.source_cls(to_dict(cfg))  # plain containers

    def source_protocol(self) -> dict[str, Any]:
        return self.source.protocol()

    def make_dataset(self, split: str) -> Dataset:
        c = self.source.cfg
        inv = self.source.inventory(split)
        records = checked_records(inv, self.source.name, bool(c.get("skip_corrupt", False)))
        limit = (c.get("limit") or {}).get(split)
        records = records[: int(limit)] if limit else records
        gt = self.source_protocol().get("gt", "")
        log.info(
            "%s %s: %d frames from %s (ground truth: %s)",
            self.source.name,
            split,
            len(records),
            inv.source,
            gt,
        )
        return FrameDataset(self.source, records, train=split == "train")
