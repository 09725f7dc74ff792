"""Self-supervision from video (monodepth2's recipe): view-synthesis geometry (geometry.py), the
photometric loss with auto-masking and edge-aware smoothness (photometric.py), a small pose network never
exported with a student (pose_net.py), and the camera-to-world poses of the datasets that carry them
(given_poses.py). One pose convention throughout: T_target_to_source = inv(T_wc_source) @ T_wc_target,
OpenCV camera axes."""

from cream.video.geometry import pose_vec_to_matrix, relative_pose, warp
from cream.video.given_poses import kitti_T_wc, relative_poses, tum_T_wc
from cream.video.photometric import photometric_error, video_loss
from cream.video.pose_net import PoseNet

__all__ = [
    "PoseNet",
    "kitti_T_wc",
    "photometric_error",
    "pose_vec_to_matrix",
    "relative_pose",
    "relative_poses",
    "tum_T_wc",
    "video_loss",
    "warp",
    # the modules other packages may import (cream.video.<module>)
    "geometry",
    "given_poses",
    "photometric",
    "pose_net",
]
