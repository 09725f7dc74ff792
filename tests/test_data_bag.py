"""dataset=bag: ROS 1 .bag, ROS 2 sqlite3 folders and MCAP files written with rosbags from a rendered scene
read back to the same arrays, intrinsics and stamps; pairing, splits, undistortion, and bad input."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from cream.data.bag_decode import MM
from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.tasks.check_data import check_data
from cream.tasks.train import train
from helpers.bags import STORAGES, bag_path, tiny_scene, write_bag
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.data import datamodule


@pytest.fixture(scope="module")
def scene() -> dict:
    return tiny_scene(frames=4)


def bag_dm(path: Path, *overrides: str):
    return datamodule("bag", path.parent, f"dataset.path={path.name}", *overrides)


def frames_of(dm, split: str = "train") -> tuple[list, list]:
    records = dm.source.inventory(split).records
    return records, [dm.source.load(r) for r in records]


CASES = [(s, c, "32FC1") for s in STORAGES for c in ("rgb8", "bgr8", "mono8", "png")] + [
    (s, "rgb8", d) for s in STORAGES for d in ("16UC1", "compressedDepth")
]
# the unit run reads every encoding from the first storage and rgb8 + 32FC1 from each; the rest are slow
CASES = [
    c if c[0] == STORAGES[0] or c[1:] == ("rgb8", "32FC1") else pytest.param(*c, marks=pytest.mark.slow)
    for c in CASES
]


@pytest.mark.parametrize(("storage", "colour", "depth"), CASES)
def test_every_storage_and_encoding_reads_back_the_same_frames(storage, colour, depth, scene, tmp_path):
    path = bag_path(tmp_path, storage)
    stamps = write_bag(path, scene, storage=storage, colour=colour, depth=depth)
    records, frames = frames_of(bag_dm(path))
    assert [r.meta["stamps"][0] for r in records] == stamps
    for i, f in enumerate(frames):
        want = scene["rgb"][i]
        want = np.repeat(want[..., :1], 3, axis=2) if colour == "mono8" else want
        assert f.rgb.dtype == np.uint8 and np.array_equal(f.rgb, want)
        assert f.depth.dtype == np.float32
        if depth == "32FC1":
            assert np.array_equal(f.depth, scene["depth"][i])
        else:  # whole millimetres
            np.testing.assert_array_equal(f.depth, np.round(scene["depth"][i] * 1000).astype(np.float32) / MM)
        np.testing.assert_allclose(f.K, scene["K"], rtol=0, atol=1e-6)


def test_compressed_depth_of_32fc1_is_its_quantised_inverse_depth(scene, tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    write_bag(path, scene, storage="sqlite3", depth="compressedDepth32")
    _, frames = frames_of(bag_dm(path))
    want = scene["depth"][1]
    step = want**2 / (100.0 * 101.0)  # one quantisation step of inverse depth, in metres
    assert np.all(np.abs(frames[1].depth - want) <= step + 1e-4)


def test_jpeg_colour_decodes_close(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", colour="jpeg")
    _, frames = frames_of(bag_dm(path))
    assert np.abs(frames[0].rgb.astype(int) - scene["rgb"][0]).mean() < 8


def test_jittered_stamps_pair_to_the_nearest_and_the_rest_are_dropped(scene, tmp_path, caplog):
    path = bag_path(tmp_path, "sqlite3")
    jitter = np.array([0.004, -0.012, 0.05, 0.019])  # frame 2's depth is 50 ms late: no partner
    stamps = write_bag(path, scene, storage="sqlite3", jitter=jitter)
    dm = bag_dm(path)
    inv = dm.source.inventory("train")
    assert [r.meta["stamps"][0] for r in inv.records] == [stamps[i] for i in (0, 1, 3)]
    assert [r.meta["stamps"][1] - r.meta["stamps"][0] for r in inv.records] == [
        round(jitter[i] * 1e9) for i in (0, 1, 3)
    ]
    assert len(inv.unpaired) == 1 and inv.unpaired[0].endswith(f"{stamps[2] / 1e9:.6f}")
    frame = dm.source.load(inv.records[2])
    assert np.array_equal(frame.depth, scene["depth"][3])
    wide = bag_dm(path, "dataset.max_dt=0.1").source.inventory("train")
    assert len(wide.records) == 4


def test_splits_are_time_ranges_from_the_bag_start(scene, tmp_path):
    path = bag_path(tmp_path, "ros1")
    stamps = write_bag(path, scene, storage="ros1")
    dm = bag_dm(path, "dataset.splits.train=[0,0.25]", "dataset.splits.test=[0.25,null]")
    train, test = (dm.source.inventory(s).records for s in ("train", "test"))
    assert [r.meta["stamps"][0] for r in train] == stamps[:3]
    assert [r.meta["stamps"][0] for r in test] == stamps[3:]
    dm.setup()
    batch = dm.datasets["test"][0]
    assert batch["image"].shape == (3, 240, 320) and batch["K"].shape == (3, 3)
    assert batch["path"] == f"rec.bag@{stamps[3] / 1e9:.6f}"


def test_topics_by_name_and_intrinsics_override(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    topics = ("/cam/rgb", "/cam/depth", "/cam/info")
    write_bag(path, scene, storage="mcap", topics=topics)
    named = [f"dataset.topics.colour={topics[0]}", f"dataset.topics.depth={topics[1]}"]
    _, frames = frames_of(bag_dm(path, *named, "dataset.intrinsics=[100,101,30,20]"))
    assert frames[0].K[0, 0] == 100 and frames[0].K[1, 2] == 20


def test_plumb_bob_distortion_is_undone(scene, tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    dist = [0.1, -0.05, 0.001, 0.002, 0.0]
    write_bag(path, scene, storage="sqlite3", dist=dist)
    _, frames = frames_of(bag_dm(path))
    want = cv2.undistort(scene["rgb"][0], scene["K"].astype(np.float64), np.array(dist))
    assert np.abs(frames[0].rgb.astype(int) - want).mean() < 1  # OpenCV: fixed-point vs float maps
    assert not np.array_equal(frames[0].rgb, scene["rgb"][0])


def test_check_data_reports_a_bag_with_its_decode_cost(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap")
    cfg = compose_cfg(
        ["dataset=bag", f"dataset.root={tmp_path}", f"dataset.path={path.name}", "dataset.num_workers=0"],
        tmp_path,
        tmp_path / "data",
        name="check_data",
    )
    check_data(cfg)
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    test = report["splits"]["test"]
    assert report["ok"] and test["samples"] == 4 and test["native_sizes"] == ["64x48"]
    assert test["decode_ms_per_frame"] > 0 and report["protocol"]["gt"].startswith("bag depth topic")


# ----- bad input: one line each --------------------------------------------------------------------------
def test_not_a_bag_and_a_truncated_bag_are_one_line(scene, tmp_path):
    fake = tmp_path / "notes.bag"
    fake.write_text("this is not a bag\n")
    with pytest.raises(CreamError, match=r"cannot read bag .*notes.bag: .*truncated"):
        frames_of(bag_dm(fake))
    other = tmp_path / "video.mp4"
    other.write_bytes(b"\0" * 10)
    with pytest.raises(CreamError, match=r"video.mp4 is not a bag: '.mp4'"):
        frames_of(bag_dm(other))
    for storage in ("ros1", "mcap"):
        whole = bag_path(tmp_path, storage, "whole")
        write_bag(whole, scene, storage=storage)
        cut = tmp_path / f"cut{whole.suffix}"
        cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
        with pytest.raises(CreamError, match=r"cannot read bag .*cut"):
            frames_of(bag_dm(cut))


def test_missing_topic_and_ambiguous_defaults_list_the_topics(scene, tmp_path):
    path = bag_path(tmp_path, "ros1")
    write_bag(path, scene, storage="ros1")
    with pytest.raises(
        CreamError, match=r"has no topic /nope \(dataset.topics.depth\); topics present: /camera/color/image"
    ):
        frames_of(bag_dm(path, "dataset.topics.depth=/nope"))
    with pytest.raises(CreamError, match=r"dataset.topics.colour must be a topic name starting with '/'"):
        bag_dm(path, "dataset.topics.colour=camera")


def test_an_encoding_cream_does_not_read_is_named(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", colour="yuv422")
    with pytest.raises(CreamError, match=r"no colour image topics.*/camera/color/image: encoding 'yuv422'"):
        frames_of(bag_dm(path))
    with pytest.raises(
        CreamError, match=r"/camera/color/image: encoding 'yuv422' is not a colour image cream"
    ):
        frames_of(bag_dm(path, "dataset.topics.colour=/camera/color/image"))


def test_no_camera_info_and_no_intrinsics_is_one_line(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", info=False)
    with pytest.raises(
        CreamError, match=r"no CameraInfo topic, so the intrinsics are unknown: .*dataset.intrinsics"
    ):
        frames_of(bag_dm(path))
    _, frames = frames_of(bag_dm(path, "dataset.intrinsics=[50,50,32,24]"))
    assert frames[0].K[0, 0] == 50


def test_unknown_distortion_model_is_refused(scene, tmp_path):
    path = bag_path(tmp_path, "ros1")
    write_bag(path, scene, storage="ros1", model="equidistant", dist=[0.1, 0.0, 0.0, 0.0])
    with pytest.raises(CreamError, match=r"distortion model 'equidistant' is not one cream undistorts"):
        frames_of(bag_dm(path))


def test_stamps_that_never_pair_are_one_line(scene, tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    write_bag(path, scene, storage="sqlite3", jitter=np.full(4, 0.05))
    never = r"pairs with one of /camera/depth/image within dataset.max_dt=0.02 s \(the nearest are 0.050 s"
    with pytest.raises(CreamError, match=never):
        frames_of(bag_dm(path))


def test_bad_split_ranges_are_one_line(tmp_path):
    with pytest.raises(CreamError, match=r"dataset.splits.train\[1\] must be"):
        datamodule("bag", tmp_path, "dataset.splits.train=[5,2]")
    with pytest.raises(CreamError, match=r"dataset.splits.val must be \[start, end\]"):
        datamodule("bag", tmp_path, "dataset.splits.val=[1]")


def test_the_source_travels_to_loader_workers_without_its_open_bag(scene, tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    write_bag(path, scene, storage="sqlite3")
    dm = bag_dm(path)
    records, frames = frames_of(dm)
    copy = pickle.loads(pickle.dumps(dm.source))
    assert copy.files[0][1]._reader is None
    assert np.array_equal(copy.load(records[2]).depth, frames[2].depth)


@pytest.mark.slow  # trains
def test_train_on_a_bag_end_to_end(scene, tmp_path):
    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", colour="jpeg", depth="16UC1")
    cfg = compose_cfg(
        [
            "debug=fast",
            "dataset=bag",
            f"dataset.root={tmp_path}",
            f"dataset.path={path.name}",
            "dataset.splits.train=[0,0.15]",
            "dataset.splits.val=[0.15,null]",
            "dataset.splits.test=[0.15,null]",
            "dataset.height=48",
            "dataset.width=64",
            "dataset.batch_size=2",
            "dataset.eval_batch_size=2",
            "dataset.num_workers=0",
        ],
        tmp_path,
        tmp_path / "data",
    )
    result = train(cfg)
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written["dataset"] == "bag" and set(written["test"]) == set(METRIC_KEYS)
    assert written["protocol"]["gt"].startswith("bag depth topic") and result["test"]["abs_rel"] >= 0


@pytest.mark.slow  # train.py in a child process
def test_a_bad_bag_is_one_line_and_exit_2(tmp_path):
    fake = tmp_path / "notes.mcap"
    fake.write_text("this is not a bag\n")
    proc = run_cli(
        ["train.py", "debug=fast", "dataset=bag", f"dataset.root={tmp_path}", "dataset.path=notes.mcap",
         "dataset.num_workers=0"],
        tmp_path,
        tmp_path / "data",
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    last = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()][-1]
    assert "cannot read bag" in last and "notes.mcap" in last


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_the_teacher_cache_stamps_a_bag_s_own_files(storage, scene, tmp_path):
    """A cached teacher's depth of a bag's frames is rebuilt when the bag is rewritten: the stamps are of
    the bag file (a ROS 2 bag: the files in its folder), not of the records' keys."""
    from cream.data.real import FrameDataset
    from cream.transfer import teacher_cache

    path = bag_path(tmp_path, storage)
    write_bag(path, scene, storage=storage)
    dm = bag_dm(path)
    records = dm.source.inventory("train").records
    data = FrameDataset(dm.source, records, train=False)
    files = teacher_cache.frame_files(data, {})
    expected = [str(path)] if storage == "ros1" else sorted(str(p) for p in path.iterdir() if p.is_file())
    assert files == expected
    before = teacher_cache.frame_stamps(data, {})
    assert all(size > 0 for _, size, _ in before)
    if path.is_dir():  # a recording made again under its name
        shutil.rmtree(path)
    else:
        path.unlink()
    write_bag(path, {**scene, "rgb": scene["rgb"][::-1].copy()}, storage=storage)
    assert teacher_cache.frame_stamps(data, {}) != before


@pytest.mark.parametrize(("colour", "depth"), [("rgb8", "16UC1"), ("jpeg", "compressedDepth")])
def test_a_frame_over_the_pixel_cap_is_refused_before_decoding(colour, depth, scene, tmp_path, monkeypatch):
    from cream.data import bag_decode
    from cream.data.bag import colour_frames
    from cream.data.readers import SampleError

    path = bag_path(tmp_path, "mcap")
    write_bag(path, scene, storage="mcap", colour=colour, depth=depth)
    decoded = []
    monkeypatch.setattr(bag_decode.cv2, "imdecode", lambda *a: decoded.append(1))
    dm = bag_dm(path, "dataset.max_image_pixels=1000")  # a frame is 64x48 = 3072 pixels
    record = dm.source.inventory("train").records[0]
    with pytest.raises(
        SampleError, match=r"rec.mcap /camera/.* is 64x48 pixels a frame .*max_image_pixels=1000"
    ) as err:
        dm.source.load(record)
    assert "\n" not in str(err.value)
    with pytest.raises(SampleError, match="64x48 pixels a frame"):
        next(colour_frames(path, None, max_pixels=1000))
    assert not decoded
    monkeypatch.undo()
    assert next(colour_frames(path, None, max_pixels=3072))[0].shape == (48, 64, 3)
