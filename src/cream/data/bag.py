"""Reading ROS bags: a ROS 1 .bag, a ROS 2 bag folder (sqlite3 .db3 or .mcap), or a bare .db3 / .mcap file,
through rosbags (no ROS installation), streamed message by message.

Topics are found by message type (colour and depth told apart by their first message's encoding) unless
named; one pass (index_bag) reads the stamps of the image topics, the first CameraInfo and the pose
messages (cream.data.bag_poses), keeping no image; colour_frames streams one colour topic. The dataset over
this is cream.data.bag_source. Depth is metres (REP 118).
"""

from __future__ import annotations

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

from cream.data.bag_decode import Camera, camera_of, decode_colour, image_kind, stamp_ns, undistort
from cream.data.bag_poses import PoseSpec, TfTree, pose_connections
from cream.errors import CreamError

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


def read_errors() -> tuple[type[BaseException], ...]:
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
    errors = read_errors()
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
    tree: TfTree | None = None  # the pose messages' transform tree (None: no pose topic)


def index_bag(path: Path, given: dict[str, str | None], poses: PoseSpec | None = None) -> BagIndex:
    """One pass over the image topics, the camera info and (with `poses`) the pose topics."""
    tic = time.perf_counter()
    with open_bag(path) as reader:
        conns = find_topics(reader, given, path)
        stamps: dict[str, list[tuple[int, int]]] = {"colour": [], "depth": []}
        camera = None
        key_of = {conns[k].id: k for k in conns}
        pose_conns = [] if poses is None else pose_connections(reader, poses, path, topics_present(reader))
        tree = None if poses is None else TfTree(f"bag {path} {poses.topic}")
        for conn, log_ns, raw in reader.messages(connections=[*conns.values(), *pose_conns]):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.id not in key_of:  # a pose message
                static = conn.topic != poses.topic
                tree.add_message(msg, msgtype=conn.msgtype, static=static)
                continue
            key = key_of[conn.id]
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
        tree=tree,
    )


def nearest_gap(a: np.ndarray, b: np.ndarray) -> float:
    """The smallest |a_i - b_j| (both non-empty), without an N x M matrix."""
    b = np.sort(b)
    k = np.clip(np.searchsorted(b, a), 1, len(b) - 1) if len(b) > 1 else np.zeros(len(a), int)
    return float(min(np.abs(a - b[k]).min(), np.abs(a - b[np.maximum(k - 1, 0)]).min()))


def colour_topic(reader: Any, path: Path, topic: str | None, key: str) -> tuple[Any, Camera | None]:
    """The colour topic's connection (`topic` None: the bag's one colour topic; `key` names the setting) and
    the first CameraInfo beside it (None where the bag has none)."""
    conns = find_topics(reader, {"colour": topic}, path, need=("colour",), key=key)
    camera = None
    if "camera_info" in conns:
        msg = first_message(reader, conns["camera_info"])
        camera = None if msg is None else camera_of(msg, f"{path} {conns['camera_info'].topic}")
    return conns["colour"], camera


def colour_frames(
    path: str | Path,
    topic: str | None,
    limit: int | None = None,
    *,
    key: str = "bag_topic",
    rectify: bool = True,
    max_pixels: int | None = None,
) -> Iterator[tuple[np.ndarray, int, str, Camera | None]]:
    """(RGB, header stamp ns, frame id, camera) of each message of a bag's colour topic, streamed in bag
    order (`topic` None: the bag's one colour topic, named by the setting `key`: predict's bag_topic);
    camera: the first CameraInfo beside it (None where the bag has none), its distortion undone on the RGB
    (`rectify` False: the images as they are); a frame of more than `max_pixels` is refused before it is
    decoded."""
    p = check_bag_path(path)
    with open_bag(p) as reader:
        conn, camera = colour_topic(reader, p, topic, key)
        n = 0
        for c, _, raw in reader.messages(connections=[conn]):
            if limit is not None and n >= limit:
                return
            msg = reader.deserialize(raw, c.msgtype)
            rgb = decode_colour(msg, f"{p} {c.topic}", max_pixels)
            if camera is not None and rectify:
                rgb = undistort(rgb, None, camera)[0]
            yield rgb, stamp_ns(msg), str(msg.header.frame_id), camera
            n += 1
