"""ROS bags written with rosbags from a rendered synthetic scene, in each storage (ROS 1 .bag, ROS 2 sqlite3
folder, MCAP) and encoding, for the bag dataset's and predict.py's tests."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from cream.data.bag import open_bag
from cream.data.bag_decode import stamp_ns
from cream.data.synthetic import WorldSpec, render_scene

T0 = 1_700_000_000  # the scene's first stamp, whole seconds
STORAGES = ("ros1", "sqlite3", "mcap")
COLOUR = ("rgb8", "bgr8", "mono8", "jpeg", "png")
DEPTH = ("16UC1", "32FC1", "compressedDepth")


def tiny_scene(frames: int = 4, size: tuple[int, int] = (48, 64)) -> dict[str, np.ndarray]:
    spec = WorldSpec(height=size[0], width=size[1], frames_per_scene=frames, fps=10.0, scenes=(("test", 1),))
    s = render_scene(spec, "test", 0)
    s["depth"] = np.round(s["depth"] * 1000) / 1000  # whole millimetres: 16UC1 keeps them exactly
    return s


def bag_path(folder: Path, storage: str, name: str = "rec") -> Path:
    return folder / {"ros1": f"{name}.bag", "sqlite3": name, "mcap": f"{name}.mcap"}[storage]


def _store(storage: str):
    ts = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # ROS 1 Noetic's store lacks tf2_msgs
        ts.register(
            get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
        )
    return ts


def _header(ts, ns: int, frame: str):
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
    return (
        Header(seq=0, stamp=stamp, frame_id=frame)
        if "seq" in Header.__dataclass_fields__
        else Header(stamp=stamp, frame_id=frame)
    )


def _image(ts, ns: int, frame: str, array: np.ndarray, encoding: str):
    Image = ts.types["sensor_msgs/msg/Image"]
    h, w = array.shape[:2]
    data = np.ascontiguousarray(array).view(np.uint8).ravel()
    return Image(
        header=_header(ts, ns, frame), height=h, width=w, encoding=encoding, is_bigendian=0,
        step=data.size // h, data=data,
    )  # fmt: skip


def colour_message(ts, ns: int, rgb: np.ndarray, encoding: str):
    if encoding in ("jpeg", "png"):
        ok, buf = cv2.imencode(f".{'jpg' if encoding == 'jpeg' else 'png'}", rgb[..., ::-1])
        assert ok
        Compressed = ts.types["sensor_msgs/msg/CompressedImage"]
        return Compressed(header=_header(ts, ns, "camera"), format=encoding, data=buf.ravel())
    array = {"rgb8": rgb, "bgr8": rgb[..., ::-1], "mono8": rgb[..., 0], "yuv422": rgb[..., :2]}[encoding]
    return _image(ts, ns, "camera", array, encoding)


def depth_message(ts, ns: int, depth: np.ndarray, encoding: str):
    if encoding in ("compressedDepth", "compressedDepth32"):
        a = b = 0.0
        if encoding == "compressedDepth":
            png, fmt = np.round(depth * 1000).astype(np.uint16), "16UC1; compressedDepth png"
        else:  # compressed_depth_image_transport's quantised inverse depth (quantization 100, max 10 m)
            a, fmt = 100.0 * 101.0, "32FC1; compressedDepth png"
            b = 1.0 - a / 10.0
            png = np.where(depth > 0, np.round(a / np.maximum(depth, 1e-6) + b), 0).astype(np.uint16)
        ok, buf = cv2.imencode(".png", png)
        assert ok
        data = np.frombuffer(struct.pack("<iff", 0, a, b) + buf.tobytes(), np.uint8)
        Compressed = ts.types["sensor_msgs/msg/CompressedImage"]
        return Compressed(header=_header(ts, ns, "camera"), format=fmt, data=data)
    if encoding == "16UC1":
        return _image(ts, ns, "camera", np.round(depth * 1000).astype(np.uint16), encoding)
    return _image(ts, ns, "camera", depth.astype(np.float32), encoding)


def camera_info(ts, ns: int, K: np.ndarray, size: tuple[int, int], model: str = "plumb_bob", dist=None):
    Info, Roi = ts.types["sensor_msgs/msg/CameraInfo"], ts.types["sensor_msgs/msg/RegionOfInterest"]
    names = Info.__dataclass_fields__
    up = "K" in names  # ROS 1 field names
    P = np.c_[K, np.zeros(3)]
    d = np.zeros(5) if dist is None else np.asarray(dist, np.float64)
    fields = {
        ("K" if up else "k"): K.astype(np.float64).ravel(),
        ("D" if up else "d"): d,
        ("R" if up else "r"): np.eye(3).ravel(),
        ("P" if up else "p"): P.astype(np.float64).ravel(),
    }
    roi = Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return Info(
        header=_header(ts, ns, "camera"), height=size[0], width=size[1], distortion_model=model,
        binning_x=0, binning_y=0, roi=roi, **fields,
    )  # fmt: skip


def write_bag(
    path: Path,
    scene: dict,
    *,
    storage: str,
    colour: str = "rgb8",
    depth: str | None = "32FC1",
    info: bool = True,
    jitter: np.ndarray | None = None,
    model: str = "plumb_bob",
    dist=None,
    topics: tuple[str, str, str] = (
        "/camera/color/image",
        "/camera/depth/image",
        "/camera/color/camera_info",
    ),
    t0_ns: int = T0 * 10**9,
    more: list | None = None,
) -> list[int]:
    """A bag of the scene's frames at 10 Hz from `t0_ns`; depth stamped `jitter[i]` seconds after its colour
    frame (0 where None); `more`: further (log ns, topic, msgtype, message), e.g. pose_messages. Returns the
    colour stamps (ns)."""
    ts = _store(storage)
    n = len(scene["rgb"])
    jitter = np.zeros(n) if jitter is None else jitter
    size = scene["rgb"].shape[1:3]
    messages = []  # (log ns, topic, msgtype, message)
    stamps = []
    for i in range(n):
        ns = t0_ns + i * 100_000_000
        stamps.append(ns)
        c = colour_message(ts, ns, scene["rgb"][i], colour)
        messages.append((ns, topics[0], c.__msgtype__, c))
        if depth is not None:
            dns = ns + int(round(jitter[i] * 1e9))
            messages.append(
                (
                    dns,
                    topics[1],
                    "sensor_msgs/msg/" + ("CompressedImage" if depth.startswith("compressed") else "Image"),
                    depth_message(ts, dns, scene["depth"][i], depth),
                )
            )
        if info:
            m = camera_info(ts, ns, scene["K"], size, model, dist)
            messages.append((ns, topics[2], m.__msgtype__, m))
    write_messages(path, storage, messages + list(more or []))
    return stamps


def write_messages(path: Path, storage: str, messages: list) -> None:
    """(log ns, topic, msgtype, message) tuples, in time order, into a bag of `storage`."""
    ts = _store(storage)
    messages.sort(key=lambda m: m[0])
    if storage == "ros1":
        with Writer1(path) as w:
            conns = {}
            for ns, topic, msgtype, msg in messages:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
                w.write(conns[topic], ns, ts.serialize_ros1(msg, msgtype))
    else:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        folder = path.parent / f".{path.name}.writing" if storage == "mcap" else path
        with Writer2(folder, version=9, storage_plugin=plugin) as w:
            conns = {}
            for ns, topic, msgtype, msg in messages:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
                w.write(conns[topic], ns, ts.serialize_cdr(msg, msgtype))
        if storage == "mcap":  # the bare .mcap file, as Foxglove and `ros2 bag record -s mcap` hand it over
            next(folder.glob("*.mcap")).rename(path)
            for leftover in folder.iterdir():
                leftover.unlink()
            folder.rmdir()


def read_back(path: Path) -> list[tuple[str, int, str, object]]:
    """(topic, header stamp ns, frame id, message) of every message of a bag, in the bag's order."""
    out = []
    with open_bag(path) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out.append((conn.topic, stamp_ns(msg), str(msg.header.frame_id), msg))
    return out


# TUM's bags' Kinect frames below the motion capture's /kinect (any fixed transforms do for the tests)
TUM_CHAIN = (("/kinect", "/openni_camera"), ("/openni_camera", "/openni_rgb_frame"),
             ("/openni_rgb_frame", "/openni_rgb_optical_frame"))  # fmt: skip


def tum_chain_poses() -> list[np.ndarray]:
    from cream.data.bag_poses import BODY_TO_OPTICAL
    from cream.data.rigid import quat_to_matrix

    a, b = np.eye(4), np.eye(4)
    a[:3, 3] = [-0.07, 0.02, 0.05]
    b[:3, :3], b[:3, 3] = quat_to_matrix(np.array([0.0, 0.1, 0.0, 0.995])), [0.0, -0.045, 0.0]
    return [a, b, BODY_TO_OPTICAL.copy()]


def tum_tf_messages(groundtruth: Path) -> list:
    """/tf as a TUM bag carries it: /world -> /kinect at each groundtruth.txt stamp (the camera's pose there
    through the Kinect's fixed frames) and those fixed frames repeated at 10 Hz, as ROS 1's
    static_transform_publisher sends them."""
    from cream.data.rigid import quat_to_matrix
    from cream.data.tum import read_poses

    ts, (times, rows) = _store("ros1"), read_poses(groundtruth)
    chain = tum_chain_poses()
    to_optical = chain[0] @ chain[1] @ chain[2]
    out = []
    for t, row in zip(times, rows, strict=True):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_to_matrix(row[3:]), row[:3]
        ns = round(t * 1e9)
        out.append(
            (
                ns,
                "/tf",
                "tf2_msgs/msg/TFMessage",
                tf_message(ts, ns, [("/world", "/kinect", T @ np.linalg.inv(to_optical))]),
            )
        )
    for ns in range(round(times[0] * 1e9) - 10**8, round(times[-1] * 1e9) + 10**8, 10**8):
        edges = [(p, c, T) for (p, c), T in zip(TUM_CHAIN, chain, strict=True)]
        out.append((ns + 1, "/tf", "tf2_msgs/msg/TFMessage", tf_message(ts, ns + 1, edges)))
    return out


def tum_bag_of_folder(folder: Path, path: Path, *, tf: bool = False) -> Path:
    """A TUM-style ROS 1 bag of a TUM sequence folder (cream's tests' make_tum): rgb8 colour on
    /camera/rgb/image_color and 32FC1 depth (the PNG / 5000, in float32 as cream reads the PNG) on
    /camera/depth/image at the rgb.txt / depth.txt stamps; groundtruth.txt beside it as TUM ships it, or
    (tf) the ground truth on the bag's /tf instead (tum_tf_messages) and no file beside it."""
    from cream.data.readers import read_depth, read_rgb

    ts = _store("ros1")
    messages = []
    for list_file, topic in (("rgb.txt", "/camera/rgb/image_color"), ("depth.txt", "/camera/depth/image")):
        for line in (folder / list_file).read_text().splitlines():
            if line.startswith("#") or not line.strip():
                continue
            stamp, name = line.split()
            ns = round(float(stamp) * 1e9)
            if topic.endswith("color"):
                msg = _image(ts, ns, "/openni_rgb_optical_frame", read_rgb(folder / name), "rgb8")
            else:
                msg = _image(ts, ns, "/openni_rgb_optical_frame", read_depth(folder / name, 5000.0), "32FC1")
            messages.append((ns, topic, "sensor_msgs/msg/Image", msg))
    if tf:
        messages += tum_tf_messages(folder / "groundtruth.txt")
    messages.sort(key=lambda m: m[0])
    write_messages(path, "ros1", messages)
    if not tf:
        (path.parent / f"{path.stem}-groundtruth.txt").write_bytes((folder / "groundtruth.txt").read_bytes())
    return path


# ----- poses: nav_msgs/Odometry and tf2_msgs/TFMessage ---------------------------------------------------
def _pose_parts(ts, T: np.ndarray):
    """geometry_msgs Vector3/Point and Quaternion of a 4x4 pose (x, y, z, w as matrix_to_quat gives it)."""
    from cream.pose.trajectory import matrix_to_quat

    q = matrix_to_quat(T[:3, :3])
    Quat = ts.types["geometry_msgs/msg/Quaternion"]
    return [float(v) for v in T[:3, 3]], Quat(x=q[0], y=q[1], z=q[2], w=q[3])


def odometry_message(ts, ns: int, T: np.ndarray, frame: str = "odom", child: str = "base_link"):
    t, q = _pose_parts(ts, T)
    Point, Pose = ts.types["geometry_msgs/msg/Point"], ts.types["geometry_msgs/msg/Pose"]
    PoseCov, TwistCov = (
        ts.types["geometry_msgs/msg/PoseWithCovariance"],
        ts.types["geometry_msgs/msg/TwistWithCovariance"],
    )
    Twist, Vector3 = ts.types["geometry_msgs/msg/Twist"], ts.types["geometry_msgs/msg/Vector3"]
    zero = Vector3(x=0.0, y=0.0, z=0.0)
    return ts.types["nav_msgs/msg/Odometry"](
        header=_header(ts, ns, frame), child_frame_id=child,
        pose=PoseCov(
            pose=Pose(position=Point(x=t[0], y=t[1], z=t[2]), orientation=q), covariance=np.zeros(36)
        ),
        twist=TwistCov(twist=Twist(linear=zero, angular=zero), covariance=np.zeros(36)),
    )  # fmt: skip


def tf_message(ts, ns: int, transforms: list[tuple[str, str, np.ndarray]]):
    """A TFMessage of (parent, child, child's pose in parent) transforms stamped `ns`."""
    Stamped, Transform = (
        ts.types["geometry_msgs/msg/TransformStamped"],
        ts.types["geometry_msgs/msg/Transform"],
    )
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    out = []
    for parent, child, T in transforms:
        t, q = _pose_parts(ts, T)
        move = Transform(translation=Vector3(x=t[0], y=t[1], z=t[2]), rotation=q)
        out.append(Stamped(header=_header(ts, ns, parent), child_frame_id=child, transform=move))
    return ts.types["tf2_msgs/msg/TFMessage"](transforms=out)


def pose_messages(
    storage: str, stamps: list[int], poses: np.ndarray, kind: str = "odometry", **frames
) -> list:
    """(log ns, topic, msgtype, message) of a pose stream at `stamps` (ns): `odometry` on /odom, or `tf` on
    /tf (parent -> child from `frames`, default world -> camera_optical)."""
    ts = _store(storage)
    out = []
    for ns, T in zip(stamps, poses, strict=True):
        if kind == "odometry":
            out.append((ns, "/odom", "nav_msgs/msg/Odometry", odometry_message(ts, ns, T, **frames)))
        else:
            edge = (frames.get("parent", "world"), frames.get("child", "camera_optical"), T)
            out.append((ns, "/tf", "tf2_msgs/msg/TFMessage", tf_message(ts, ns, [edge])))
    return out
