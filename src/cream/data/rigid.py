"""Rigid motions: unit quaternions (x, y, z, w) as rotation matrices, slerp, and a camera-to-world pose
interpolated at a time from a stamped series (TUM's groundtruth.txt, a bag's odometry or tf)."""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    dot = float(q0 @ q1)
    if dot < 0:  # the shorter way round
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)


def pose_at(times: np.ndarray, poses: np.ndarray, t: float, max_gap: float) -> np.ndarray:
    """The pose (4,4) at time t of a series of `tx ty tz qx qy qz qw` rows (N,7) at increasing `times`,
    interpolated (linear translation, slerp rotation) between the two rows around t if they are at most
    max_gap apart; NaN where the series has no pose at t (outside it, or in a longer gap)."""
    out = np.full((4, 4), np.nan)
    k = int(np.searchsorted(times, t))
    if k < len(times) and times[k] == t:
        lo = hi = k
    elif 0 < k < len(times) and times[k] - times[k - 1] <= max_gap:
        lo, hi = k - 1, k
    else:
        return out
    s = 0.0 if lo == hi else (t - times[lo]) / (times[hi] - times[lo])
    out[:] = np.eye(4)
    out[:3, 3] = (1 - s) * poses[lo, :3] + s * poses[hi, :3]
    out[:3, :3] = quat_to_matrix(slerp(poses[lo, 3:], poses[hi, 3:], s))
    return out
