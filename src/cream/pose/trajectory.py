"""Trajectories (timestamps + camera-to-world poses) and their two text formats, TUM and KITTI.

TUM: `t tx ty tz qx qy qz qw` per line. KITTI odometry: the top 3x4 of the pose matrix, 12 numbers per line,
one line per frame (times from the sequence's times.txt, or the frame index).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cream.data.kitti import read_kitti_poses
from cream.data.readers import numbers, text_lines
from cream.data.rigid import quat_to_matrix
from cream.data.tum import read_poses
from cream.errors import CreamError
from cream.io import atomic_write_bytes

FORMATS = ("tum", "kitti")
TUM_LINE = "1305031102.175304 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986"


@dataclass
class Trajectory:
    timestamps: np.ndarray  # (N,) seconds, increasing
    poses: np.ndarray  # (N,4,4) camera-to-world

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3, 3]


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix (Shepperd's method: stable for every rotation)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2 * np.sqrt(tr + 1)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[i], q[j], q[k] = s / 4, (R[j, i] + R[i, j]) / s, (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    q = np.asarray(q, np.float64)
    return q if q[3] >= 0 else -q


def read_tum(path: str | Path) -> Trajectory:
    times, values = read_poses(Path(path), TUM_LINE)
    poses = np.tile(np.eye(4), (len(times), 1, 1))
    poses[:, :3, 3] = values[:, :3]
    for n, q in enumerate(values[:, 3:]):
        poses[n, :3, :3] = quat_to_matrix(q)
    return Trajectory(times, poses)


def read_kitti(path: str | Path, timestamps: np.ndarray | None = None) -> Trajectory:
    poses = read_kitti_poses(path)  # one reader of the format: cream.data.kitti's
    if timestamps is None:
        timestamps = np.arange(len(poses), dtype=np.float64)
    elif len(timestamps) != len(poses):
        raise CreamError(f"{path} has {len(poses)} poses but its times list {len(timestamps)} timestamps")
    return Trajectory(np.asarray(timestamps, np.float64), poses)


def read_times(path: str | Path) -> np.ndarray:
    """A KITTI times.txt: one finite time in seconds per line."""
    return np.asarray(
        [numbers(path, n, parts, "0.000000e+00", 1, what="time")[0] for n, parts in text_lines(path)],
        np.float64,
    )


def detect_format(path: str | Path) -> str:
    """'tum' (8 fields per line) or 'kitti' (12), from the first data line."""
    for number, parts in text_lines(path):
        if len(parts) == 8:
            return "tum"
        if len(parts) == 12:
            return "kitti"
        raise CreamError(
            f"{path}:{number}: {len(parts)} fields: neither TUM (8 fields: '{TUM_LINE}') "
            "nor KITTI (12 numbers: the 3x4 pose); pass the format or fix the file"
        )
    raise CreamError(f"trajectory file {path} holds no poses")


def read_trajectory(path: str | Path, fmt: str = "auto", timestamps: np.ndarray | None = None) -> Trajectory:
    if fmt not in ("auto", *FORMATS):
        raise CreamError(f"unknown trajectory format '{fmt}' (valid: auto, {', '.join(FORMATS)})")
    fmt = detect_format(path) if fmt == "auto" else fmt
    return read_tum(path) if fmt == "tum" else read_kitti(path, timestamps)


def format_tum(traj: Trajectory) -> str:
    lines = []
    for t, T in zip(traj.timestamps, traj.poses, strict=True):
        q = matrix_to_quat(T[:3, :3])
        lines.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in (*T[:3, 3], *q)))
    return "\n".join(lines) + "\n"


def format_kitti(traj: Trajectory) -> str:
    return "\n".join(" ".join(f"{v:.9e}" for v in T[:3, :].ravel()) for T in traj.poses) + "\n"


def write_trajectory(path: str | Path, traj: Trajectory, fmt: str = "tum") -> Path:
    text = format_tum(traj) if fmt == "tum" else format_kitti(traj)
    return atomic_write_bytes(path, text.encode())
