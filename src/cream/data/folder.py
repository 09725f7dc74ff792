"""Bring your own data: RGB and depth files paired by name (or by a list file), scale and caps from config."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cream.data.readers import (
    DEPTH_EXTS,
    IMAGE_EXTS,
    check_same_size,
    list_error,
    pixel_cap,
    read_depth,
    read_rgb,
    require_root,
    text_lines,
)
from cream.data.real import Inventory, RealDataModule, Record, Source
from cream.data.transforms import Frame, intrinsics_matrix
from cream.errors import CreamError

LAYOUT = (
    "<split>/rgb/<name>.png|jpg with <split>/depth/<name>.png|tif|npy, or list files of '<rgb> <depth>' lines"
)


class FolderSource(Source):
    name = "folder"

    def __init__(self, cfg: dict) -> None:
        super().__init__(cfg)
        self.root = Path(cfg["root"])

    def protocol(self) -> dict[str, Any]:
        gt = f"depth files / {self.cfg['depth_scale']:g}, invalid value {self.cfg['invalid_value']}"
        return {**super().protocol(), "gt": gt}

    def _by_name(self, folder: Path, split: str) -> Inventory:
        rgb_dir, depth_dir = folder / self.cfg["rgb_dir"], folder / self.cfg["depth_dir"]
        for d in (rgb_dir, depth_dir):
            if not d.is_dir():
                raise CreamError(f"folder dataset: {d} not found (expected {LAYOUT})")
        images = sorted(p for p in rgb_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS)
        depths = {p.stem: p for p in sorted(depth_dir.iterdir()) if p.suffix.lower() in DEPTH_EXTS}
        records, unpaired = [], []
        for rgb in images:
            depth = depths.pop(rgb.stem, None)
            if depth is None:
                unpaired.append(str(rgb))
            else:
                records.append(Record(str(rgb), str(rgb), str(depth)))
        unpaired += [str(p) for p in depths.values()]  # depth maps without an image
        return Inventory(split, records, unpaired=unpaired, source=str(folder))

    def _by_list(self, path: Path, split: str) -> Inventory:
        records, missing = [], []
        for number, fields in text_lines(path):
            if len(fields) != 2:
                raise list_error(path, number, f"{len(fields)} fields", "rgb/0001.png depth/0001.png")
            rgb, depth = (self.root / f for f in fields)
            gone = [str(p) for p in (rgb, depth) if not p.is_file()]
            missing += gone
            if not gone:
                records.append(Record(str(rgb), str(rgb), str(depth)))
        return Inventory(split, records, missing=missing, source=str(path))

    def inventory(self, split: str) -> Inventory:
        require_root(self.root, "folder", LAYOUT)
        name = (self.cfg["splits"] or {}).get(split)
        if not name:
            raise CreamError(f"dataset.splits.{split} is not set: name the {split} sub-folder or list file")
        path = self.root / name
        if path.is_dir():
            return self._by_name(path, split)
        if path.is_file():
            return self._by_list(path, split)
        raise CreamError(f"folder dataset {split} split not found: {path} (expected {LAYOUT})")

    def load(self, record: Record) -> Frame:
        cap = pixel_cap(self.cfg)
        rgb = read_rgb(record.rgb, cap)
        invalid = self.cfg["invalid_value"]
        depth = read_depth(
            record.depth, float(self.cfg["depth_scale"]), None if invalid is None else float(invalid), cap
        )
        check_same_size(rgb, depth, record.rgb, record.depth)
        K = intrinsics_matrix(*self.cfg["intrinsics"]) if self.cfg["intrinsics"] else None
        return Frame(rgb, depth, K)


class FolderDataModule(RealDataModule):
    source_cls = FolderSource
