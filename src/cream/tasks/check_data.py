"""The data check: `python check_data.py dataset=<name> dataset.root=<folder> [dump=N] [dump_split=test]`."""

from __future__ import annotations

import io
import logging
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from cream.colour import encode_png
from cream.data import build_datamodule
from cream.data.check import grid, markdown, problems, split_report
from cream.data.real import RealDataModule
from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json
from cream.settings.data_check import data_check_settings
from cream.settings.nodes import to_dict

log = logging.getLogger(__name__)


def dump_sample(dm: RealDataModule, split: str, index: int, out: Path) -> dict[str, str]:
    """Sample `index` of `split` as it is on disk: RGB PNG and float32 metres (0 = invalid) at native size."""
    inv = dm.source.inventory(split)
    if not 0 <= index < len(inv.records):
        raise CreamError(f"dump={index} is outside the {len(inv.records)} samples of the {split} split")
    frame = dm.source.load(inv.records[index])
    rgb_path, depth_path = out / f"sample_{index}_rgb.png", out / f"sample_{index}_depth.npy"
    atomic_write_bytes(rgb_path, encode_png(frame.rgb))
    stream = io.BytesIO()
    np.save(stream, np.ascontiguousarray(frame.depth, dtype=np.float32))
    atomic_write_bytes(depth_path, stream.getvalue())
    return {"key": inv.records[index].key, "rgb": str(rgb_path), "depth": str(depth_path)}


def check_data(cfg: DictConfig) -> dict[str, Any]:
    """Report every split of a dataset; writes report.json, report.md and preview_<split>.png; fails (exit 2)
    when a split is empty or files are missing or corrupt."""
    s = data_check_settings(cfg)
    dataset, out = s.dataset, Path(s.output_dir)
    dm = build_datamodule(dataset)
    if not isinstance(dm, RealDataModule):
        raise CreamError(
            f"check_data checks file-backed datasets (nyu, kitti, tum, folder, bag), not '{dataset.name}'"
        )
    report: dict[str, Any] = {
        "dataset": dataset.name,
        "root": str(dataset.root),
        "protocol": dm.protocol().to_json(),
        "config": to_dict(dataset),
        "splits": {},
    }
    for split in s.splits:
        inv = dm.source.inventory(split)
        report["splits"][split], rows = split_report(dm.source, inv, s.stats_frames, s.preview)
        if rows:
            path = out / f"preview_{split}.png"
            atomic_write_bytes(path, encode_png(grid(rows)))
            report["splits"][split]["preview"] = str(path)
    if s.dump is not None:
        report["dump"] = dump_sample(dm, s.dump_split, s.dump, out)
    found = problems(report)
    report["ok"] = not found
    atomic_write_json(out / "report.json", report)
    atomic_write_bytes(out / "report.md", markdown(report).encode())
    print(markdown(report) + f"\nreport: {out / 'report.json'}", flush=True)
    if found:
        raise CreamError(f"data check failed: {'; '.join(found)} (report: {out / 'report.json'})")
    return report
