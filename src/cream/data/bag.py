"""ROS bags as a dataset: a ROS 1 .bag, a ROS 2 bag folder (sqlite3 .db3 or .mcap), or a bare .db3 / .mcap
file, read through rosbags (no ROS installation), streamed message by message.

Topics are found by message type (colour and depth told apart by their first message's encoding) unless
dataset.topics names them; colour and depth pair by the nearest header stamp within dataset.max_dt (TUM's
rule); splits are time ranges in seconds from the bag's first message. Depth is metres (REP 118).
"""

from __future__ import annotations

import logging
import os
import sqlite3
import struct
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.typesys import Stores, get_typestore

from cream.data.bag_decode import (
    Camera,
    camera_of,
    decode_colour,
    decode_depth,
    image_kind,
    stamp_ns,
    undistort,
)
from cream.data.pairing import associate
from cream.data.readers import SampleError, check_same_size
from cream.data.real import Inventory, RealDataModule, Record, Source
from cream.data.transforms import Frame, intrinsics_matrix
from cream.errors import CreamError

log = logging.getLogger(__name__)
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPES = (IMAGE, COMPRESSED)
TOPIC_KEYS = ("colour", "depth", "camera_info")
LAYOUT = "a ROS 1 .bag, a ROS 2 bag folder (metadata.yaml with .db3 or .mcap), or a .db3 / .mcap file"
NS = 1e-9


def seconds(ns: Any) -> Any:
    """Nanoseconds (an int or an int64 array) as float seconds, whole seconds and the rest apart: the float a
    text file's 'sec.nsec' parses to (ns * 1e-9 can land one ulp away)."""
    return ns // 1_000_000_000 + (ns % 1_000_000_000) / 1e9


def bag_error(path: Path, err: BaseException) -> CreamError:
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return CreamError(
        f"cannot read bag {path}: {text} (is it {LAYOUT}, and whole? a recording cut short is truncated: "
        "re-copy it, or reindex it with `rosbag reindex` / `ros2 bag reindex`)"
    )


def _read_errors() -> tuple[type[BaseException], ...]:
    return (AnyReaderError, Reader1Error, Reader2Error, sqlite3.Error, struct.error, OSError, ValueError,
            KeyError, IndexError, EOFError, AssertionError)  # fmt: skip


def check_bag_path(path: str | Path) -> Path:
    """A path that can be a bag, or one line naming what it is instead."""
    p = Path(path)
    if p.is_dir():
        if not (p / "metadata.yaml").is_file():
            raise CreamError(f"{p} is a folder without metadata.yaml, so not a ROS 2 bag (expected {LAYOUT})")
        return p
    if not p.is_file():
        raise CreamError(f"bag not found: {p} (expected {LAYOUT}); set dataset.path=<bag>")
    if p.suffix not in (".bag", ".db3", ".mcap"):
        raise CreamError(f"{p} is not a bag: '{p.suffix}' is not .bag, .db3 or .mcap (expected {LAYOUT})")
    return p


@contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """An open rosbags AnyReader; any failure of the file (not a bag, truncated) is one CreamError."""
    p = check_bag_path(path)
    errors = _read_errors()
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except errors as err:
        raise bag_error(p, err) from None
    try:
        yield reader
    except errors as err:
        raise bag_error(p, err) from None
    finally:
        reader.close()


def topics_present(reader: Any) -> str:
    return ", ".join(f"{c.topic} ({c.msgtype.replace('/msg/', '/')})" for c in reader.connections) or "none"


def first_message(reader: Any, conn: Any) -> Any | None:
    for _, _, raw in reader.messages(connections=[conn]):
        return reader.deserialize(raw, conn.msgtype)
    return None


def find_topics(
    reader: Any,
    given: dict[str, str | None],
    path: Path,
    *,
    need: tuple[str, ...] = ("colour", "depth"),
    key: str = "dataset.topics",
) -> dict[str, Any]:
    """topic key -> connection: those `given` names (checked), the `need`ed others by type (colour and depth
    told apart by their first message), and the camera info beside the colour topic. A topic that cannot be
    decided is one line listing the topics present; `key` is the setting that names topics."""
    by_topic = {c.topic: c for c in reader.connections}
    found: dict[str, Any] = {}
    for name in TOPIC_KEYS:
        topic = given.get(name)
        setting = key if key != "dataset.topics" else f"{key}.{name}"
        if topic is None:
            continue
        if topic not in by_topic:
            raise CreamError(
                f"bag {path} has no topic {topic} ({setting}); topics present: {topics_present(reader)}"
            )
        want = (CAMERA_INFO,) if name == "camera_info" else IMAGE_TYPES
        if by_topic[topic].msgtype not in want:
            raise CreamError(
                f"{setting}={topic} is a {by_topic[topic].msgtype}, not a "
                f"{' or '.join(want)}; topics present: {topics_present(reader)}"
            )
        found[name] = by_topic[topic]
    kinds: dict[str, list[Any]] = {"colour": [], "depth": []}
    unread = []  # image topics whose encoding cream does not read, named in the message
    for conn in reader.connections:
        if conn.msgtype in IMAGE_TYPES and conn not in found.values() and set(need) - set(found):
            msg = first_message(reader, conn)
            kind = None if msg is None else image_kind(msg)
            if kind in kinds:
                kinds[kind].append(conn)
            elif kind is not None:
                unread.append(f"{conn.topic}: {kind} is not one cream reads")
    for name in need:
        if name not in found:
            if len(kinds[name]) != 1:
                what = "no" if not kinds[name] else f"{len(kinds[name])}"
                setting = key if key != "dataset.topics" else f"{key}.{name}"
                raise CreamError(
                    f"bag {path}: {what} {name} image topics, so none is the default: set {setting}; "
                    f"topics present: {topics_present(reader)}" + "".join(f" ({u})" for u in unread)
                )
            found[name] = kinds[name][0]
    if "camera_info" not in found:
        infos = [c for c in reader.connections if c.msgtype == CAMERA_INFO]
        beside = [c for c in infos if Path(c.topic).parent == Path(found["colour"].topic).parent]
        chosen = infos if len(infos) == 1 else beside
        if len(chosen) == 1:
            found["camera_info"] = chosen[0]
        elif infos and "depth" in need:
            raise CreamError(
                f"bag {path}: {len(infos)} CameraInfo topics and none beside {found['colour'].topic}: set "
                f"dataset.topics.camera_info; topics present: {topics_present(reader)}"
            )
    return found


@dataclass(kw_only=True)
class BagIndex:
    """What one pass over a bag gives: per image topic the (log time ns, header stamp ns) of each message."""

    start_ns: int
    colour: np.ndarray  # (N, 2) int64: log time, header stamp
    depth: np.ndarray
    camera: Camera | None
    topics: dict[str, str]
    seconds: float  # the pass's wall time


def index_bag(path: Path, given: dict[str, str | None]) -> BagIndex:
    tic = time.perf_counter()
    with open_bag(path) as reader:
        conns = find_topics(reader, given, path)
        stamps: dict[str, list[tuple[int, int]]] = {"colour": [], "depth": []}
        camera = None
        key_of = {conns[k].id: k for k in conns}
        for conn, log_ns, raw in reader.messages(connections=list(conns.values())):
            key = key_of[conn.id]
            msg = reader.deserialize(raw, conn.msgtype)
            if key == "camera_info":
                if camera is None:
                    camera = camera_of(msg, f"{path} {conn.topic}")
                continue
            stamps[key].append((log_ns, stamp_ns(msg)))
        start = int(reader.start_time)
    arrays = {k: np.asarray(v, np.int64).reshape(-1, 2) for k, v in stamps.items()}
    topics = {k: c.topic for k, c in conns.items()}
    return BagIndex(
        start_ns=start,
        colour=arrays["colour"],
        depth=arrays["depth"],
        camera=camera,
        topics=topics,
        seconds=time.perf_counter() - tic,
    )


def nearest_gap(a: np.ndarray, b: np.ndarray) -> float:
    """The smallest |a_i - b_j| (both non-empty), without an N x M matrix."""
    b = np.sort(b)
    k = np.clip(np.searchsorted(b, a), 1, len(b) - 1) if len(b) > 1 else np.zeros(len(a), int)
    return float(min(np.abs(a - b[k]).min(), np.abs(a - b[np.maximum(k - 1, 0)]).min()))


class BagSource(Source):
    name = "bag"

    def __init__(self, cfg: dict) -> None:
        super().__init__(cfg)
        path = Path(cfg["path"])
        self.path = path if path.is_absolute() else Path(cfg["root"]) / path
        self._index: BagIndex | None = None
        self._reader: tuple[int, Any, Any] | None = None  # (pid, context, reader): one per loader process

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_reader": None}  # an open file does not travel to a loader worker

    def protocol(self) -> dict[str, Any]:
        return {
            **super().protocol(),
            "gt": "bag depth topic (16UC1 mm, 32FC1 m)",
            "pairing_max_dt": self.cfg["max_dt"],
        }

    @property
    def index(self) -> BagIndex:
        if self._index is None:
            idx = self._index = index_bag(self.path, dict(self.cfg["topics"] or {}))
            log.info(
                "bag %s: %d colour (%s) and %d depth (%s) messages indexed in %.2f s",
                self.path, len(idx.colour), idx.topics["colour"], len(idx.depth), idx.topics["depth"],
                idx.seconds,
            )  # fmt: skip
        return self._index

    def camera(self) -> tuple[np.ndarray, Camera | None]:
        if self.cfg["intrinsics"]:
            return intrinsics_matrix(*self.cfg["intrinsics"]), None
        cam = self.index.camera
        if cam is None:
            raise CreamError(
                f"bag {self.path}: no CameraInfo topic, so the intrinsics are unknown: record the "
                "camera_info topic, name it with dataset.topics.camera_info, or set "
                "dataset.intrinsics=[fx,fy,cx,cy]"
            )
        return cam.K.copy(), cam

    def inventory(self, split: str) -> Inventory:
        idx = self.index
        window = (self.cfg["splits"] or {}).get(split)
        if window is None:
            raise CreamError(
                f"dataset.splits.{split} is not set: give [start, end] in seconds from the bag start"
            )
        K, _ = self.camera()
        max_dt = float(self.cfg["max_dt"])
        source = f"{self.path} {idx.topics['colour']} + {idx.topics['depth']}"
        pairs = associate(seconds(idx.colour[:, 1]), seconds(idx.depth[:, 1]), max_dt)
        if not pairs and len(idx.colour) and len(idx.depth):
            gap = nearest_gap(idx.colour[:, 1], idx.depth[:, 1]) * NS
            raise CreamError(
                f"bag {self.path}: no frame of {idx.topics['colour']} pairs with one of "
                f"{idx.topics['depth']} within dataset.max_dt={max_dt:g} s (the nearest are {gap:.3f} s "
                "apart): check the topics, or raise dataset.max_dt"
            )
        t0 = float(window[0])
        t1 = float("inf") if window[1] is None else float(window[1])
        rel = (idx.colour[:, 1] - idx.start_ns) * NS
        paired = {i for i, _ in pairs}
        inside = [(i, j) for i, j in pairs if t0 <= rel[i] < t1][:: max(1, int(self.cfg["frame_step"]))]
        unpaired = [f"{idx.topics['colour']}@{seconds(idx.colour[i, 1]):.6f}" for i in range(len(rel))
                    if i not in paired and t0 <= rel[i] < t1]  # fmt: skip
        if unpaired:
            log.info(
                "bag %s: %d colour frame(s) without depth within %g s, dropped", split, len(unpaired), max_dt
            )
        records = [
            Record(
                f"{self.path.name}@{seconds(idx.colour[i, 1]):.6f}",
                int(idx.colour[i, 0]),
                int(idx.depth[j, 0]),
                meta={
                    "K": K,
                    "t": float(seconds(idx.colour[i, 1])),
                    "stamps": (int(idx.colour[i, 1]), int(idx.depth[j, 1])),
                },
            )
            for i, j in inside
        ]
        return Inventory(split, records, unpaired=unpaired, source=source)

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
        except _read_errors() as err:
            raise SampleError(str(bag_error(self.path, err))) from None
        raise SampleError(f"bag {self.path}: {conn.topic} has no message stamped {stamp * NS:.6f} any more")

    def load(self, record: Record) -> Frame:
        stamps = record.meta["stamps"]
        where = f"{self.path} {self.index.topics['colour']}"
        rgb = decode_colour(self.message("colour", record.rgb, stamps[0]), where)
        depth = decode_depth(
            self.message("depth", record.depth, stamps[1]), f"{self.path} {self.index.topics['depth']}"
        )
        check_same_size(rgb, depth, f"{where}@{stamps[0] * NS:.6f}", f"depth@{stamps[1] * NS:.6f}")
        K, cam = self.camera()
        if cam is not None:
            rgb, depth = undistort(rgb, depth, cam)
        return Frame(rgb=rgb, depth=depth, K=K)


class BagDataModule(RealDataModule):
    source_cls = BagSource


def colour_frames(
    path: str | Path, topic: str | None, limit: int | None = None
) -> Iterator[tuple[np.ndarray, int, str, Camera | None]]:
    """(RGB, header stamp ns, frame id, camera) of each message of a bag's colour topic, streamed in bag
    order (`topic` None: the bag's one colour topic, named by predict's bag_topic); camera: the first
    CameraInfo beside it (None where the bag has none), its distortion undone on the RGB."""
    p = check_bag_path(path)
    with open_bag(p) as reader:
        conns = find_topics(reader, {"colour": topic}, p, need=("colour",), key="bag_topic")
        camera = None
        if "camera_info" in conns:
            msg = first_message(reader, conns["camera_info"])
            camera = None if msg is None else camera_of(msg, f"{p} {conns['camera_info'].topic}")
        n = 0
        for c, _, raw in reader.messages(connections=[conns["colour"]]):
            if limit is not None and n >= limit:
                return
            msg = reader.deserialize(raw, c.msgtype)
            rgb = decode_colour(msg, f"{p} {c.topic}")
            if camera is not None:
                rgb = undistort(rgb, None, camera)[0]
            yield rgb, stamp_ns(msg), str(msg.header.frame_id), camera
            n += 1
