"""Camera poses from a bag: a nav_msgs/Odometry or a tf2_msgs/TFMessage topic (/tf, with the bag's
/tf_static) as camera-to-world T_wc (4, 4) in OpenCV camera axes at each frame's stamp.

Every message adds edges parent -> child to one transform tree: a TransformStamped is the child frame's pose
in its parent (header.frame_id), an Odometry's pose.pose that of child_frame_id in header.frame_id; the
edges of /tf_static are constant. The pose of the child of `frames` (parent, child) in its parent is the
product of the edges along the tree's path between the two, each moving edge interpolated at the frame's
stamp (linear translation, slerp) between its two messages around it when they are at most `max_gap`
apart (cream.data.rigid.pose_at, TUM's rule); a frame outside that gets no pose (NaN). The child's axes:
`optical` (ROS's *_optical_frame: x right, y down, z forward, OpenCV's already) or `body` (REP 103: x
forward, y left, z up), turned to OpenCV's by BODY_TO_OPTICAL. The world's axes are the parent's: relative
poses and an aligned trajectory do not depend on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cream.data.bag_decode import stamp_ns
from cream.data.rigid import pose_at, quat_to_matrix
from cream.errors import CreamError

ODOMETRY = "nav_msgs/msg/Odometry"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")  # tf2's, and ROS 1's older tf (TUM's bags)
POSE_TYPES = (ODOMETRY, *TF_TYPES)
CONVENTIONS = ("optical", "body")
# the optical frame in a REP 103 body frame: its axes (columns) x right = -y, y down = -z, z forward = x
BODY_TO_OPTICAL = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], np.float64)


@dataclass(frozen=True, kw_only=True)
class PoseSpec:
    """Which poses a bag gives: the topic, the frames (None: an Odometry's own), the child's axes, the
    longest gap interpolated across (s), and the node the keys are under (dataset, sequence). `optional`:
    a bag without the topic or the frames gives NaN poses and a warning, and frames without a pose are kept
    (TUM's bags: the rule of its folders without groundtruth.txt)."""

    topic: str
    frames: tuple[str, str] | None = None
    convention: str = "optical"
    max_gap: float = 0.1
    where: str = "dataset"
    optional: bool = False

    @classmethod
    def of(cls, cfg: dict, where: str = "dataset") -> PoseSpec | None:
        """The spec a (checked, plain) dataset or sequence node's pose_* keys give; None without a topic."""
        if not cfg.get("pose_topic"):
            return None
        frames = cfg.get("pose_frames")
        return cls(
            topic=str(cfg["pose_topic"]),
            frames=None if not frames else (str(frames[0]), str(frames[1])),
            convention=str(cfg.get("pose_frame_convention") or "optical"),
            max_gap=float(cfg.get("pose_max_gap", 0.1)),
            where=where,
            optional=bool(cfg.get("pose_optional", False)),
        )


def frame_name(name: Any) -> str:
    return str(name).lstrip("/")  # ROS 1 frame ids often start with '/', tf2's never do


def _row(translation: Any, rotation: Any) -> list[float]:
    return [float(translation.x), float(translation.y), float(translation.z),
            float(rotation.x), float(rotation.y), float(rotation.z), float(rotation.w)]  # fmt: skip


class TfTree:
    """The transform tree of a bag's pose messages: per child frame its parent, and a constant pose (static)
    or the stamped poses (ns, `tx ty tz qx qy qz qw`) it was given. Times are interpolated in seconds from
    the first stamp (an epoch's float seconds would round them to a quarter of a microsecond)."""

    def __init__(self, where: str) -> None:
        self.where = where  # the bag and topic, for messages
        self.parent: dict[str, str] = {}
        self.static: dict[str, list[float]] = {}
        self.samples: dict[str, list[tuple[int, list[float]]]] = {}
        self.origin: int | None = None  # ns: the first stamp
        self.first: tuple[str, str] | None = None  # an Odometry's frames, its default pose_frames
        self._series: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def add(self, parent: Any, child: Any, *, ns: int, row: list[float], static: bool) -> None:
        parent, child = frame_name(parent), frame_name(child)
        if not (np.isfinite(row).all() and np.linalg.norm(row[3:]) > 1e-9):
            raise CreamError(
                f"{self.where}: the transform {parent} -> {child} at {ns * 1e-9:.6f} s is not a pose "
                f"({row}): a translation of finite numbers and a quaternion of non-zero length"
            )
        known = self.parent.setdefault(child, parent)
        if known != parent:
            raise CreamError(
                f"{self.where}: tf frame '{child}' has two parents, '{known}' and '{parent}': a tf tree "
                "gives each frame one (record one tree, or name another pose topic)"
            )
        if static:
            self.static[child] = row
        else:
            self.origin = ns if self.origin is None else self.origin
            self.samples.setdefault(child, []).append((int(ns), row))
        self._series.clear()

    def add_message(self, msg: Any, *, msgtype: str, static: bool) -> None:
        """An Odometry, or each TransformStamped of a TFMessage."""
        if msgtype == ODOMETRY:
            pose = msg.pose.pose
            self.first = self.first or (frame_name(msg.header.frame_id), frame_name(msg.child_frame_id))
            row = _row(pose.position, pose.orientation)
            self.add(msg.header.frame_id, msg.child_frame_id, ns=stamp_ns(msg), row=row, static=False)
            return
        for tf in msg.transforms:
            row = _row(tf.transform.translation, tf.transform.rotation)
            self.add(tf.header.frame_id, tf.child_frame_id, ns=stamp_ns(tf), row=row, static=static)

    def pairs(self) -> str:
        """The edges present, for messages: 'parent->child' (static ones marked)."""
        edges = [f"{p}->{c}" + (" (static)" if c in self.static and c not in self.samples else "")
                 for c, p in self.parent.items()]  # fmt: skip
        return ", ".join(edges) or "none"

    def up(self, frame: str) -> list[str]:
        """`frame` and its ancestors, to the tree's root."""
        chain = [frame]
        while chain[-1] in self.parent and self.parent[chain[-1]] not in chain:
            chain.append(self.parent[chain[-1]])
        return chain

    def path(self, parent: str, child: str) -> tuple[list[str], list[str]] | None:
        """The edges (each named by its child frame) from their common ancestor down to `parent` and down to
        `child`; None where the two are not in one tree."""
        above_p, above_c = self.up(parent), self.up(child)
        common = next((f for f in above_c if f in above_p), None)
        if common is None:
            return None
        return above_p[: above_p.index(common)], above_c[: above_c.index(common)]

    def seconds(self, ns: Any) -> Any:
        """Stamps (ns) as seconds from the tree's first stamp."""
        return (np.asarray(ns, np.int64) - (self.origin or 0)) * 1e-9

    def series(self, child: str) -> tuple[np.ndarray, np.ndarray]:
        """Times (s from the origin, increasing) and rows (N, 7) of a moving edge."""
        if child not in self._series:
            stamps = np.asarray([ns for ns, _ in self.samples[child]], np.int64)
            rows = np.asarray([row for _, row in self.samples[child]], np.float64)
            order = np.argsort(stamps, kind="stable")
            self._series[child] = self.seconds(stamps[order]), rows[order]
        return self._series[child]

    def constant(self, child: str) -> list[float] | None:
        """The one pose of an edge: a static one, or a moving one whose messages (two or more) all give the
        same (ROS 1's static_transform_publisher repeats it on /tf, as TUM's bags do); None: it moves."""
        if child not in self.samples:
            return self.static[child]
        _, rows = self.series(child)
        return rows[0].tolist() if len(rows) > 1 and np.ptp(rows, axis=0).max() == 0 else None

    def edge(self, child: str, t: float, max_gap: float) -> np.ndarray:
        """The pose of `child` in its parent at t (s from the origin; NaN where its messages give none)."""
        row = self.constant(child)
        if row is None:
            return pose_at(*self.series(child), t, max_gap)
        T = np.eye(4)
        T[:3, 3], T[:3, :3] = row[:3], quat_to_matrix(np.asarray(row[3:]))
        return T

    def span(self, edges: list[str]) -> str:
        """The time span of the moving edges on a path, in seconds (for messages)."""
        times = [self.series(c)[0] for c in edges if c in self.samples]
        if not times:
            return "static"
        epoch = (self.origin or 0) * 1e-9
        return f"{epoch + max(t[0] for t in times):.3f}..{epoch + min(t[-1] for t in times):.3f} s"


def frames_of(tree: TfTree, spec: PoseSpec) -> tuple[str, str]:
    """The (parent, child) the poses are of: pose_frames, or an Odometry's own frames."""
    key = f"{spec.where}.pose_frames"
    frames = spec.frames or tree.first
    if frames is None:
        raise CreamError(
            f"{tree.where}: a tf topic holds many transforms, so say which: set {key}=[parent, child] (the "
            f"world frame and the camera's); frame pairs present: {tree.pairs()}"
        )
    return frame_name(frames[0]), frame_name(frames[1])


def poses_at(tree: TfTree, spec: PoseSpec, stamps: np.ndarray) -> np.ndarray:
    """T_wc (N, 4, 4) in OpenCV camera axes at each of `stamps` (ns); NaN where the poses do not reach."""
    parent, child = frames_of(tree, spec)
    found = tree.path(parent, child)
    if found is None:
        raise CreamError(
            f"{tree.where}: no transform from '{parent}' to '{child}' ({spec.where}.pose_frames): name two "
            f"frames of one tree; frame pairs present: {tree.pairs()}"
        )
    to_parent, to_child = found
    axes = BODY_TO_OPTICAL if spec.convention == "body" else np.eye(4)
    out = np.full((len(stamps), 4, 4), np.nan)
    for n, t in enumerate(tree.seconds(stamps)):
        T = np.eye(4)
        for c in reversed(to_child):  # common ancestor -> child
            T = T @ tree.edge(c, float(t), spec.max_gap)
        for c in to_parent:  # parent -> common ancestor
            T = np.linalg.inv(tree.edge(c, float(t), spec.max_gap)) @ T
        out[n] = T @ axes
    return out


def pose_connections(reader: Any, spec: PoseSpec, path: Path, topics_present: str) -> list[Any]:
    """The pose topic's connections and those of the bag's /tf_static (an Odometry's child chains to the
    camera through them); a topic that is missing or of another type is one line listing the topics."""
    key = f"{spec.where}.pose_topic"
    named = [c for c in reader.connections if c.topic == spec.topic]
    if not named and spec.optional:
        return []
    if not named:
        raise CreamError(f"bag {path} has no topic {spec.topic} ({key}); topics present: {topics_present}")
    if named[0].msgtype not in POSE_TYPES:
        raise CreamError(
            f"{key}={spec.topic} is a {named[0].msgtype}, not a nav_msgs/msg/Odometry or "
            f"tf2_msgs/msg/TFMessage; topics present: {topics_present}"
        )
    static = [
        c for c in reader.connections
        if c.msgtype in TF_TYPES and c.topic.endswith("tf_static") and c.topic != spec.topic
    ]  # fmt: skip
    return named + static


def no_overlap(tree: TfTree, spec: PoseSpec, stamps: np.ndarray, what: str) -> CreamError:
    """The line for frames (their stamps, ns) none of which the poses reach."""
    parent, child = frames_of(tree, spec)
    edges = tree.path(parent, child)
    span = tree.span([*edges[0], *edges[1]]) if edges else "none"
    frames = f"{stamps.min() * 1e-9:.3f}..{stamps.max() * 1e-9:.3f} s" if len(stamps) else "none"
    return CreamError(
        f"{tree.where}: no frame of {what} has a pose: the frames span {frames}, the poses "
        f"{parent} -> {child} {span} (interpolated across gaps up to {spec.where}.pose_max_gap="
        f"{spec.max_gap:g} s): check {spec.where}.pose_topic and the stamps, or raise pose_max_gap"
    )
