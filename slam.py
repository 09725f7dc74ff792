"""Predicted depth as an RGB-D sensor: `python slam.py ckpt=PATH [sequence.source=tum|kitti_odometry|...]`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("slam")
