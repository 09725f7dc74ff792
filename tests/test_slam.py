"""slam.py end to end on a tiny synthetic sequence and a TUM folder; ate.py on two trajectory files."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from cream.errors import CreamError
from cream.pose import Trajectory, write_trajectory
from cream.tasks.slam import score, slam
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.data import tum_folder_of_scene

pytestmark = pytest.mark.slow  # slam.py / ate.py end to end

pytest.importorskip("evo")
# 64x48 frames are too small for ORB-SLAM3 to initialise (tests/test_orbslam3.py runs it at 320x240)
TINY = ["sequence.height=48", "sequence.width=64", "sequence.frames=12", "slam.backend=odometry"]


def test_slam_cli_writes_the_sequence_table_and_figures(tmp_path, data_dir):
    proc = run_cli(["slam.py", *TINY], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "./Examples/RGB-D/rgbd_tum Vocabulary/ORBvoc.txt" in proc.stdout
    (run,) = (tmp_path / "logs" / "slam" / "runs").iterdir()
    report = json.loads((run / "report.json").read_text())
    assert report["smoke_test_only"] and report["frames"] == 12
    table = json.loads((run / "table4.json").read_text())
    keys = [r["key"] for r in table["rows"]]
    assert keys == ["predicted", "gt_depth", "mono"]
    gt_row = table["rows"][1]
    assert gt_row["alignment"] == "se3" and gt_row["rmse"] < 0.01
    assert table["rows"][2]["alignment"] == "sim3"
    assert "untrained" in (run / "table4.md").read_text()
    assert "SLAM backend: cream's built-in odometry" in (run / "table4.md").read_text()
    for name in (
        "fig9_trajectories.png",
        "fig10_scale.png",
        "traj_predicted.txt",
        "orbslam2/run_orbslam2.sh",
    ):
        assert (run / name).is_file(), name
    assert cv2.imread(str(run / "fig9_trajectories.png")) is not None
    assert len(list((run / "orbslam2" / "depth").glob("*.png"))) == 12


def test_slam_on_a_tum_folder_without_groundtruth_depth_run(tmp_path, data_dir):
    from cream.data.synthetic import WorldSpec, render_scene

    s = render_scene(
        WorldSpec(height=48, width=64, frames_per_scene=8, fps=30.0, scenes=(("test", 1),)), "test", 0
    )
    folder = tum_folder_of_scene(tmp_path / "tum", s)
    overrides = [
        "sequence.source=tum",
        f"sequence.root={tmp_path / 'tum'}",
        f"sequence.name={folder.name}",
        f"sequence.intrinsics=[{s['K'][0, 0]},{s['K'][1, 1]},{s['K'][0, 2]},{s['K'][1, 2]}]",
        "gt_depth=false",
        "mono=false",
        "slam.backend=odometry",
    ]
    cfg = compose_cfg(overrides, tmp_path, data_dir, name="slam")
    report = slam(cfg)
    assert set(report["runs"]) == {"predicted"} and report["frames"] == 8 and report["backend"] == "odometry"
    assert len(report["table4"]) == 1


def test_ate_cli_scores_two_files_and_rejects_bad_ones(tmp_path, data_dir):
    rng = np.random.default_rng(1)
    poses = np.tile(np.eye(4), (10, 1, 1))
    poses[:, :3, 3] = np.cumsum(rng.normal(0, 0.1, (10, 3)), 0)
    ref = Trajectory(np.arange(10) / 10.0, poses)
    shifted = poses.copy()
    shifted[:, :3, 3] += [1.0, 2.0, 3.0]
    write_trajectory(tmp_path / "ref.txt", ref, "tum")
    write_trajectory(tmp_path / "est.txt", Trajectory(ref.timestamps, shifted), "kitti")
    (tmp_path / "times.txt").write_text("".join(f"{t}\n" for t in ref.timestamps))
    args = [
        "ate.py",
        f"est={tmp_path / 'est.txt'}",
        f"ref={tmp_path / 'ref.txt'}",
        f"times={tmp_path / 'times.txt'}",
    ]
    proc = run_cli(args, tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["rmse"] < 1e-6 and out["pairs"] == 10
    (tmp_path / "bad.txt").write_text("0.0 1 2 3\n")
    bad = [f"est={tmp_path / 'bad.txt'}", f"ref={tmp_path / 'ref.txt'}"]
    with pytest.raises(CreamError, match="neither TUM") as err:
        score(compose_cfg(bad, tmp_path, data_dir, name="ate"))
    assert "\n" not in str(err.value)


def test_slam_on_a_ros_bag(tmp_path, data_dir):
    from cream.data.synthetic import WorldSpec, render_scene
    from helpers.bags import bag_path, write_bag

    s = render_scene(
        WorldSpec(height=48, width=64, frames_per_scene=8, fps=30.0, scenes=(("test", 1),)), "test", 0
    )
    path = bag_path(tmp_path, "mcap")
    write_bag(path, s, storage="mcap", depth="16UC1")
    overrides = [
        "sequence.source=bag",
        f"sequence.root={tmp_path}",
        f"sequence.name={path.name}",
        "mono=false",
        "slam.backend=odometry",
    ]
    report = slam(compose_cfg(overrides, tmp_path, data_dir, name="slam"))
    assert report["frames"] == 8 and report["backend"] == "odometry"
    assert set(report["runs"]) == {"predicted", "gt_depth"}
