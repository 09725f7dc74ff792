"""Sequences for the SLAM task: a TUM RGB-D folder, a KITTI odometry sequence, a ROS bag, or the synthetic
world.

A Sequence holds frame paths (or arrays), timestamps, intrinsics, the ground-truth trajectory where there is
one and ground-truth depth where there is one (TUM, synthetic; KITTI odometry has none).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import KW_ONLY, dataclass
from pathlib import Path

import numpy as np

from cream.data.bag_source import BagSource
from cream.data.kitti import Calibration, read_calib
from cream.data.readers import read_depth, read_rgb, require_file
from cream.data.rigid import pose_at
from cream.data.synthetic import WorldSpec, render_scene
from cream.data.transforms import intrinsics_matrix
from cream.data.tum import FREIBURG, associate, read_poses, read_stamped
from cream.errors import CreamError
from cream.pose.trajectory import Trajectory, read_kitti, read_times
from cream.registry import Registry
from cream.settings.slam_keys import SequenceSettings


@dataclass
class Sequence:
    name: str
    timestamps: np.ndarray  # (N,)
    K: np.ndarray  # (3,3) of the frames as stored
    _: KW_ONLY  # the fields below take keywords
    rgb: list  # paths or (H,W,3) uint8 arrays
    depth: list | None  # ground-truth depth: paths (TUM PNG / depth_scale) or (H,W) arrays, metres
    gt: Trajectory | None
    fps: float
    depth_scale: float = 5000.0
    baseline_m: float = 0.0  # stereo baseline (KITTI) for ORB-SLAM2's Camera.bf; 0 where unknown
    max_speed: float = 3.0  # m/s: faster odometry steps count as lost track (hand-held; KITTI's car 40)

    def __len__(self) -> int:
        return len(self.timestamps)

    def frame(self, i: int) -> np.ndarray:
        item = self.rgb[i]
        return item if isinstance(item, np.ndarray) else read_rgb(item)

    def frames(self) -> Iterator[np.ndarray]:
        return (self.frame(i) for i in range(len(self)))

    def gt_depths(self) -> Iterator[np.ndarray]:
        if self.depth is None:
            raise CreamError(f"sequence {self.name} has no ground-truth depth")
        for d in self.depth:
            yield d if isinstance(d, np.ndarray) else read_depth(d, self.depth_scale)


def synthetic(cfg: SequenceSettings) -> Sequence:
    spec = WorldSpec(
        seed=cfg.seed,
        height=cfg.height,
        width=cfg.width,
        frames_per_scene=cfg.frames,
        fps=cfg.fps,
        scenes=((cfg.split, cfg.scene + 1),),
        gaze=cfg.gaze,
    )
    s = render_scene(spec, cfg.split, cfg.scene)
    gt = Trajectory(s["timestamps"], s["poses"].astype(np.float64))
    name = f"synthetic_{cfg.split}{cfg.scene}"
    return Sequence(
        name=name,
        timestamps=s["timestamps"],
        K=s["K"].astype(np.float64),
        rgb=list(s["rgb"]),
        depth=list(s["depth"]),
        gt=gt,
        fps=spec.fps,
    )


def _check_files(paths: list[Path], folder: Path) -> None:
    gone = [str(p) for p in paths if not p.is_file()]
    if gone:
        more = f" (+{len(gone) - 1} more)" if len(gone) > 1 else ""
        raise CreamError(f"sequence {folder}: {len(gone)} listed frame(s) missing, first {gone[0]}{more}")


def tum(cfg: SequenceSettings) -> Sequence:
    folder = Path(cfg.root) / cfg.name
    if not (folder / "rgb.txt").is_file():
        raise CreamError(
            f"no TUM sequence at {folder}: expected rgb/, depth/, rgb.txt, depth.txt, groundtruth.txt"
        )
    rgb_t, rgb_f = read_stamped(folder / "rgb.txt", 2, "1305031102.175304 rgb/1305031102.175304.png")
    dep_t, dep_f = read_stamped(folder / "depth.txt", 2, "1305031102.160407 depth/1305031102.160407.png")
    pairs = associate(rgb_t, dep_t, cfg.max_dt)
    if not pairs:
        raise CreamError(f"{folder}: no rgb.txt timestamp is within {cfg.max_dt} s of a depth.txt one")
    pairs = pairs[: cfg.limit] if cfg.limit else pairs
    rgb = [folder / rgb_f[i][0] for i, _ in pairs]
    depth = [folder / dep_f[j][0] for _, j in pairs]
    _check_files(rgb + depth, folder)
    times = rgb_t[[i for i, _ in pairs]]
    gt = None
    if (folder / "groundtruth.txt").is_file():
        gt_t, values = read_poses(folder / "groundtruth.txt")
        gt = Trajectory(times, np.stack([pose_at(gt_t, values, float(t), 0.1) for t in times]))
    if cfg.intrinsics:
        K = intrinsics_matrix(*cfg.intrinsics)
    else:
        key = next((k for k in FREIBURG if k in folder.name), None)
        if key is None:
            raise CreamError(
                f"cannot tell the camera of {folder} (no freiburg1/2/3 in its name): set sequence.intrinsics"
            )
        K = intrinsics_matrix(*FREIBURG[key])
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 30.0
    return Sequence(
        name=folder.name,
        timestamps=times,
        K=K,
        rgb=rgb,
        depth=depth,
        gt=gt,
        fps=fps,
        depth_scale=cfg.depth_scale,
    )


def _cam0_to_cam2(calib: Calibration, K: np.ndarray) -> np.ndarray:
    """The pose of camera 2 (image_2) in camera 0's frame. The ground-truth poses are camera 0's (the left
    grey camera); the rectified cameras share one orientation, and P_i = K_i [I | t_i] puts camera i's
    centre at -t_i, so the colour camera sits about 6 cm to cam0's left: a lever arm the SE(3) alignment
    cannot remove once the car turns."""
    P0 = calib.require("P0", 12, "the camera the poses are of").reshape(3, 4)
    P2 = calib.require("P2", 12).reshape(3, 4)
    t = np.linalg.solve(K, P2[:, 3]) - np.linalg.solve(P0[:, :3], P0[:, 3])
    T = np.eye(4)
    T[:3, 3] = -t
    return T


def kitti_odometry(cfg: SequenceSettings) -> Sequence:
    """<root>/sequences/<seq>/{image_2/*.png, times.txt, calib.txt}, <root>/poses/<seq>.txt (00-10 only)."""
    root, seq = Path(cfg.root), cfg.name
    folder = root / "sequences" / seq
    times_file = require_file(
        folder / "times.txt", "KITTI odometry times.txt", "expected sequences/<seq>/times.txt"
    )
    times = read_times(times_file)
    calib_file = folder / "calib.txt"
    calib = read_calib(calib_file)
    P2 = calib.require("P2", 12, "the left colour camera's projection").reshape(3, 4)
    K = P2[:, :3].copy()
    baseline = 0.0
    if "P3" in calib:
        baseline = abs(calib.require("P3", 12).reshape(3, 4)[0, 3] - P2[0, 3]) / K[0, 0]
    rgb = [folder / "image_2" / f"{i:06d}.png" for i in range(len(times))]
    _check_files(rgb, folder)
    gt = None
    pose_file = root / "poses" / f"{seq}.txt"
    if pose_file.is_file():
        cam0 = read_kitti(pose_file, times)
        gt = Trajectory(cam0.timestamps, cam0.poses @ _cam0_to_cam2(calib, K))
    n = cfg.limit or len(times)
    gt = Trajectory(gt.timestamps[:n], gt.poses[:n]) if gt is not None else None
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 10.0
    return Sequence(
        name=f"kitti_{seq}",
        timestamps=times[:n],
        K=K,
        rgb=rgb[:n],
        depth=None,
        gt=gt,
        fps=fps,
        baseline_m=baseline,
        max_speed=40.0,
    )


class BagFrames:
    """The colour (or depth) of a bag's paired frames, decoded when asked for (a long recording is never held
    in memory); the last frame is kept, so colour and depth of one frame decode once."""

    def __init__(self, source: BagSource, records: list, *, part: str, last: list) -> None:
        self.source, self.records, self.part, self.last = source, records, part, last

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, i: int) -> np.ndarray:
        if self.last[0] != i:
            self.last[:] = [i, self.source.load(self.records[i])]
        return getattr(self.last[1], self.part)

    def __iter__(self) -> Iterator[np.ndarray]:
        return (self[i] for i in range(len(self)))


def bag(cfg: SequenceSettings) -> Sequence:
    """A ROS bag's paired colour and depth frames (cream.data.bag_source: topics, encodings, undistortion,
    pairing); the ground-truth trajectory from its pose topic (sequence.pose_topic: odometry or tf, the
    frames it does not reach dropped), none without one."""
    path = Path(cfg.root or ".") / str(cfg.name)
    topics = dict(zip(("colour", "depth", "camera_info"), cfg.topics, strict=True))
    source = BagSource(
        {"path": str(path), "root": str(path.parent), "topics": topics, "max_dt": cfg.max_dt,
         "splits": {"test": [0.0, None]}, "frame_step": 1, "intrinsics": cfg.intrinsics,
         "pose_topic": cfg.pose_topic, "pose_frames": cfg.pose_frames,
         "pose_frame_convention": cfg.pose_frame_convention, "pose_max_gap": cfg.pose_max_gap,
         "node": "sequence"}
    )  # fmt: skip
    records = source.inventory("test").records
    records = records[: cfg.limit] if cfg.limit else records
    if len(records) < 2:
        raise CreamError(f"bag {path}: {len(records)} paired frame(s), odometry needs two")
    times = np.asarray([r.meta["t"] for r in records], np.float64)
    K, _ = source.camera()
    fps = 1.0 / float(np.median(np.diff(times)))
    gt = Trajectory(times, np.stack([r.meta["pose"] for r in records])) if cfg.pose_topic else None
    last: list = [None, None]  # the frame both lists last decoded: (index, Frame)
    return Sequence(
        name=path.stem,
        timestamps=times,
        K=K,
        rgb=BagFrames(source, records, part="rgb", last=last),  # type: ignore[arg-type]
        depth=BagFrames(source, records, part="depth", last=last),  # type: ignore[arg-type]
        gt=gt,
        fps=fps,
    )


SOURCES: Registry[Callable[[SequenceSettings], Sequence]] = Registry(
    "sequence.source", {"synthetic": synthetic, "tum": tum, "kitti_odometry": kitti_odometry, "bag": bag}
)


def load_sequence(cfg: SequenceSettings) -> Sequence:
    """The frames, timestamps, intrinsics and ground truth of a (checked) `sequence` node."""
    return SOURCES.lookup(cfg.source, where="in sequence.source")(cfg)
