"""Camera poses that datasets carry, as camera-to-world 4x4 T_wc in OpenCV camera axes (x right, y down,
z forward), and the relative poses T_target_to_source the warp takes (`regime.video.poses=given`).

- The synthetic world: `poses` (N, 4, 4) of a rendered split are T_wc already (cream.data.synthetic: columns
  of R are the OpenCV camera axes in the z-up world).
- TUM RGB-D groundtruth.txt: `t tx ty tz qx qy qz qw` per line, the colour camera's optical centre and
  orientation in the motion-capture world, camera-to-world; the optical frame is OpenCV's.
- KITTI odometry poses/XX.txt: 12 numbers per line, the top 3x4 of the left grey camera's (camera 0) pose in
  the frame of camera 0 at the first frame, camera-to-world, row by row; camera axes are OpenCV's. Another
  rectified camera's poses (e.g. the colour camera 2) are T_wc @ T_cam0_cam with that camera's pose in
  camera 0's frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cream.pose.trajectory import read_kitti, read_tum


def tum_T_wc(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Timestamps (N,) and T_wc (N, 4, 4) of a TUM groundtruth.txt (or a TUM-format trajectory)."""
    traj = read_tum(path)
    return traj.timestamps, traj.poses


def kitti_T_wc(path: str | Path, T_cam0_cam: np.ndarray | None = None) -> np.ndarray:
    """T_wc (N, 4, 4) of a KITTI odometry poses/XX.txt: camera 0's, or with T_cam0_cam (4, 4), the pose of
    another rectified camera in camera 0's frame, that camera's."""
    poses = read_kitti(path).poses
    return poses if T_cam0_cam is None else poses @ np.asarray(T_cam0_cam, np.float64)


def relative_poses(T_wc: np.ndarray, target: int, offsets: list[int]) -> np.ndarray:
    """T_target_to_source (S, 4, 4) of frame `target` towards frames target + offset, from T_wc (N, 4, 4):
    inv(T_wc[source]) @ T_wc[target]."""
    sources = [target + o for o in offsets]
    return np.stack([np.linalg.inv(T_wc[s]) @ T_wc[target] for s in sources])
