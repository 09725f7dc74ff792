"""cream.video.given_poses: TUM groundtruth.txt and KITTI odometry poses read as camera-to-world T_wc in
OpenCV axes, and the relative poses T_target_to_source = inv(T_wc_source) @ T_wc_target, on hand-made
files."""

from __future__ import annotations

import math

import numpy as np

from cream.video.given_poses import kitti_T_wc, relative_poses, tum_T_wc


def test_tum_groundtruth_is_camera_to_world(tmp_path):
    """Both frames turned 90 degrees about the world z (quaternion x y z w), so the camera's x axis (right)
    points along the world's y and its z (forward) stays the world's z; frame 1 is 1 m further along it."""
    s = math.sin(math.pi / 4)
    path = tmp_path / "groundtruth.txt"
    path.write_text(
        f"# timestamp tx ty tz qx qy qz qw\n1.0 0.5 0.0 0.0 0 0 {s} {s}\n1.1 0.5 0.0 1.0 0 0 {s} {s}\n"
    )
    times, T_wc = tum_T_wc(path)
    assert np.allclose(times, [1.0, 1.1])
    assert T_wc.shape == (2, 4, 4)
    assert np.allclose(T_wc[0] @ [0, 0, 0, 1], [0.5, 0, 0, 1])  # the camera centre in the world
    assert np.allclose(T_wc[0, :3, :3] @ [1, 0, 0], [0, 1, 0])  # camera x (right) -> world y
    T = relative_poses(T_wc, 0, [1])[0]
    # a point 3 m ahead of camera 0 is 2 m ahead of camera 1
    assert np.allclose(T @ [0, 0, 3, 1], [0, 0, 2, 1])
    assert np.allclose(T, np.linalg.inv(T_wc[1]) @ T_wc[0])


def test_kitti_odometry_poses_are_row_major_3x4_camera_to_world(tmp_path):
    """The 4th, 8th and 12th numbers are the translation; frame 1 is 2 m forward (camera z) and turned 0.1 rad
    to the right (about camera y, which points down)."""
    c, s = math.cos(0.1), math.sin(0.1)
    path = tmp_path / "00.txt"
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" + f"{c} 0 {s} 0.0 0 1 0 0 {-s} 0 {c} 2.0\n")
    T_wc = kitti_T_wc(path)
    assert T_wc.shape == (2, 4, 4)
    assert np.allclose(T_wc[0], np.eye(4))
    assert np.allclose(T_wc[1, :3, 3], [0, 0, 2]) and np.allclose(T_wc[1, 3], [0, 0, 0, 1])
    assert np.allclose(T_wc[1, :3, :3] @ [0, 0, 1], [s, 0, c])  # forward turns towards +x (right)
    T = relative_poses(T_wc, 0, [1])[0]
    point = np.array([0.0, 0.0, 5.0, 1.0])  # 5 m ahead of camera 0: 3 m ahead of camera 1, a little left
    moved = T @ point
    assert np.allclose(moved, np.linalg.inv(T_wc[1]) @ point)
    assert moved[0] < 0 and abs(np.hypot(moved[0], moved[2]) - 3) < 1e-9


def test_another_kitti_camera_is_offset_in_camera_0s_frame(tmp_path):
    path = tmp_path / "00.txt"
    path.write_text("1 0 0 1 0 1 0 0 0 0 1 0\n")
    T_cam0_cam2 = np.eye(4)
    T_cam0_cam2[0, 3] = -0.06  # the colour camera about 6 cm to camera 0's left
    T_wc = kitti_T_wc(path, T_cam0_cam2)
    assert np.allclose(T_wc[0, :3, 3], [0.94, 0, 0])


def test_relative_poses_take_every_offset():
    T_wc = np.tile(np.eye(4), (4, 1, 1))
    T_wc[:, 2, 3] = [0.0, 1.0, 2.0, 3.0]  # moving forward 1 m a frame
    rel = relative_poses(T_wc, 1, [-1, 1, 2])
    assert rel.shape == (3, 4, 4)
    assert np.allclose(rel[:, 2, 3], [1.0, -1.0, -2.0])  # target points sit behind the sources ahead
