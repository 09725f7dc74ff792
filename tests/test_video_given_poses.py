"""cream.video.given_poses: TUM groundtruth.txt and KITTI odometry poses read as camera-to-world T_wc in
OpenCV axes, and the relative poses T_target_to_source = inv(T_wc_source) @ T_wc_target, on hand-made
files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cream.errors import CreamError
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


# ----- KITTI raw drives as sequences, with KITTI odometry's poses -------------------------------------------
def _kitti_drive(root, frames: int, listed: list[int]):
    """A raw drive of odometry sequence 04 (2011_09_30_drive_0016_sync, frames 0-270) with `frames` frames on
    disk, its split listing `listed` (shuffled), P_rect_02 6 cm off camera 0, and poses/04.txt."""
    import shutil

    from helpers.data import make_kitti

    make_kitti(root, frames=frames, points=200, sizes={"2011_09_30": (60, 200)})
    src, drive = root / "2011_09_30/2011_09_30_drive_0001_sync", "2011_09_30/2011_09_30_drive_0016_sync"
    shutil.move(src, root / drive)
    calib = root / "2011_09_30/calib_cam_to_cam.txt"
    lines = calib.read_text().splitlines()
    for i, line in enumerate(lines):
        if line.startswith("P_rect_02:"):
            p = [float(v) for v in line.split()[1:]]
            p[3] = 0.06 * p[0]  # camera 2 sits 6 cm left of camera 0: P = K [I | t], t = (0.06, 0, 0)
            lines[i] = "P_rect_02: " + " ".join(f"{v:.6e}" for v in p)
    calib.write_text("\n".join(lines) + "\n")
    order = np.random.default_rng(0).permutation(listed)
    for name in ("train", "val", "test"):
        (root / f"splits/tiny/{name}_files.txt").write_text("".join(f"{drive} {f} l\n" for f in order))
    poses = np.tile(np.eye(4), (271, 1, 1))
    poses[:, 2, 3] = 0.8 * np.arange(271)  # 0.8 m forward (camera z) per frame
    (root / "poses").mkdir()
    (root / "poses/04.txt").write_text(
        "".join(" ".join(f"{v:.6f}" for v in T[:3].ravel()) + "\n" for T in poses)
    )
    return drive, poses


def test_kitti_drives_are_sequences_by_frame_number_with_odometry_poses_of_camera_2(tmp_path):
    import torch

    from cream.data.unlabelled import TrainingFrames
    from cream.data.windows import VideoFrames
    from helpers.data import KITTI_SPLITS, datamodule

    drive, poses = _kitti_drive(tmp_path, frames=6, listed=[0, 1, 2, 4, 5])  # frame 3 is not listed
    over = [
        *KITTI_SPLITS,
        f"dataset.odometry_poses={tmp_path / 'poses'}",
        "dataset/augment=none",
    ]
    dm = datamodule("kitti", tmp_path, *over, "dataset.height=32", "dataset.width=96")
    dm.setup("fit")
    split = dm.datasets["train"]
    split = getattr(split, "split", split)
    cam0_to_cam2 = np.eye(4)
    cam0_to_cam2[0, 3] = -0.06  # [I | -t]
    numbers = split.frame_numbers()
    assert sorted(numbers.tolist()) == [0, 1, 2, 4, 5]
    for i, n in enumerate(numbers):
        assert np.allclose(split.poses[i], poses[n] @ cam0_to_cam2)
    frames = VideoFrames(
        TrainingFrames(split, labelled=len(split), extra=None), offsets=(-1, 1), given_poses=True
    )
    targets = [int(numbers[i]) for i in frames.pool("windows")]
    assert targets == [1]  # 2's and 4's neighbour 3 is not listed; 0 and 5 end the drive
    i = frames.pool("windows")[0]
    sample = frames[i]
    assert torch.allclose(sample["T_wc"].double(), torch.from_numpy(poses[1] @ cam0_to_cam2), atol=1e-5)
    srcs = sample["T_wc_sources"].double()
    assert torch.allclose(srcs[0], torch.from_numpy(poses[0] @ cam0_to_cam2), atol=1e-5)  # frame 0, then 2
    assert torch.allclose(srcs[1], torch.from_numpy(poses[2] @ cam0_to_cam2), atol=1e-5)
    assert sample["window"]


def test_kitti_odometry_poses_of_another_length_or_missing_are_one_line(tmp_path):
    from helpers.data import KITTI_SPLITS, datamodule

    _kitti_drive(tmp_path, frames=3, listed=[0, 1, 2])
    (tmp_path / "poses/04.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    over = [*KITTI_SPLITS, f"dataset.odometry_poses={tmp_path / 'poses'}"]
    with pytest.raises(
        CreamError, match=r"holds 1 poses, but odometry sequence 04 is frames 0-270 .* \(271\)"
    ):
        datamodule("kitti", tmp_path, *over).setup("fit")
    (tmp_path / "poses/04.txt").unlink()
    with pytest.raises(CreamError, match=r"04.txt"):
        datamodule("kitti", tmp_path, *over).setup("fit")
