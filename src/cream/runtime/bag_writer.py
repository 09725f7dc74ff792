"""Predicted depth written as a bag that plays back beside the source topics: sensor_msgs/Image 32FC1 metres
and a CameraInfo at the network's resolution, with the input frame's stamp and frame id.

The storage follows the output's name: file.bag (ROS 1), file.mcap (an MCAP file), any other name a ROS 2
bag folder (sqlite3). The bag is written under a temporary name beside the target and renamed when it is
whole; on any failure the partial file is removed, so nothing half-written is left under the target name.
predict_bag streams a bag's colour frames through a DepthPredictor into such a bag (predict.py input=<bag>),
pipelined or one stage after another (cream.runtime.stream).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from cream.data.bag import colour_frames
from cream.data.transforms import scale_K
from cream.errors import CreamError, cannot_write
from cream.runtime.stream import run_frames

IMAGE, CAMERA_INFO = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"


def storage_of(path: str | Path) -> str:
    """ros1, mcap or sqlite3, from the output's name; a .db3 target is refused (rosbag2 writes folders)."""
    suffix = Path(path).suffix
    if suffix == ".db3":
        raise CreamError(
            f"output={path}: a ROS 2 sqlite3 bag is a folder; name the folder (output=depth_bag) instead"
        )
    return {".bag": "ros1", ".mcap": "mcap"}.get(suffix, "sqlite3")


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


class DepthBagWriter:
    """`with DepthBagWriter(path, depth_topic=..., info_topic=...) as w: w.write(...)`; the bag appears under
    `path` only when the block ends without an exception."""

    def __init__(self, path: str | Path, *, depth_topic: str, info_topic: str) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise CreamError(
                f"output {self.path} exists: remove it or name another output (bags are not overwritten)"
            )
        self.storage = storage_of(self.path)
        self.ros1 = self.storage == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        self.topics = (depth_topic, info_topic)
        # a hidden folder beside the target: the bag inside it has the target's own name (a ROS 2 folder's
        # .db3 is named after its folder, and metadata.yaml records that name)
        self.scratch = self.path.parent / f".{self.path.name}.partial{os.getpid()}"
        self.partial = self.scratch / self.path.name
        self.writer: Any = None
        self.conns: tuple[Any, Any] | None = None
        self.count = 0

    def __enter__(self) -> DepthBagWriter:
        try:
            _remove(self.scratch)
            self.scratch.mkdir(parents=True)
        except OSError as err:  # a folder that cannot hold the output (read-only, absent, a file)
            raise cannot_write(self.path, err, "output=<a bag in a folder you can write>") from None
        try:
            if self.ros1:
                self.writer = Writer1(self.partial)
            else:
                plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
                self.writer = Writer2(self.partial, version=9, storage_plugin=plugin)
            self.writer.open()
            self.conns = tuple(
                self.writer.add_connection(topic, kind, typestore=self.ts)
                for topic, kind in zip(self.topics, (IMAGE, CAMERA_INFO), strict=True)
            )
        except BaseException:
            _remove(self.scratch)
            raise
        return self

    def _header(self, ns: int, frame_id: str) -> Any:
        Header, Time = self.ts.types["std_msgs/msg/Header"], self.ts.types["builtin_interfaces/msg/Time"]
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return (
            Header(seq=self.count, stamp=stamp, frame_id=frame_id)
            if self.ros1
            else Header(stamp=stamp, frame_id=frame_id)
        )

    def _info(self, ns: int, frame_id: str, K: np.ndarray | None, size: tuple[int, int]) -> Any:
        Info, Roi = self.ts.types[CAMERA_INFO], self.ts.types["sensor_msgs/msg/RegionOfInterest"]
        K = np.zeros((3, 3)) if K is None else np.asarray(K, np.float64)  # all zero: uncalibrated (ROS)
        names = ("K", "D", "R", "P") if self.ros1 else ("k", "d", "r", "p")
        values = (K.ravel(), np.zeros(5), np.eye(3).ravel(), np.c_[K, np.zeros(3)].ravel())
        return Info(
            header=self._header(ns, frame_id),
            height=size[0],
            width=size[1],
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
            **{n: v.astype(np.float64) for n, v in zip(names, values, strict=True)},
        )

    def write(self, depth: np.ndarray, *, stamp_ns: int, frame_id: str, K: np.ndarray | None) -> None:
        """One frame: depth (H,W) metres as 32FC1 and its CameraInfo, logged at the frame's own stamp."""
        h, w = depth.shape
        data = np.ascontiguousarray(depth, "<f4").view(np.uint8).ravel()
        image = self.ts.types[IMAGE](
            header=self._header(stamp_ns, frame_id),
            height=h,
            width=w,
            encoding="32FC1",
            is_bigendian=0,
            step=4 * w,
            data=data,
        )
        info = self._info(stamp_ns, frame_id, K, (h, w))
        serialize = self.ts.serialize_ros1 if self.ros1 else self.ts.serialize_cdr
        for conn, msg, kind in zip(self.conns or (), (image, info), (IMAGE, CAMERA_INFO), strict=True):
            self.writer.write(conn, stamp_ns, serialize(msg, kind))
        self.count += 1

    def __exit__(self, kind: Any, err: Any, tb: Any) -> None:
        try:
            self.writer.close()
            if kind is None and self.count:
                # rosbag2 writes an MCAP bag as a folder: the .mcap inside it is the whole recording
                whole = next(self.partial.glob("*.mcap")) if self.storage == "mcap" else self.partial
                os.replace(whole, self.path)
        finally:
            _remove(self.scratch)


def predict_bag(
    *,
    source: str | Path,
    target: str | Path,
    predictor: Any,
    topics: tuple[str | None, str, str],
    max_frames: int | None = None,
    pipeline: bool = True,
    realtime: bool = False,
    max_pixels: int | None = None,
) -> dict[str, Any]:
    """Depth of every colour frame of the bag `source` (streamed) written to the bag `target` at the
    network's resolution; `topics`: (input colour topic or None for the bag's one, depth, camera info).
    pipeline: decode, the network and writing overlapped (cream.runtime.stream); realtime: the bag played at
    the rate of its stamps, dropping frames the network cannot keep up with; a frame of more than
    max_pixels is refused before it is decoded. Returns run_frames' report (the
    frame count, end-to-end fps, latency, the per-frame cost of decoding, the network and writing)."""
    size: list[tuple[int, int]] = []

    def frames() -> Iterator[tuple[np.ndarray, Any, float]]:  # (RGB, meta, seconds): the bag's own clock
        with closing(
            colour_frames(source, topics[0], max_frames, max_pixels=max_pixels)
        ) as messages:  # closed where it was read
            for rgb, stamp, frame_id, camera in messages:
                yield rgb, (stamp, frame_id, camera), stamp * 1e-9

    @contextmanager
    def sink() -> Iterator[Callable[[Any], None]]:
        with DepthBagWriter(target, depth_topic=topics[1], info_topic=topics[2]) as writer:

            def write(frame: Any) -> None:
                (stamp, frame_id, camera), (h, w) = frame.meta, frame.rgb.shape[:2]
                size[:] = [frame.depth.shape]
                K = None if camera is None else scale_K(camera.K, size[0][1] / w, size[0][0] / h)
                writer.write(frame.depth, stamp_ns=stamp, frame_id=frame_id, K=K)

            yield write

    report = run_frames(
        frames=frames(), predictor=predictor, sink=sink, pipeline=pipeline, realtime=realtime, at_network=True
    )
    if report["frames"] == 0:
        raise CreamError(f"input {source} has no colour frame to predict from")
    return {
        "bag": str(target),
        "depth_size": f"{size[0][1]}x{size[0][0]}",
        "topics": {"depth": topics[1], "camera_info": topics[2]},
        **report,
    }
