"""DataModule over the embedded synthetic RGB-D world (rendered once, cached under the data folder)."""

from __future__ import annotations

from torch.utils.data import Dataset, Subset

from cream.data.datamodule import DepthDataModule
from cream.data.synthetic import SyntheticDepthDataset, WorldSpec, load_split


def world_spec(cfg) -> WorldSpec:
    return WorldSpec(
        seed=int(cfg.seed),
        height=int(cfg.height),
        width=int(cfg.width),
        hfov_deg=float(cfg.hfov_deg),
        frames_per_scene=int(cfg.frames_per_scene),
        scenes=tuple((k, int(v)) for k, v in cfg.scenes.items()),
        rgb_noise=float(cfg.rgb_noise),
        depth_noise=float(cfg.depth_noise),
        fps=float(cfg.fps),
    )


class SyntheticDataModule(DepthDataModule):
    def prepare_data(self) -> None:
        # Rank 0 renders and caches; the other ranks then load the cache in setup().
        if self.datasets:
            return
        spec = world_spec(self.cfg)
        for split in (self.train_split, "val", "test"):
            load_split(self.cfg.root, spec, split)

    @property
    def train_split(self) -> str:
        """The scenes training reads: `train`, or another split of `scenes` (a teacher's larger pool)."""
        return str(self.cfg.get("train_split") or "train")

    def label_unit(self) -> int:
        return int(self.cfg.frames_per_scene)  # whole scenes are labelled, or not

    def make_dataset(self, split: str) -> Dataset:
        source = self.train_split if split == "train" else split
        arrays = load_split(self.cfg.root, world_spec(self.cfg), source)
        ds = SyntheticDepthDataset(
            arrays,
            min_depth=float(self.cfg.min_depth),
            max_depth=float(self.cfg.max_depth),
            hflip=bool(self.cfg.hflip) and split == "train",
            seed=int(self.cfg.seed),
        )
        limit = self.cfg.limit.get(split) if self.cfg.limit else None
        return Subset(ds, range(min(int(limit), len(ds)))) if limit else ds
