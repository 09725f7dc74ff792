"""check_data.py's settings: the dataset node typed and checked, and what the report reads and writes."""

from __future__ import annotations

from dataclasses import dataclass

from omegaconf import DictConfig

from cream.settings.composed import validate_dataset
from cream.settings.nodes import FrozenNode, frozen


@dataclass(frozen=True, kw_only=True)
class DataCheckSettings:
    dataset: FrozenNode  # the typed dataset node, frozen
    output_dir: str
    splits: tuple[str, ...]
    stats_frames: int  # frames per split whose statistics are read
    preview: int  # frames per split in its preview grid
    dump: int | None  # a sample written as it is on disk (its index), or none
    dump_split: str


def data_check_settings(cfg: DictConfig) -> DataCheckSettings:
    return DataCheckSettings(
        dataset=frozen(validate_dataset(cfg)),
        output_dir=str(cfg.paths.output_dir),
        splits=tuple(cfg.splits),
        stats_frames=int(cfg.stats_frames),
        preview=int(cfg.preview),
        dump=int(cfg.dump) if cfg.dump is not None else None,
        dump_split=str(cfg.dump_split),
    )
