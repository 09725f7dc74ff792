"""The SLAM application: trajectories, ATE (evo), RGB-D and monocular odometry, ORB-SLAM2 sequences."""

from cream.pose.ate import AteResult, ate, local_scale
from cream.pose.odometry import OdometryRun, mono_odometry, rgbd_odometry
from cream.pose.trajectory import Trajectory, detect_format, read_trajectory, write_trajectory

__all__ = [
    "AteResult",
    "OdometryRun",
    "Trajectory",
    "ate",
    "detect_format",
    "local_scale",
    "mono_odometry",
    "read_trajectory",
    "rgbd_odometry",
    "write_trajectory",
    # the modules other packages may import (cream.pose.<module>); any other module is the package's own
    "ate",
    "odometry",
    "orbslam",
    "orbslam3",
    "slam_backends",
    "sources",
    "trajectory",
    "vocabulary",
]
