"""ROS bags as a dataset (dataset=bag): one recording or several, streamed through cream.data.bag.

`dataset.path` is one bag, a list of bags, or a folder of bags; `dataset.splits.<split>` is a time range
`[start, end)` in seconds from each file's first message, or a list of the files (by name) the split reads
whole. Colour and depth pair by the nearest header stamp within dataset.max_dt (TUM's rule); with
dataset.pose_topic every frame carries its camera-to-world pose (cream.data.bag_poses) and a frame the poses
do not reach is dropped and counted, as a frame without depth is. The records of a file are one sequence, so
a window of video frames never spans two files.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from cream.data.bag import NS, BagIndex, bag_error, index_bag, nearest_gap, open_bag, read_errors, seconds
from cream.data.bag_decode import Camera, decode_colour, decode_depth, stamp_ns, undistort
from cream.data.bag_poses import PoseSpec, frames_of, no_overlap, poses_at
from cream.data.pairing import associate
from cream.data.readers import SampleError, check_same_size, pixel_cap
from cream.data.real import Inventory, RealDataModule, Record, Source
from cream.data.transforms import Frame, intrinsics_matrix
from cream.errors import CreamError
from cream.settings.ranges import BAG_SUFFIXES, is_time_range

log = logging.getLogger(__name__)


def bag_files(given: Any, root: Path) -> list[tuple[str, Path]]:
    """(name as given, path) of each bag dataset.path names: a bag, a list of them, or a folder of bags
    (one that is not a ROS 2 bag itself: its .bag, .db3 and .mcap files and ROS 2 bag folders, by name)."""
    out: dict[Path, str] = {}
    for item in [given] if isinstance(given, str) else list(given):
        path = Path(item) if Path(item).is_absolute() else root / item
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            inside = sorted(
                p for p in path.iterdir()
                if (p.is_file() and p.suffix in BAG_SUFFIXES) or (p / "metadata.yaml").is_file()
            )  # fmt: skip
            if not inside:
                raise CreamError(
                    f"dataset.path={item}: {path} is a folder with no bag in it (no .bag, .db3, .mcap or "
                    "ROS 2 bag folder with metadata.yaml): point it at a bag or a folder of bags"
                )
            out |= {p: p.name for p in inside if p not in out}
        else:
            out.setdefault(path, str(item))
    return [(name, path) for path, name in out.items()]


class BagFile:
    """One recording: its index (one pass, on first use), its open reader (one per loader process), its
    colour/depth pairs and the poses of its paired frames."""

    def __init__(self, path: Path, *, topics: dict[str, str | None], poses: PoseSpec | None) -> None:
        self.path, self.topics, self.pose_spec = path, topics, poses
        self._index: BagIndex | None = None
        self._reader: tuple[int, Any, Any] | None = None  # (pid, context, reader): one per loader process
        self._pairs: dict[float, list[tuple[int, int]]] = {}
        self._poses: dict[float, np.ndarray] = {}

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_reader": None}  # an open file does not travel to a loader worker

    @property
    def index(self) -> BagIndex:
        if self._index is None:
            idx = self._index = index_bag(self.path, self.topics, self.pose_spec)
            log.info(
                "bag %s: %d colour (%s) and %d depth (%s) messages indexed in %.2f s",
                self.path, len(idx.colour), idx.topics["colour"], len(idx.depth), idx.topics["depth"],
                idx.seconds,
            )  # fmt: skip
        return self._index

    def camera(self, intrinsics: list[float] | None) -> tuple[np.ndarray, Camera | None]:
        if intrinsics:
            return intrinsics_matrix(*intrinsics), None
        cam = self.index.camera
        if cam is None:
            raise CreamError(
                f"bag {self.path}: no CameraInfo topic, so the intrinsics are unknown: record the "
                "camera_info topic, name it with dataset.topics.camera_info, or set "
                "dataset.intrinsics=[fx,fy,cx,cy]"
            )
        return cam.K.copy(), cam

    def pairs(self, max_dt: float) -> list[tuple[int, int]]:
        """(colour, depth) message indices paired within max_dt; none at all is one line."""
        if max_dt not in self._pairs:
            idx = self.index
            pairs = associate(seconds(idx.colour[:, 1]), seconds(idx.depth[:, 1]), max_dt)
            if not pairs and len(idx.colour) and len(idx.depth):
                gap = nearest_gap(idx.colour[:, 1], idx.depth[:, 1]) * NS
                raise CreamError(
                    f"bag {self.path}: no frame of {idx.topics['colour']} pairs with one of "
                    f"{idx.topics['depth']} within dataset.max_dt={max_dt:g} s (the nearest are {gap:.3f} s "
                    "apart): check the topics, or raise dataset.max_dt"
                )
            self._pairs[max_dt] = pairs
        return self._pairs[max_dt]

    def poses(self, max_dt: float) -> np.ndarray | None:
        """T_wc (N, 4, 4) at each colour message's stamp (NaN where unknown); None without a pose topic. A
        bag where no paired frame has a pose is one line."""
        if self.pose_spec is None:
            return None
        if max_dt not in self._poses:
            idx, spec = self.index, self.pose_spec
            paired = np.asarray([i for i, _ in self.pairs(max_dt)], np.int64)
            stamps = idx.colour[:, 1]
            poses = np.full((len(stamps), 4, 4), np.nan)
            frames = frames_of(idx.tree, spec)
            if spec.optional and idx.tree.path(*frames) is None:
                log.warning(
                    "bag %s: no poses %s -> %s on %s (frame pairs present: %s): its frames carry NaN poses",
                    self.path, *frames, spec.topic, idx.tree.pairs(),
                )  # fmt: skip
            else:
                poses[paired] = poses_at(idx.tree, spec, stamps[paired])
            if len(paired) and not np.isfinite(poses[paired]).all(axis=(1, 2)).any() and not spec.optional:
                raise no_overlap(idx.tree, spec, stamps[paired], idx.topics["colour"])
            self._poses[max_dt] = poses
        return self._poses[max_dt]

    def records(self, window: tuple[float, float], *, cfg: dict, file: int) -> tuple[list[Record], list[str]]:
        """The records of the paired frames in `window` (seconds from the file's start, end excluded), every
        frame_step-th, and the colour frames dropped there (no depth within max_dt, or no pose)."""
        idx, max_dt = self.index, float(cfg["max_dt"])
        K, _ = self.camera(cfg.get("intrinsics"))
        pairs, poses = self.pairs(max_dt), self.poses(max_dt)
        rel = (idx.colour[:, 1] - idx.start_ns) * NS
        inside = [(i, j) for i, j in pairs if window[0] <= rel[i] < window[1]]
        paired = {i for i, _ in pairs}
        name = f"{idx.topics['colour']}@"
        dropped = [f"{name}{seconds(idx.colour[i, 1]):.6f}" for i in range(len(rel))
                   if i not in paired and window[0] <= rel[i] < window[1]]  # fmt: skip
        if poses is not None and not self.pose_spec.optional:
            known = np.isfinite(poses).all(axis=(1, 2))
            dropped += [f"{name}{seconds(idx.colour[i, 1]):.6f} (no pose)" for i, _ in inside if not known[i]]
            inside = [(i, j) for i, j in inside if known[i]]
        records = []
        for i, j in inside[:: max(1, int(cfg["frame_step"]))]:
            meta = {"K": K, "t": float(seconds(idx.colour[i, 1])), "file": file, "sequence": str(self.path),
                    "container": str(self.path),
                    "stamps": (int(idx.colour[i, 1]), int(idx.depth[j, 1]))}  # fmt: skip
            if poses is not None:
                meta["pose"] = poses[i]
            key = f"{self.path.name}@{seconds(idx.colour[i, 1]):.6f}"
            records.append(Record(key, int(idx.colour[i, 0]), int(idx.depth[j, 0]), meta=meta))
        return records, dropped

    def reader(self) -> Any:
        pid = os.getpid()
        if self._reader is None or self._reader[0] != pid:
            ctx = open_bag(self.path)
            self._reader = (pid, ctx, ctx.__enter__())
        return self._reader[2]

    def message(self, key: str, log_ns: int, stamp: int) -> Any:
        reader = self.reader()
        conn = next(c for c in reader.connections if c.topic == self.index.topics[key])
        try:
            for _, _, raw in reader.messages(connections=[conn], start=log_ns, stop=log_ns + 1):
                msg = reader.deserialize(raw, conn.msgtype)
                if stamp_ns(msg) == stamp:
                    return msg
        except read_errors() as err:
            raise SampleError(str(bag_error(self.path, err))) from None
        raise SampleError(f"bag {self.path}: {conn.topic} has no message stamped {stamp * NS:.6f} any more")

    def load(self, record: Record, intrinsics: list[float] | None, max_pixels: int | None) -> Frame:
        stamps = record.meta["stamps"]
        where = f"{self.path} {self.index.topics['colour']}"
        rgb = decode_colour(self.message("colour", record.rgb, stamps[0]), where, max_pixels)
        depth = decode_depth(
            self.message("depth", record.depth, stamps[1]),
            f"{self.path} {self.index.topics['depth']}",
            max_pixels,
        )
        check_same_size(rgb, depth, f"{where}@{stamps[0] * NS:.6f}", f"depth@{stamps[1] * NS:.6f}")
        K, cam = self.camera(intrinsics)
        if cam is not None:
            rgb, depth = undistort(rgb, depth, cam)
        pose = record.meta.get("pose")
        return Frame(rgb=rgb, depth=depth, K=K, pose=None if pose is None else pose.copy())


class BagSource(Source):
    name = "bag"

    def __init__(self, cfg: dict) -> None:
        super().__init__(cfg)
        self._files: list[tuple[str, BagFile]] | None = None

    @property
    def files(self) -> list[tuple[str, BagFile]]:
        """(name as dataset.path gives it, file) of each recording, in order."""
        if self._files is None:
            node = self.cfg.get("node", "dataset")  # the keys' node in messages (slam.py's: sequence)
            topics, poses = dict(self.cfg["topics"] or {}), PoseSpec.of(self.cfg, node)
            self._files = [
                (name, BagFile(path, topics=topics, poses=poses))
                for name, path in bag_files(self.cfg["path"], Path(self.cfg["root"]))
            ]
        return self._files

    @property
    def path(self) -> Path:
        """The first recording (the one of a single-file dataset)."""
        return self.files[0][1].path

    def protocol(self) -> dict[str, Any]:
        return {
            **super().protocol(),
            "gt": "bag depth topic (16UC1 mm, 32FC1 m)",
            "pairing_max_dt": self.cfg["max_dt"],
        }

    def camera(self, file: int = 0) -> tuple[np.ndarray, Camera | None]:
        return self.files[file][1].camera(self.cfg.get("intrinsics"))

    def split_files(self, split: str) -> list[tuple[int, tuple[float, float]]]:
        """(file number, time window) of each recording `split` reads."""
        window = (self.cfg["splits"] or {}).get(split)
        if window is None:
            raise CreamError(
                f"dataset.splits.{split} is not set: give [start, end] in seconds from the bag start, or "
                "a list of the bags of dataset.path"
            )
        if is_time_range(window):
            end = float("inf") if window[1] is None else float(window[1])
            return [(n, (float(window[0]), end)) for n in range(len(self.files))]
        chosen = []
        for wanted in window:
            hits = [n for n, (name, f) in enumerate(self.files) if wanted in (name, f.path.name, str(f.path))]
            if len(hits) != 1:
                names = ", ".join(f.path.name for _, f in self.files)
                what = "is not one of" if not hits else f"names {len(hits)} of"
                raise CreamError(
                    f"dataset.splits.{split}: {wanted} {what} the bags of dataset.path ({names}): add the "
                    "file to dataset.path, or name it as dataset.path lists it (or its file name)"
                )
            chosen.append((hits[0], (0.0, float("inf"))))
        return chosen

    def inventory(self, split: str) -> Inventory:
        records, dropped, sources = [], [], []
        for n, window in self.split_files(split):
            f = self.files[n][1]
            got, lost = f.records(window, cfg=self.cfg, file=n)
            records += got
            dropped += lost
            sources.append(f"{f.path} {f.index.topics['colour']} + {f.index.topics['depth']}")
        without_pose = sum(d.endswith("(no pose)") for d in dropped)
        if dropped:
            log.info(
                "bag %s: %d colour frame(s) dropped: %d without depth within %g s, %d without a pose",
                split, len(dropped), len(dropped) - without_pose, float(self.cfg["max_dt"]), without_pose,
            )  # fmt: skip
        return Inventory(split, records, unpaired=dropped, source="; ".join(sources))

    def load(self, record: Record) -> Frame:
        f = self.files[record.meta.get("file", 0)][1]
        return f.load(record, self.cfg.get("intrinsics"), pixel_cap(self.cfg))


class BagDataModule(RealDataModule):
    source_cls = BagSource
