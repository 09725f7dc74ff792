"""TUM RGB-D: commented text files, greedy pairing, depth / 5000, per-camera K, interpolated poses."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from cream.data.rigid import quat_to_matrix
from cream.data.tum import FREIBURG, associate
from cream.errors import CreamError
from helpers.data import TUM_T0, datamodule, make_tum, nyu_depth, tum_pose, tum_sequences

SEQ = "rgbd_dataset_freiburg1_xyz"


@pytest.fixture(scope="module")
def tum_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("tum")
    make_tum(root, SEQ)
    make_tum(root, "rgbd_dataset_freiburg3_long_office_household", frames=3, size=(48, 64))
    return root


def test_greedy_one_to_one_pairing_within_tolerance():
    rgb = np.array([0.0, 0.030, 0.060, 0.200])
    depth = np.array([0.004, 0.019, 0.062, 0.300])
    # 0.019 is within 0.02 of both 0.0 and 0.030; the closer pair (0.030, 0.019) takes it, 0.0 gets 0.004.
    assert associate(rgb, depth, 0.02) == [(0, 0), (1, 1), (2, 2)]
    assert associate(rgb, depth, 0.001) == []


def test_frames_depth_scale_intrinsics_and_unpaired(tum_root):
    dm = datamodule("tum", tum_root, *tum_sequences(SEQ))
    dm.setup()
    inv = dm.source.inventory("train")
    assert (
        len(inv.records) == 4
        and len(inv.unpaired) == 1
        and inv.unpaired[0].endswith(f"{TUM_T0 + 2 / 30:.6f}.png")
    )
    frame = dm.source.load(inv.records[1])
    np.testing.assert_allclose(frame.depth, np.round(nyu_depth(1) * 5000) / 5000, atol=1e-6)
    fx, fy, cx, cy = FREIBURG["freiburg1"]
    np.testing.assert_allclose(frame.K, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    k3 = dm.source.camera("rgbd_dataset_freiburg3_long_office_household")
    assert k3[0, 0] == 535.4 and k3[1, 2] == 247.6
    over = datamodule("tum", tum_root, *tum_sequences(SEQ), "dataset.intrinsics=[1,2,3,4]")
    assert over.source.camera(SEQ)[1, 1] == 2.0


def test_poses_interpolated_from_groundtruth(tum_root):
    dm = datamodule("tum", tum_root, *tum_sequences(SEQ))
    for record in dm.source.inventory("test").records:
        t, q = tum_pose(record.meta["t"])  # the analytic trajectory the groundtruth was sampled from
        pose = record.meta["pose"]
        np.testing.assert_allclose(pose[:3, 3], t, atol=2e-4)
        np.testing.assert_allclose(pose[:3, :3], quat_to_matrix(q), atol=2e-4)
    dm.setup()
    sample = dm.datasets["test"][0]
    assert sample["pose"].shape == (4, 4) and sample["image"].shape == (3, 240, 320)


def test_frames_outside_the_groundtruth_get_nan_poses(tum_root, tmp_path):
    seq = make_tum(tmp_path, SEQ, frames=3, size=(24, 32))
    gt = (seq / "groundtruth.txt").read_text().splitlines()
    (seq / "groundtruth.txt").write_text("\n".join(gt[:3] + gt[-2:]) + "\n")  # a long gap
    dm = datamodule("tum", tmp_path, *tum_sequences(SEQ))
    assert all(np.isnan(r.meta["pose"]).all() for r in dm.source.inventory("train").records)


@pytest.mark.parametrize("problem", ["duplicate", "unsorted", "fields"])
def test_bad_timestamps_name_file_and_line(tmp_path, problem):
    seq = make_tum(tmp_path, SEQ, frames=3, size=(24, 32))
    lines = (seq / "rgb.txt").read_text().splitlines()  # 3 comment lines, then the frames
    if problem == "duplicate":
        lines[4] = lines[3]
    elif problem == "unsorted":
        lines[3], lines[4] = lines[4], lines[3]
    else:
        lines[4] += " extra"
    (seq / "rgb.txt").write_text("\n".join(lines) + "\n")
    needle = {
        "duplicate": ":5: duplicate timestamp",
        "unsorted": ":5: unsorted timestamp",
        "fields": ":5: 3 fields",
    }
    with pytest.raises(CreamError, match=f"rgb.txt{needle[problem]}"):
        datamodule("tum", tmp_path, *tum_sequences(SEQ)).setup()


def test_unknown_camera_and_missing_sequence(tmp_path):
    make_tum(tmp_path, "my_sequence", frames=2, size=(24, 32))
    with pytest.raises(
        CreamError, match="cannot tell the camera of TUM sequence 'my_sequence'.*dataset.intrinsics"
    ):
        datamodule("tum", tmp_path, *tum_sequences("my_sequence")).setup()
    with pytest.raises(CreamError, match=f"TUM sequence folder not found: {tmp_path}/absent"):
        datamodule("tum", tmp_path, *tum_sequences("absent")).setup()


@pytest.mark.parametrize(
    ("file", "change", "needle"),
    [
        ("groundtruth.txt", lambda f: [*f[:3], "1,5", *f[4:]], ":5: field 4 '1,5' is not a number"),
        (
            "groundtruth.txt",
            lambda f: [*f[:2], "nan", *f[3:]],
            ":5: field 3 is nan: every timestamp and pose",
        ),
        ("groundtruth.txt", lambda f: [*f[:5], "-inf", *f[6:]], ":5: field 6 is -inf"),
        ("groundtruth.txt", lambda f: f[:7], ":5: 7 fields instead of 8"),
        ("groundtruth.txt", lambda f: [*f[:4], "0", "0", "0", "0"], ":5: quaternion 0 0 0 0 has zero length"),
        ("depth.txt", lambda f: ["nan", f[1]], ":5: field 1 is nan: every timestamp"),
        ("rgb.txt", lambda f: ["1305031102.O3", f[1]], ":5: field 1 '1305031102.O3' is not a number"),
    ],
)
def test_bad_numbers_name_file_line_and_field(tmp_path, file, change, needle):
    seq = make_tum(tmp_path, SEQ, frames=3, size=(24, 32))
    lines = (seq / file).read_text().splitlines()  # 3 comment lines, then the data
    lines[4] = " ".join(change(lines[4].split()))
    (seq / file).write_text("\n".join(lines) + "\n")
    with pytest.raises(CreamError, match=f"{file}{needle}.*expected lines like") as err:
        datamodule("tum", tmp_path, *tum_sequences(SEQ)).setup()
    assert "\n" not in str(err.value)


def test_groundtruth_with_bytes_that_are_not_utf8(tmp_path):
    seq = make_tum(tmp_path, SEQ, frames=3, size=(24, 32))
    lines = (seq / "groundtruth.txt").read_bytes().split(b"\n")
    lines[1] = b"# file: '\xe9t\xe9.bag'"  # Latin-1, not UTF-8
    (seq / "groundtruth.txt").write_bytes(b"\n".join(lines))
    with pytest.raises(CreamError, match="groundtruth.txt:2: byte 0xe9 is not UTF-8 text.*UTF-8") as err:
        datamodule("tum", tmp_path, *tum_sequences(SEQ)).setup()
    assert "\n" not in str(err.value)


def test_a_tum_bag_loads_to_the_same_tensors_as_its_folder(tmp_path):
    from helpers.bags import tum_bag_of_folder

    seq = make_tum(tmp_path, SEQ, frames=5, size=(48, 64))
    (tmp_path / "bags").mkdir()
    bag = tum_bag_of_folder(seq, tmp_path / "bags" / f"{SEQ}.bag")
    folder_dm = datamodule("tum", tmp_path, *tum_sequences(SEQ))
    bag_dm = datamodule("tum", tmp_path, *tum_sequences(SEQ), f"dataset.bag={bag}")
    for dm in (folder_dm, bag_dm):
        dm.setup()
    a, b = folder_dm.datasets["test"], bag_dm.datasets["test"]
    assert len(a) == len(b) == 4  # frame 2 has no depth partner in either
    for i in range(len(a)):
        x, y = a[i], b[i]
        for key in ("image", "depth", "valid", "K", "pose"):
            assert torch.equal(x[key], y[key]), (i, key)
    folder_of_bags = datamodule("tum", tmp_path, *tum_sequences(SEQ), "dataset.bag=bags")
    assert len(folder_of_bags.source.inventory("val").records) == 4
    with pytest.raises(CreamError, match=r"no TUM bag .*absent.bag for sequence absent \(dataset.bag=bags\)"):
        datamodule("tum", tmp_path, *tum_sequences("absent"), "dataset.bag=bags").source.inventory("test")


def test_a_tum_bag_without_groundtruth_txt_takes_the_poses_from_its_tf(tmp_path, caplog):
    from helpers.bags import tum_bag_of_folder

    seq = make_tum(tmp_path, SEQ, frames=5, size=(48, 64))
    (tmp_path / "bags").mkdir()
    bag = tum_bag_of_folder(seq, tmp_path / "bags" / f"{SEQ}.bag", tf=True)
    assert not (bag.parent / f"{SEQ}-groundtruth.txt").exists()
    folder_dm = datamodule("tum", tmp_path, *tum_sequences(SEQ))
    bag_dm = datamodule("tum", tmp_path, *tum_sequences(SEQ), f"dataset.bag={bag}")
    for dm in (folder_dm, bag_dm):
        dm.setup()
    a, b = folder_dm.datasets["test"], bag_dm.datasets["test"]
    assert len(a) == len(b) == 4
    for i in range(len(a)):
        assert torch.isfinite(b[i]["pose"]).all()
        assert torch.allclose(a[i]["pose"], b[i]["pose"], atol=1e-5), i
        assert torch.equal(a[i]["image"], b[i]["image"])
    # frames the chosen pair does not reach keep NaN poses and stay (as a folder without groundtruth.txt)
    other = datamodule(
        "tum", tmp_path, *tum_sequences(SEQ), f"dataset.bag={bag}", "dataset.bag_pose_frames=[world,absent]"
    )
    with caplog.at_level(logging.WARNING):
        records = other.source.inventory("test").records
    assert len(records) == 4 and all(np.isnan(r.meta["pose"]).all() for r in records)
    assert "no poses world -> absent on /tf" in caplog.text
    with pytest.raises(CreamError, match=r"dataset.bag_pose_frames must be \[parent, child\]"):
        datamodule("tum", tmp_path, *tum_sequences(SEQ), "dataset.bag_pose_frames=[world]")
