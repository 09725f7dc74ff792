"""Tracking robustness of the built-in RGB-D odometry with ground-truth depth over synthetic SLAM sequences.

Usage: python benchmarks/slam_tracking.py [ROOMS] [FRAMES] [METHOD] [GAZE]   (defaults: 12 300 rgbd objects)
Per test room: metres walked, lost frames and the SE(3) ATE against the ground truth; then the median and
maximum ATE. Needs the slam extra (evo).
"""

from __future__ import annotations

import logging
import sys

import numpy as np

from cream.pose.ate import ate
from cream.pose.odometry import rgbd_odometry
from cream.pose.sources import synthetic
from cream.settings.slam_keys import sequence_settings


def main() -> None:
    rooms, frames = (int(a) for a in (sys.argv[1:3] + ["12", "300"][len(sys.argv[1:3]) :]))
    method = sys.argv[3] if len(sys.argv) > 3 else "rgbd"
    gaze = sys.argv[4] if len(sys.argv) > 4 else "objects"
    logging.getLogger("cream.pose.odometry").setLevel(logging.ERROR)
    errors = []
    for room in range(rooms):
        cfg = dict(
            seed=0, height=120, width=160, frames=frames, fps=30.0, split="test", scene=room, gaze=gaze
        )
        seq = synthetic(sequence_settings({"source": "synthetic", **cfg}))
        run = rgbd_odometry(seq.frames(), seq.gt_depths(), seq.K, seq.timestamps, seq.gt.poses[0], method)
        walked = float(np.linalg.norm(np.diff(seq.gt.poses[:, :3, 3], axis=0), axis=1).sum())
        errors.append(ate(run.trajectory, seq.gt).rmse)
        print(
            f"room {room:2d}: {walked:5.2f} m walked, {len(run.lost):3d} lost, ATE {errors[-1]:.4f} m",
            flush=True,
        )
    print(
        f"{method}, gaze={gaze}, {frames} frames: "
        f"median ATE {np.median(errors):.4f} m, max {max(errors):.4f} m"
    )


if __name__ == "__main__":
    main()
