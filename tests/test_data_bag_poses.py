"""dataset=bag's poses (nav_msgs/Odometry, tf2_msgs/TFMessage with /tf_static), its splits by files and a bag
as dataset.unlabelled, on bags written with rosbags from a rendered scene; slam.py's ground truth from a
bag's poses; bad input one line each."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cream.data.bag_poses import BODY_TO_OPTICAL
from cream.data.transforms import scale_K
from cream.data.unlabelled import TrainingFrames, read_unlabelled, unlabelled_K
from cream.data.windows import VideoFrames
from cream.errors import CreamError
from cream.pose.sources import load_sequence
from cream.settings.slam_keys import sequence_settings
from helpers.bags import T0, bag_path, pose_messages, tf_message, tiny_scene, write_bag
from helpers.config import compose_cfg
from helpers.data import datamodule, tum_folder_of_scene

POSE = ["dataset.pose_topic=/odom"]


@pytest.fixture(scope="module")
def scene() -> dict:
    return tiny_scene(frames=4)


def stamps_of(n: int, t0_ns: int = T0 * 10**9) -> list[int]:
    return [t0_ns + i * 100_000_000 for i in range(n)]


def bag_dm(path, *overrides: str):
    return datamodule("bag", path.parent, f"dataset.path={path.name}", *overrides)


def turn(axis: int, angle: float, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A pose turned `angle` about a coordinate axis, at translation t."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    T = np.eye(4)
    T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
    T[:3, 3] = t
    return T


@pytest.mark.parametrize(
    ("storage", "kind"), [("ros1", "odometry"), ("ros1", "tf"), ("sqlite3", "tf"), ("mcap", "odometry")]
)
def test_poses_read_back_at_the_frames_stamps(storage, kind, scene, tmp_path):
    path = bag_path(tmp_path, storage)
    stamps = stamps_of(4)
    write_bag(path, scene, storage=storage, more=pose_messages(storage, stamps, scene["poses"], kind))
    tf = ["dataset.pose_topic=/tf", "dataset.pose_frames=[world,camera_optical]"]
    dm = bag_dm(path, *(POSE if kind == "odometry" else tf))
    records = dm.source.inventory("train").records
    assert [r.meta["stamps"][0] for r in records] == stamps
    for i, r in enumerate(records):
        np.testing.assert_allclose(r.meta["pose"], scene["poses"][i], atol=1e-9)
        np.testing.assert_allclose(dm.source.load(r).pose, scene["poses"][i], atol=1e-9)
    dm.setup()
    assert dm.datasets["test"][1]["pose"].shape == (4, 4)


def test_a_pose_between_two_messages_is_interpolated(scene, tmp_path):
    """Poses 25 ms before and 75 ms after frame 1 (s = 0.25 there): translation linear, the turn about z
    a quarter of the way (slerp), through a static tf edge to the camera; frames 0, 2 and 3 lie outside."""
    path = bag_path(tmp_path, "mcap")
    stamps = stamps_of(4)
    a, b = turn(2, 0.0, (0.0, 0.0, 0.0)), turn(2, 0.8, (2.0, -4.0, 1.0))
    ts_ns = [stamps[1] - 25_000_000, stamps[1] + 75_000_000]
    moving = pose_messages("mcap", ts_ns, np.stack([a, b]), "tf", parent="/map", child="base")
    from helpers.bags import _store

    mount = turn(0, -math.pi / 2, (0.1, 0.0, 0.3))
    static = [(stamps[0], "/tf_static", "tf2_msgs/msg/TFMessage",
               tf_message(_store("mcap"), stamps[0], [("base", "camera_optical", mount)]))]  # fmt: skip
    write_bag(path, scene, storage="mcap", more=moving + static)
    tf = ["dataset.pose_topic=/tf", "dataset.pose_frames=[map,camera_optical]"]
    inv = bag_dm(path, *tf, "dataset.pose_max_gap=0.15").source.inventory("train")
    assert [r.meta["stamps"][0] for r in inv.records] == [stamps[1]]
    assert sorted(inv.unpaired) == sorted(f"/camera/color/image@{s / 1e9:.6f} (no pose)" for s in
                                          (stamps[0], stamps[2], stamps[3]))  # fmt: skip
    want = turn(2, 0.2, (0.5, -1.0, 0.25)) @ mount
    np.testing.assert_allclose(inv.records[0].meta["pose"], want, atol=1e-9)
    with pytest.raises(CreamError, match=r"no frame of /camera/color/image has a pose"):
        bag_dm(path, *tf, "dataset.pose_max_gap=0.05").source.inventory("train")  # the poses are 0.1 s apart


def test_a_body_frame_odometry_is_turned_to_the_optical_convention(scene, tmp_path):
    """A robot base at the origin, heading along the world's x (REP 103: x forward, y left, z up): its
    camera looks along world x, its right is world -y and its down world -z."""
    path = bag_path(tmp_path, "ros1")
    stamps = stamps_of(4)
    base = np.tile(np.eye(4), (4, 1, 1))
    write_bag(path, scene, storage="ros1", more=pose_messages("ros1", stamps, base))
    records = bag_dm(path, *POSE, "dataset.pose_frame_convention=body").source.inventory("train").records
    R = records[0].meta["pose"][:3, :3]
    assert np.allclose(R @ [0, 0, 1], [1, 0, 0]) and np.allclose(R @ [1, 0, 0], [0, -1, 0])
    assert np.allclose(R @ [0, 1, 0], [0, 0, -1]) and np.allclose(records[0].meta["pose"], BODY_TO_OPTICAL)
    optical = bag_dm(path, *POSE).source.inventory("train").records
    assert np.allclose(optical[0].meta["pose"], np.eye(4))


def test_given_pose_windows_of_a_bag_equal_those_of_the_same_frames_tum_layout(scene, tmp_path):
    folder = tum_folder_of_scene(tmp_path / "tum", scene)
    t0 = round((scene["timestamps"][0] + 1000.0) * 1e6) * 1000  # the folder's stamps, to the microsecond
    stamps = [round((t + 1000.0) * 1e6) * 1000 for t in scene["timestamps"]]
    assert stamps[0] == t0
    path = bag_path(tmp_path, "sqlite3")
    got = write_bag(path, scene, storage="sqlite3", t0_ns=t0, jitter=np.full(4, 0.005),
                    more=pose_messages("sqlite3", stamps, scene["poses"]))  # fmt: skip
    assert got == stamps
    K = scene["K"]
    same = ["dataset/augment=none", "dataset.height=48", "dataset.width=64",
            f"dataset.intrinsics=[{K[0, 0]},{K[1, 1]},{K[0, 2]},{K[1, 2]}]"]  # fmt: skip
    tum = datamodule("tum", folder.parent, *same, *[f"dataset.sequences.{s}=[{folder.name}]" for s in
                                                    ("train", "val", "test")])  # fmt: skip
    bag = bag_dm(path, *same, *POSE)
    windows = []
    for dm in (tum, bag):
        dm.setup()
        split = dm.datasets["train"]
        windows.append(VideoFrames(TrainingFrames(split, labelled=len(split), extra=None), offsets=(-1, 1),
                                   given_poses=True))  # fmt: skip
    assert windows[0].pool("windows") == windows[1].pool("windows") == [1, 2]
    for i in (1, 2):
        a, b = windows[0][i], windows[1][i]
        assert torch.equal(a["image"], b["image"]) and torch.equal(a["sources"], b["sources"])
        assert torch.allclose(a["K"], b["K"])
        assert torch.allclose(a["T_wc"], b["T_wc"], atol=1e-6)
        assert torch.allclose(a["T_wc_sources"], b["T_wc_sources"], atol=1e-6)


def test_splits_by_files_and_a_window_never_spans_two_files(scene, tmp_path):
    for n, name in enumerate(("a", "b", "c")):
        write_bag(bag_path(tmp_path, "mcap", name), scene, storage="mcap", t0_ns=(T0 + 10 * n) * 10**9)
    files = [
        "dataset.splits.train=[a.mcap,b.mcap]",
        "dataset.splits.val=[c.mcap]",
        "dataset.splits.test=[c.mcap]",
    ]
    dm = datamodule("bag", tmp_path, "dataset.path=[a.mcap,b.mcap,c.mcap]", *files, "dataset/augment=none",
                    "dataset.height=48", "dataset.width=64")  # fmt: skip
    train = dm.source.inventory("train").records
    assert [r.key.split("@")[0] for r in train] == ["a.mcap"] * 4 + ["b.mcap"] * 4
    assert [r.key.split("@")[0] for r in dm.source.inventory("test").records] == ["c.mcap"] * 4
    dm.setup()
    split = dm.datasets["train"]
    assert split.scenes().tolist() == [0] * 4 + [1] * 4
    frames = VideoFrames(TrainingFrames(split, labelled=len(split), extra=None), offsets=(-1, 1))
    assert frames.pool("windows") == [1, 2, 5, 6]
    assert torch.equal(dm.datasets["train"][4]["image"], dm.datasets["train"][0]["image"])  # b's frames
    folder = datamodule("bag", tmp_path, f"dataset.path={tmp_path}", *files)  # a folder of bags
    assert len(folder.source.inventory("train").records) == 8
    ranges = datamodule("bag", tmp_path, "dataset.path=[a.mcap,c.mcap]", "dataset.splits.train=[0,0.15]")
    assert [r.key.split("@")[0] for r in ranges.source.inventory("train").records] == ["a.mcap"] * 2 + [
        "c.mcap"
    ] * 2  # a time range applies to each file


def test_a_bag_as_unlabelled_frames_with_its_camera(scene, tmp_path):
    path = bag_path(tmp_path, "ros1")
    write_bag(path, scene, storage="ros1", depth=None)
    frames = read_unlabelled(path, 24, 32, step=2)
    assert frames.shape == (2, 24, 32, 3)
    K = unlabelled_K(path, None, 24, 32)  # CameraInfo at 64x48, halved
    np.testing.assert_allclose(K, scale_K(scene["K"].astype(np.float64), 0.5, 0.5), atol=1e-6)
    np.testing.assert_allclose(unlabelled_K(path, [10, 10, 30, 20], 24, 32)[0, 0], 5.0)
    args = ["dataset.scenes={train: 1, val: 1, test: 1}", "dataset.frames_per_scene=4", "dataset.height=48",
            "dataset.width=64", f"dataset.unlabelled={path}"]  # fmt: skip
    from cream.data import build_datamodule
    from helpers.data import dataset_cfg

    dm = build_datamodule(dataset_cfg("synthetic", tmp_path / "world", *args), windows=(-1, 1))
    dm.prepare_data()
    dm.setup()
    train = dm.datasets["train"]
    assert len(train) == 8 and train.pool("windows") == [1, 2, 5, 6]
    assert torch.allclose(train[5]["K"], torch.from_numpy(scene["K"].astype(np.float32)), atol=1e-5)
    assert np.array_equal(train.extra[1], scene["rgb"][1])
    stamp_topic = write_bag(bag_path(tmp_path, "mcap", "two"), scene, storage="mcap", depth="32FC1")
    assert stamp_topic  # a bag with colour and depth: the one colour topic is found by its encoding
    assert read_unlabelled(bag_path(tmp_path, "mcap", "two"), 48, 64).shape == (4, 48, 64, 3)
    blind = bag_path(tmp_path, "sqlite3", "blind")
    write_bag(blind, scene, storage="sqlite3", depth=None, info=False)
    unknown = r"has no CameraInfo beside its colour topic, so its camera is unknown: set dataset.unlabelled_"
    with pytest.raises(CreamError, match=unknown):
        unlabelled_K(blind, None, 24, 32)
    with pytest.raises(CreamError, match=r"has no topic /nope \(dataset.unlabelled_topic\); topics present"):
        read_unlabelled(blind, 24, 32, topic="/nope")


def test_slam_scores_against_the_bags_poses(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", more=pose_messages("mcap", stamps_of(4), scene["poses"], "tf"))
    node = {"source": "bag", "root": str(tmp_path), "name": path.name, "max_dt": 0.02, "pose_topic": "/tf",
            "pose_frames": ["world", "camera_optical"], "pose_max_gap": 0.1}  # fmt: skip
    seq = load_sequence(sequence_settings(node))
    assert seq.gt is not None and np.allclose(seq.gt.poses, scene["poses"], atol=1e-9)
    assert np.allclose(seq.gt.timestamps, seq.timestamps)
    assert load_sequence(sequence_settings({**node, "pose_topic": None, "pose_frames": None})).gt is None
    with pytest.raises(CreamError, match=r"has no topic /nope \(sequence.pose_topic\)"):
        load_sequence(sequence_settings({**node, "pose_topic": "/nope"}))


# ----- bad input: one line each ----------------------------------------------------------------------------
def test_a_missing_or_wrong_pose_topic_lists_the_topics(scene, tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    write_bag(path, scene, storage="sqlite3", more=pose_messages("sqlite3", stamps_of(4), scene["poses"]))
    with pytest.raises(CreamError, match=r"has no topic /tf \(dataset.pose_topic\); topics present: .*/odom"):
        bag_dm(path, "dataset.pose_topic=/tf").source.inventory("train")
    with pytest.raises(CreamError, match=r"pose_topic=/camera/color/image is a sensor_msgs/msg/Image, not a "
                                         r"nav_msgs/msg/Odometry or tf2_msgs/msg/TFMessage"):  # fmt: skip
        bag_dm(path, "dataset.pose_topic=/camera/color/image").source.inventory("train")


def test_a_tf_without_the_named_frames_lists_the_pairs_present(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", more=pose_messages("mcap", stamps_of(4), scene["poses"], "tf"))
    pairs = r"frame pairs present: world->camera_optical"
    with pytest.raises(CreamError, match=r"no transform from 'map' to 'camera_optical' .*" + pairs):
        bag_dm(path, "dataset.pose_topic=/tf", "dataset.pose_frames=[map,camera_optical]").source.inventory(
            "train"
        )
    with pytest.raises(CreamError, match=r"set dataset.pose_frames=\[parent, child\] .*" + pairs):
        bag_dm(path, "dataset.pose_topic=/tf").source.inventory("train")


def test_poses_that_never_overlap_the_frames_are_one_line(scene, tmp_path):
    path = bag_path(tmp_path, "ros1")
    late = stamps_of(4, (T0 + 60) * 10**9)
    write_bag(path, scene, storage="ros1", more=pose_messages("ros1", late, scene["poses"]))
    never = r"has a pose: the frames span .* the poses odom -> base_link 1700000060.000\.\.1700000060.300 s"
    with pytest.raises(CreamError, match=r"no frame of /camera/color/image " + never):
        bag_dm(path, *POSE).source.inventory("train")


def test_a_split_file_missing_is_one_line(scene, tmp_path):
    write_bag(bag_path(tmp_path, "mcap", "a"), scene, storage="mcap")
    missing = r"dataset.splits.test: c.mcap is not one of the bags of dataset.path \(a.mcap\): add the file"
    with pytest.raises(CreamError, match=missing):
        datamodule("bag", tmp_path, "dataset.path=[a.mcap]", "dataset.splits.test=[c.mcap]").source.inventory(
            "test"
        )
    with pytest.raises(CreamError, match=r"bag not found: .*b.mcap"):
        datamodule("bag", tmp_path, "dataset.path=[a.mcap,b.mcap]", "dataset.splits.test=[b.mcap]"
                   ).source.inventory("test")  # fmt: skip
    (tmp_path / "empty").mkdir()
    with pytest.raises(CreamError, match=r"dataset.path=empty: .*empty is a folder with no bag in it"):
        datamodule("bag", tmp_path, "dataset.path=empty").source.inventory("test")


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["dataset.pose_topic=odom"], r"dataset.pose_topic must be a topic name starting with '/'"),
        (
            ["dataset.pose_frames=[map]", "dataset.pose_topic=/tf"],
            r"dataset.pose_frames must be \[parent, child\]",
        ),
        (["dataset.pose_frames=[map,cam]"], r"dataset.pose_frames is set but dataset.pose_topic is null"),
        (["dataset.pose_frame_convention=enu"], r"pose_frame_convention must be optical .* or body"),
        (["dataset.pose_max_gap=-1"], r"dataset.pose_max_gap"),
        (["dataset.splits.train=[a.bag,3]"], r"dataset.splits.train must be \[start, end\] .* or a list of"),
        (["dataset.path=[]"], r"dataset.path must name a bag"),
        (["dataset.unlabelled_topic=cam"], r"dataset.unlabelled_topic must be a topic name"),
    ],
)
def test_bad_pose_and_split_keys_are_one_line(tmp_path, overrides, match):
    with pytest.raises(CreamError, match=match):
        datamodule("bag", tmp_path, *overrides)


def test_given_poses_on_a_bag_without_a_pose_topic_is_refused_before_anything_runs(tmp_path, data_dir):
    from cream.settings.composed import validate

    args = ["debug=fast", "regime=video", "regime.video.poses=given", "dataset=bag", "dataset/augment=none"]
    with pytest.raises(CreamError, match=r"poses=given reads the camera poses of the bag, but "
                                         r"dataset.pose_topic is null"):  # fmt: skip
        validate(compose_cfg(args, tmp_path, data_dir))
    validate(compose_cfg([*args, "dataset.pose_topic=/odom"], tmp_path, data_dir))  # accepted


@pytest.mark.slow  # slam.py over 8 frames
def test_slam_py_on_a_bag_writes_table_iv_against_its_poses(tmp_path, data_dir):
    from cream.data.synthetic import WorldSpec, render_scene
    from cream.tasks.slam import slam

    s = render_scene(
        WorldSpec(height=48, width=64, frames_per_scene=8, fps=30.0, scenes=(("test", 1),)), "test", 0
    )
    path = bag_path(tmp_path, "mcap")
    stamps = [T0 * 10**9 + i * 100_000_000 for i in range(8)]
    write_bag(path, s, storage="mcap", more=pose_messages("mcap", stamps, s["poses"]))
    overrides = ["sequence.source=bag", f"sequence.root={tmp_path}", f"sequence.name={path.name}",
                 "sequence.pose_topic=/odom", "mono=false", "slam.backend=odometry"]  # fmt: skip
    report = slam(compose_cfg(overrides, tmp_path, data_dir, name="slam"))
    rows = {r["key"]: r for r in report["table4"]}
    assert set(rows) == {"predicted", "gt_depth"} and rows["gt_depth"]["rmse"] is not None
    assert rows["gt_depth"]["rmse"] < 0.01  # odometry on the true depth follows the bag's poses


@pytest.mark.slow  # trains
def test_train_py_regime_video_with_a_bags_given_poses(scene, tmp_path, data_dir):
    import json

    from cream.tasks.train import train

    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", more=pose_messages("mcap", stamps_of(4), scene["poses"]))
    overrides = ["debug=fast", "regime=video", "regime.video.poses=given", "dataset=bag",
                 f"dataset.root={tmp_path}", f"dataset.path={path.name}", *POSE, "dataset/augment=none",
                 "dataset.height=48", "dataset.width=64", "dataset.batch_size=2", "dataset.eval_batch_size=2",
                 "dataset.num_workers=0"]  # fmt: skip
    result = train(compose_cfg(overrides, tmp_path, data_dir))
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written["dataset"] == "bag" and written["frames"]["windows"] == 2
    assert result["scale_source"] == ["labels", "given_poses"] and result["video"]["pose_network"] is None
