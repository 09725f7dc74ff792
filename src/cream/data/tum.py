"""TUM RGB-D: sequence folders with rgb.txt, depth.txt, groundtruth.txt; depth PNG / 5000; poses."""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cream.data.bag_source import BagSource
from cream.data.pairing import associate
from cream.data.readers import (
    check_same_size,
    list_error,
    numbers,
    pixel_cap,
    read_depth,
    read_rgb,
    require_root,
    text_lines,
)
from cream.data.real import Inventory, RealDataModule, Record, Source
from cream.data.rigid import pose_at
from cream.data.transforms import Frame, intrinsics_matrix
from cream.errors import CreamError

log = logging.getLogger(__name__)
TUM_TF = "/tf"  # TUM's bags: the motion capture's pose and the Kinect's frames, as ROS 1 tf messages
LAYOUT = "one folder per sequence with rgb/, depth/, rgb.txt, depth.txt, groundtruth.txt"
FREIBURG = {  # fx, fy, cx, cy of the three Kinects (the dataset's published calibration)
    "freiburg1": (517.306408, 516.469215, 318.643040, 255.313989),
    "freiburg2": (520.908620, 521.007327, 325.141442, 249.701764),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}
GT_LINE = "1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986"


def _stamped(path: Path, fields: int, example: str, numeric: bool) -> Iterator[tuple[int, float, list[str]]]:
    """(line number, timestamp, fields) of each data line; timestamps finite and strictly increasing;
    `numeric`: every field a finite number."""
    previous = None
    for number, parts in text_lines(path):
        if numeric:
            t = numbers(path, number, parts, example, fields, what="timestamp and pose value")[0]
        else:
            if len(parts) != fields:
                raise list_error(path, number, f"{len(parts)} fields instead of {fields}", example)
            t = numbers(path, number, parts[:1], example, what="timestamp")[0]
        if previous is not None and t <= previous:
            what = "duplicate" if t == previous else "unsorted"
            raise CreamError(
                f"{path}:{number}: {what} timestamp {parts[0]} (previous {previous:.6f}); "
                "TUM files list strictly increasing timestamps"
            )
        previous = t
        yield number, t, parts


def read_stamped(path: Path, fields: int, example: str) -> tuple[np.ndarray, list[list[str]]]:
    """Timestamps and the remaining fields of a TUM text file (rgb.txt, depth.txt)."""
    rows = list(_stamped(path, fields, example, numeric=False))
    return np.asarray([t for _, t, _ in rows], np.float64), [parts[1:] for _, _, parts in rows]


def read_poses(path: Path, example: str = GT_LINE) -> tuple[np.ndarray, np.ndarray]:
    """Timestamps (N,) and `tx ty tz qx qy qz qw` (N,7) of a TUM trajectory (groundtruth.txt or an estimate).

    Every value must be a finite number and every quaternion of non-zero length, else one line naming the
    file and line.
    """
    times, values = [], []
    for number, t, parts in _stamped(path, 8, example, numeric=True):
        row = [float(v) for v in parts[1:]]
        if math.hypot(*row[3:]) < 1e-9:
            raise list_error(path, number, f"quaternion {' '.join(parts[4:])} has zero length", example)
        times.append(t)
        values.append(row)
    return np.asarray(times, np.float64), np.asarray(values, np.float64).reshape(-1, 7)


class TumSource(Source):
    name = "tum"

    def __init__(self, cfg: dict) -> None:
        super().__init__(cfg)
        self.root = Path(cfg["root"])
        self.bags: dict[str, BagSource] = {}  # sequence name -> its .bag (dataset.bag)

    def bag_of(self, name: str) -> Path | None:
        """The .bag dataset.bag gives sequence `name`: the file itself where its stem is the name, or
        <folder>/<name>.bag for a folder; None: the sequence folder is read."""
        given = self.cfg.get("bag")
        if not given:
            return None
        path = Path(given) if Path(given).is_absolute() else self.root / given
        if path.is_dir():
            path = path / f"{name}.bag"
            if not path.is_file():
                raise CreamError(f"no TUM bag {path} for sequence {name} (dataset.bag={given})")
            return path
        return path if path.stem == name else None

    def bag_sequence(self, bag: Path, name: str, split: str) -> Inventory:
        """A TUM sequence from its .bag: the same frames, depth (32FC1 metres) and intrinsics (the freiburg
        calibration, as the tgz layout) as its folder; poses from <name>-groundtruth.txt beside the bag, or
        else from the bag's /tf (the motion capture's world to the colour camera's optical frame,
        dataset.bag_pose_frames), NaN where neither gives one."""
        K = self.camera(name)
        gt_file = bag.parent / f"{name}-groundtruth.txt"
        from_tf = {} if gt_file.is_file() else {
            "pose_topic": TUM_TF, "pose_frames": list(self.cfg["bag_pose_frames"]), "pose_optional": True,
            "pose_max_gap": self.cfg["pose_max_gap"],
        }  # fmt: skip
        source = BagSource(
            {"path": str(bag), "root": str(bag.parent), "topics": {}, "max_dt": self.cfg["max_dt"],
             "splits": {split: [0.0, None]}, "frame_step": self.cfg["frame_step"],
             "intrinsics": [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], "max_image_pixels": pixel_cap(self.cfg),
             **from_tf}
        )  # fmt: skip
        self.bags[name] = source
        inv = source.inventory(split)
        gt_t, gt = read_poses(gt_file) if gt_file.is_file() else (np.zeros(0), np.zeros((0, 7)))
        for r in inv.records:
            if not from_tf:
                r.meta["pose"] = pose_at(gt_t, gt, r.meta["t"], float(self.cfg["pose_max_gap"]))
            r.meta |= {"bag": name, "sequence": name}
        return inv

    def protocol(self) -> dict[str, Any]:
        return {
            **super().protocol(),
            "gt": f"depth PNG / {self.cfg['depth_scale']:g}",
            "pairing_max_dt": self.cfg["max_dt"],
        }

    def camera(self, sequence: str) -> np.ndarray:
        if self.cfg["intrinsics"]:
            return intrinsics_matrix(*self.cfg["intrinsics"])
        found = re.search(r"freiburg([123])", sequence)
        if not found:
            raise CreamError(
                f"cannot tell the camera of TUM sequence '{sequence}' (no freiburg1/2/3 in its name): "
                "set dataset.intrinsics=[fx,fy,cx,cy]"
            )
        return intrinsics_matrix(*FREIBURG[f"freiburg{found.group(1)}"])

    def sequence(self, name: str, split: str) -> Inventory:
        bag = self.bag_of(name)
        if bag is not None:
            return self.bag_sequence(bag, name, split)
        folder = self.root / name
        if not folder.is_dir():
            raise CreamError(
                f"TUM sequence folder not found: {folder} (dataset.sequences.{split}; expected {LAYOUT})"
            )
        rgb_t, rgb_f = read_stamped(folder / "rgb.txt", 2, "1305031102.175304 rgb/1305031102.175304.png")
        dep_t, dep_f = read_stamped(folder / "depth.txt", 2, "1305031102.160407 depth/1305031102.160407.png")
        gt_file = folder / "groundtruth.txt"
        if gt_file.is_file():
            gt_t, gt = read_poses(gt_file)
        else:
            log.warning("%s has no groundtruth.txt: its frames carry NaN poses", folder)
            gt_t, gt = np.zeros(0), np.zeros((0, 7))
        pairs = associate(rgb_t, dep_t, float(self.cfg["max_dt"]))[:: max(1, int(self.cfg["frame_step"]))]
        paired = {i for i, _ in pairs}
        unpaired = [str(folder / rgb_f[i][0]) for i in range(len(rgb_t)) if i not in paired]
        K = self.camera(name)
        records, missing = [], []
        for i, j in pairs:
            rgb, depth = folder / rgb_f[i][0], folder / dep_f[j][0]
            gone = [str(p) for p in (rgb, depth) if not p.is_file()]
            missing += gone
            if not gone:
                pose = pose_at(gt_t, gt, float(rgb_t[i]), float(self.cfg["pose_max_gap"]))
                records.append(
                    Record(
                        key=str(rgb),
                        rgb=str(rgb),
                        depth=str(depth),
                        meta={"K": K, "pose": pose, "t": float(rgb_t[i]), "sequence": name},
                    )
                )
        return Inventory(split, records, missing=missing, unpaired=unpaired, source=str(folder))

    def inventory(self, split: str) -> Inventory:
        require_root(self.root, "tum", LAYOUT)
        names = (self.cfg["sequences"] or {}).get(split)
        if not names:
            raise CreamError(
                f"dataset.sequences.{split} is not set: list the TUM sequence folders of the {split} split"
            )
        parts = [self.sequence(name, split) for name in names]
        return Inventory(
            split,
            [r for p in parts for r in p.records],
            missing=[m for p in parts for m in p.missing],
            unpaired=[u for p in parts for u in p.unpaired],
            source=", ".join(p.source for p in parts),
        )

    def load(self, record: Record) -> Frame:
        if "bag" in record.meta:
            frame = self.bags[record.meta["bag"]].load(record)
            frame.pose = record.meta["pose"].copy()
            return frame
        cap = pixel_cap(self.cfg)
        rgb = read_rgb(record.rgb, cap)
        depth = read_depth(record.depth, float(self.cfg["depth_scale"]), max_pixels=cap)
        check_same_size(rgb, depth, record.rgb, record.depth)
        return Frame(rgb=rgb, depth=depth, K=record.meta["K"].copy(), pose=record.meta["pose"].copy())


class TumDataModule(RealDataModule):
    source_cls = TumSource
