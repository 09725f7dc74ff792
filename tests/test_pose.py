"""Trajectories, ATE, odometry, sequence sources and the ORB-SLAM2 folder, on tiny synthetic sequences."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cream.data.synthetic import WorldSpec, render_scene
from cream.errors import CreamError
from cream.pose import Trajectory, ate, mono_odometry, read_trajectory, rgbd_odometry, write_trajectory
from cream.pose.orbslam import write_orbslam_folder
from cream.pose.sources import load_sequence
from cream.pose.trajectory import matrix_to_quat
from cream.settings.slam_keys import sequence_settings
from helpers.cli import run_cli
from helpers.data import kitti_odometry_of_scene, tum_folder_of_scene

pytest.importorskip("evo")
SYN = dict(source="synthetic", seed=0, height=96, width=128, frames=24, fps=30.0, split="test", scene=0)


@pytest.fixture(scope="module")
def seq():
    return load_sequence(sequence_settings(SYN))


def random_traj(n: int = 20, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        rvec = rng.normal(0, 1.0, 3)
        poses[i, :3, :3] = cv2.Rodrigues(rvec)[0]
        poses[i, :3, 3] = np.cumsum(rng.normal(0, 0.1, (n, 3)), 0)[i]
    return Trajectory(np.arange(n) / 30.0 + 100.0, poses)


def transform(traj: Trajectory, scale: float = 1.0) -> Trajectory:
    S = np.eye(4)
    S[:3, :3] = cv2.Rodrigues(np.array([0.3, -1.1, 0.7]))[0]
    S[:3, 3] = [2.0, -1.0, 0.5]
    poses = traj.poses.copy()
    poses[:, :3, 3] *= scale
    return Trajectory(traj.timestamps.copy(), np.einsum("ij,njk->nik", S, poses))


@pytest.mark.parametrize("fmt", ["tum", "kitti"])
def test_pose_files_round_trip(tmp_path, fmt):
    traj = random_traj()
    path = write_trajectory(tmp_path / f"t.{fmt}.txt", traj, fmt)
    back = read_trajectory(path, "auto", traj.timestamps if fmt == "kitti" else None)
    assert np.allclose(back.poses, traj.poses, atol=1e-6)
    assert np.allclose(back.timestamps, traj.timestamps, atol=1e-6)


def test_quaternion_of_half_turns():
    for axis in np.eye(3):
        R = cv2.Rodrigues(axis * np.pi)[0]
        q = matrix_to_quat(R)
        assert np.isclose(np.linalg.norm(q), 1) and np.isclose(abs(q[:3] @ axis), 1)


def test_ate_zero_after_known_rigid_and_similarity_transform():
    traj = random_traj()
    assert ate(transform(traj), traj, "se3").rmse < 1e-6
    scaled = ate(transform(traj, 0.37), traj, "sim3")
    assert scaled.rmse < 1e-6 and np.isclose(scaled.scale, 1 / 0.37, rtol=1e-6)
    assert ate(transform(traj, 0.37), traj, "se3").rmse > 0.01  # metric alignment must not fix the scale


def test_bad_trajectory_inputs_fail_with_one_line(tmp_path):
    traj = random_traj()
    bad = tmp_path / "bad.txt"
    bad.write_text("1.0 2.0 3.0 4.0 5.0\n")
    with pytest.raises(CreamError, match="neither TUM") as err:
        read_trajectory(bad)
    assert "\n" not in str(err.value)
    tum = write_trajectory(tmp_path / "t.txt", traj)
    with pytest.raises(CreamError, match="12 numbers"):
        read_trajectory(tum, "kitti")
    late = Trajectory(traj.timestamps + 50.0, traj.poses)
    with pytest.raises(CreamError, match="associate within") as err:
        ate(late, traj)
    assert "\n" not in str(err.value)


def _corrupt(path, line: int, field: int, value: str) -> None:
    """Set one field (1-based) of one line (1-based) of a text file."""
    lines = path.read_text().splitlines()
    fields = lines[line - 1].split()
    fields[field - 1] = value
    lines[line - 1] = " ".join(fields)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("fmt", "field", "value", "needle"),
    [
        ("tum", 3, "nan", ":4: field 3 is nan: every timestamp and pose value must be a finite number"),
        ("tum", 7, "inf", ":4: field 7 is inf"),
        ("tum", 2, "1.0e", ":4: field 2 '1.0e' is not a number"),
        ("kitti", 4, "-inf", ":4: field 4 is -inf: every pose value must be a finite number"),
        ("kitti", 12, "NaN", ":4: field 12 is NaN"),
        ("kitti", 1, "x", ":4: field 1 'x' is not a number"),
    ],
)
def test_non_finite_or_non_numeric_pose_values_name_file_and_line(tmp_path, fmt, field, value, needle):
    traj = random_traj()
    path = write_trajectory(tmp_path / "t.txt", traj, fmt)
    _corrupt(path, 4, field, value)
    with pytest.raises(CreamError, match=f"t.txt{needle}.*; expected lines like") as err:
        read_trajectory(path, "auto", traj.timestamps if fmt == "kitti" else None)
    assert "\n" not in str(err.value)


def test_zero_quaternion_and_non_utf8_trajectories(tmp_path):
    path = write_trajectory(tmp_path / "t.txt", random_traj(), "tum")
    for k in (5, 6, 7, 8):
        _corrupt(path, 2, k, "0")
    with pytest.raises(CreamError, match="t.txt:2: quaternion 0 0 0 0 has zero length"):
        read_trajectory(path)
    path.write_bytes(b"# \x80\n" + path.read_bytes())
    with pytest.raises(CreamError, match="t.txt:1: byte 0x80 is not UTF-8 text"):
        read_trajectory(path)


def test_ate_of_an_estimate_with_a_nan_pose_is_one_line():
    traj = random_traj()
    poses = traj.poses.copy()
    poses[5, 1, 3] = np.nan
    with pytest.raises(CreamError, match="1 non-finite pose\\(s\\) \\(nan/inf\\), the first at index 5"):
        ate(Trajectory(traj.timestamps, poses), traj)


@pytest.mark.slow
def test_ate_cli_with_a_nan_line_exits_2_with_one_line(tmp_path, data_dir):
    traj = random_traj()
    ref = write_trajectory(tmp_path / "ref.txt", traj, "tum")
    est = write_trajectory(tmp_path / "est.txt", transform(traj), "tum")
    _corrupt(est, 7, 2, "nan")
    proc = run_cli(["ate.py", f"est={est}", f"ref={ref}"], tmp_path, data_dir)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {est}:7: field 2 is nan"), proc.stderr
    assert "RuntimeWarning" not in proc.stderr and "not moving" not in proc.stderr


@pytest.mark.parametrize(("method", "bound"), [("rgbd", 0.005), ("icp", 0.005), ("rgb", 0.15)])
def test_rgbd_odometry_with_ground_truth_depth_is_accurate(seq, method, bound):
    run = rgbd_odometry(seq.frames(), seq.gt_depths(), seq.K, seq.timestamps, seq.gt.poses[0], method=method)
    assert run.lost == [] and len(run.trajectory) == len(seq)
    assert (
        ate(run.trajectory, seq.gt).rmse < bound
    )  # metres, over ~22 cm of motion (rgb: photometric only, weak at 128x96)


def test_lost_track_is_reported_and_the_run_goes_on(seq):
    depths = list(seq.gt_depths())
    depths[10] = np.zeros_like(depths[10])  # no depth at all: the odometry cannot track frame 10
    run = rgbd_odometry(seq.frames(), depths, seq.K, seq.timestamps, seq.gt.poses[0])
    assert 10 in run.lost and len(run.trajectory) == len(seq)
    assert run.summary()["lost"] == len(run.lost)


def test_unknown_gaze_is_one_line():
    with pytest.raises(CreamError, match="unknown sequence.gaze 'up'"):
        load_sequence(sequence_settings({**SYN, "gaze": "up"}))


def test_a_step_faster_than_max_speed_counts_as_lost(seq):
    speed = np.linalg.norm(np.diff(seq.gt.poses[:, :3, 3], axis=0), axis=1) * seq.fps  # m/s into each frame
    bound = float(np.median(speed))  # the walk slows down: the first half of its steps are faster
    start = seq.gt.poses[0]
    run = rgbd_odometry(seq.frames(), seq.gt_depths(), seq.K, seq.timestamps, start, max_speed=bound)
    fast = {i + 1 for i, v in enumerate(speed) if v > bound * 1.02}
    slow = {i + 1 for i, v in enumerate(speed) if v < bound * 0.98}
    assert fast and slow and fast <= set(run.lost) and not slow & set(run.lost)


@pytest.mark.slow
def test_ground_truth_depth_tracks_a_ten_second_walk():
    """300 frames of a SLAM sequence (test room 2, where the training heading sweep faced a bare wall and
    every odometry drifted by metres): with ground-truth depth the RGB-D odometry never loses track."""
    long = load_sequence(sequence_settings({**SYN, "frames": 300, "scene": 2}))
    run = rgbd_odometry(long.frames(), long.gt_depths(), long.K, long.timestamps, long.gt.poses[0])
    assert run.lost == [] and ate(run.trajectory, long.gt).rmse < 0.02  # metres, over ~3.7 m walked


def test_monocular_baseline_needs_scale_alignment(seq):
    run = mono_odometry(seq.frames(), seq.K, seq.timestamps, seq.gt.poses[0])
    assert len(run.trajectory) == len(seq)
    sim3 = ate(run.trajectory, seq.gt, "sim3")
    assert sim3.rmse < 0.1 and sim3.scale < 0.5  # unit-length steps vs ~1 cm per frame


def test_orbslam_folder_and_yaml_are_consistent(tmp_path, seq):
    frames = zip(seq.frames(), seq.gt_depths(), strict=True)
    summary = write_orbslam_folder(tmp_path / "o", frames, seq.timestamps, seq.K, seq.fps, 10.0)
    folder = tmp_path / "o"
    fs = cv2.FileStorage(str(folder / "orbslam2.yaml"), cv2.FILE_STORAGE_READ)
    factor = fs.getNode("DepthMapFactor").real()
    assert factor == summary["depth_map_factor"] and 10.0 * factor <= 65535
    for key, value in {"fx": seq.K[0, 0], "fy": seq.K[1, 1], "cx": seq.K[0, 2], "cy": seq.K[1, 2]}.items():
        assert np.isclose(fs.getNode(f"Camera.{key}").real(), value, atol=1e-5)
    assert fs.getNode("Camera.width").real() == 128 and fs.getNode("Camera.height").real() == 96
    for key in ("Camera.k1", "Camera.bf", "Camera.fps", "Camera.RGB", "ThDepth", "ORBextractor.nFeatures"):
        assert not fs.getNode(key).empty(), key
    lines = (folder / "associations.txt").read_text().splitlines()
    assert len(lines) == len(seq)
    for line, t, gt in zip(lines, seq.timestamps, seq.gt_depths(), strict=True):
        t_rgb, rgb, t_d, depth = line.split()
        assert float(t_rgb) == pytest.approx(t, abs=1e-6) and float(t_d) == pytest.approx(t, abs=1e-6)
        assert (folder / rgb).is_file()
        raw = cv2.imread(str(folder / depth), cv2.IMREAD_UNCHANGED)
        assert raw.dtype == np.uint16 and np.abs(raw / factor - gt).max() <= 0.5 / factor + 1e-6
    assert summary["command"] in (folder / "run_orbslam2.sh").read_text()
    assert summary["command"].startswith("./Examples/RGB-D/rgbd_tum Vocabulary/ORBvoc.txt ")


def test_tum_source_reads_pairs_poses_and_intrinsics(tmp_path):
    s = render_scene(
        WorldSpec(height=48, width=64, frames_per_scene=6, fps=30.0, scenes=(("test", 1),)), "test", 0
    )
    folder = tum_folder_of_scene(tmp_path, s)
    seq = load_sequence(
        sequence_settings(
            {
                "source": "tum",
                "root": str(tmp_path),
                "name": folder.name,
                "intrinsics": None,
                "depth_scale": 5000.0,
                "max_dt": 0.02,
                "limit": None,
            }
        )
    )
    assert len(seq) == 6 and np.isclose(seq.K[0, 0], 517.306408)
    assert np.allclose(seq.gt.poses, s["poses"], atol=1e-6)
    assert np.abs(next(seq.gt_depths()) - s["depth"][0]).max() < 1e-3
    broken = tum_folder_of_scene(tmp_path / "b", s, drop=3)
    with pytest.raises(CreamError, match="missing"):
        load_sequence(
            sequence_settings(
                {
                    "source": "tum",
                    "root": str(tmp_path / "b"),
                    "name": broken.name,
                    "intrinsics": None,
                    "depth_scale": 5000.0,
                    "max_dt": 0.02,
                    "limit": None,
                }
            )
        )
    with pytest.raises(CreamError, match="within 0.001 s"):
        load_sequence(
            sequence_settings(
                {
                    "source": "tum",
                    "root": str(tmp_path),
                    "name": folder.name,
                    "intrinsics": None,
                    "depth_scale": 5000.0,
                    "max_dt": 0.001,
                    "limit": None,
                }
            )
        )


def test_kitti_odometry_source(tmp_path):
    s = render_scene(
        WorldSpec(height=48, width=64, frames_per_scene=4, fps=10.0, scenes=(("test", 1),)), "test", 0
    )
    folder = kitti_odometry_of_scene(tmp_path, s)
    calib = (folder / "calib.txt").read_text()
    P2 = np.c_[s["K"], [44.0, 0.2, 0.003]]
    offset = np.eye(4)
    offset[:3, 3] = np.linalg.solve(s["K"].astype(np.float64), P2[:, 3])
    cam0 = Trajectory(s["timestamps"], s["poses"] @ offset)
    seq = load_sequence(
        sequence_settings({"source": "kitti_odometry", "root": str(tmp_path), "name": "05", "limit": None})
    )
    assert len(seq) == 4 and np.allclose(seq.K, s["K"], atol=1e-4) and np.isclose(seq.baseline_m, 0.54)
    assert np.allclose(seq.gt.poses, s["poses"], atol=1e-5) and seq.depth is None
    assert not np.allclose(cam0.poses, s["poses"], atol=1e-2)  # the lever arm is really there
    odo = {"source": "kitti_odometry", "root": str(tmp_path), "name": "05", "limit": None}
    good = calib.splitlines()
    (folder / "calib.txt").write_text(
        "\n".join([*good[:2], good[2].replace(good[2].split()[4], "nan"), good[3]])
    )
    with pytest.raises(CreamError, match="calib.txt:3: field 4 is nan: every calibration value"):
        load_sequence(sequence_settings(odo))
    (folder / "calib.txt").write_text("\n".join(good[1:]))
    with pytest.raises(CreamError, match="calib.txt: no 'P0:' line with 12 numbers \\(the camera the poses"):
        load_sequence(sequence_settings(odo))
    (folder / "calib.txt").write_text(calib)
    times = (folder / "times.txt").read_text()
    (folder / "times.txt").write_text(times.replace(times.split()[2], "0.2s"))
    with pytest.raises(CreamError, match="times.txt:3: field 1 '0.2s' is not a number"):
        load_sequence(sequence_settings(odo))
    (folder / "times.txt").write_text(times)
    (folder / "image_2" / "000002.png").unlink()
    with pytest.raises(CreamError, match="000002.png"):
        load_sequence(sequence_settings(odo))


@pytest.mark.parametrize(("key", "value"), [("frames", 0), ("frames", 1), ("frames", "many"), ("limit", 0)])
def test_a_sequence_of_fewer_than_two_frames_is_one_line(key, value):
    source = {**SYN, key: value} if key == "frames" else {"source": "tum", "root": "/nowhere", "limit": value}
    with pytest.raises(CreamError, match=rf"sequence.{key} must be an integer >= 2 .*got {value!r}"):
        load_sequence(sequence_settings(source))
