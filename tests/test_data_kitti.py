"""KITTI raw: calibration text, Velodyne projection (hand-computed), annotated PNGs, splits, missing GT."""

from __future__ import annotations

import numpy as np
import pytest

from cream.data.datamodule import collate
from cream.data.kitti import project_velodyne, read_calib, velo_projection
from cream.errors import CreamError
from helpers.data import (
    KITTI_CX,
    KITTI_CY,
    KITTI_F,
    KITTI_SPLITS,
    VELO_T,
    datamodule,
    make_kitti,
    write_kitti_calib,
)

DATE = "2011_09_26"
DRIVE = f"{DATE}/{DATE}_drive_0001_sync"


@pytest.fixture(scope="module")
def kitti_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitti")
    make_kitti(root, sizes={DATE: (375, 1242), "2011_09_28": (370, 1224)})  # native sizes vary per date
    return root


def test_calibration_text_with_calib_time(kitti_root):
    calib = read_calib(kitti_root / DATE / "calib_cam_to_cam.txt")
    assert "calib_time" in calib and calib.require("S_rect_02", 2).tolist() == [1242, 375]
    assert calib.require("P_rect_02", 12).shape == (12,)  # the date on the calib_time line is no error


def _break_line(path, key, change) -> int:
    """Apply change(fields) to the `key:` line of a calibration file; its 1-based line number."""
    lines = path.read_text().splitlines()
    n = next(i for i, line in enumerate(lines) if line.startswith(f"{key}:"))
    lines[n] = f"{key}: " + " ".join(change(lines[n].split()[1:]))
    path.write_text("\n".join(lines) + "\n")
    return n + 1


@pytest.mark.parametrize(
    ("file", "key", "change", "needle"),
    [
        (
            "calib_cam_to_cam.txt",
            "P_rect_02",
            lambda f: [*f[:2], "nan", *f[3:]],
            "field 3 is nan: every calib",
        ),
        ("calib_cam_to_cam.txt", "S_rect_02", lambda f: [f[0], "inf"], "field 2 is inf"),
        ("calib_velo_to_cam.txt", "R", lambda f: [*f[:4], "O.5", *f[5:]], "field 5 'O.5' is not a number"),
        ("calib_velo_to_cam.txt", "T", lambda f: f[:2], "2 fields instead of 3"),
    ],
)
def test_bad_calibration_values_name_file_line_and_field(tmp_path, file, key, change, needle):
    write_kitti_calib(tmp_path, (375, 1242))
    line = _break_line(tmp_path / file, key, change)
    with pytest.raises(CreamError, match=f"{file}:{line}: {needle}.*expected lines like '{key}: <") as err:
        velo_projection(tmp_path, 2)
    assert "\n" not in str(err.value)


def test_calibration_with_bytes_that_are_not_utf8(tmp_path):
    make_kitti(tmp_path, frames=1, points=50)
    path = tmp_path / DATE / "calib_cam_to_cam.txt"
    lines = path.read_bytes().split(b"\n")
    lines[3] = b"K_00: \xff\xfe 1 2"
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(CreamError, match="calib_cam_to_cam.txt:4: byte 0xff is not UTF-8 text") as err:
        datamodule("kitti", tmp_path, *KITTI_SPLITS).setup()
    assert "\n" not in str(err.value)
    split = tmp_path / "splits/tiny/train_files.txt"
    split.write_bytes(f"{DRIVE} 0 l\n".encode() + b"\xc3\x28 0 l\n")
    with pytest.raises(CreamError, match="train_files.txt:2: byte 0xc3 is not UTF-8"):
        datamodule("kitti", tmp_path, *KITTI_SPLITS).setup()


def test_projection_of_hand_computed_points(tmp_path):
    write_kitti_calib(tmp_path, (375, 1242))
    proj, size, K = velo_projection(tmp_path, 2)
    assert size == (375, 1242) and K[0, 0] == KITTI_F
    # Velodyne (10, -1, 0.5): camera 0 = (-y, -z, x) + T = (1.1, -0.7, 10.3)
    x, y, z = 1.0 + VELO_T[0], -0.5 + VELO_T[1], 10.0 + VELO_T[2]
    u, v = round(KITTI_F * x / z + KITTI_CX), round(KITTI_F * y / z + KITTI_CY)
    farther = (20.3, -2.1, 1.2)  # camera (2.2, -1.4, 20.6): the same ray, twice as far; the nearest wins
    pts = np.array([[10, -1, 0.5, 0.3], [*farther, 0.9], [-10, 1, 0, 0.5], [10, -30, 0, 0.1]], np.float32)
    depth = project_velodyne(pts, proj, size)
    assert depth[v, u] == pytest.approx(z, rel=1e-6)
    assert (depth > 0).sum() == 1  # the farther point lost; behind the camera and outside the image: dropped
    _, _, K3 = velo_projection(tmp_path, 3)
    np.testing.assert_allclose(K3, K)


def test_velodyne_frames_metric_depth_native_size_and_ragged_batches(kitti_root):
    dm = datamodule("kitti", kitti_root, *KITTI_SPLITS)
    dm.setup()
    test = dm.datasets["test"]
    assert len(test) == 6 and dm.protocol().source["gt"].startswith("velodyne")
    s0, s1 = test[0], test[3]
    assert s0["image"].shape == (3, 192, 640) and s0["depth"].shape == (1, 375, 1242)
    assert s1["depth"].shape == (1, 370, 1224)
    assert 0.001 < s0["depth"][s0["valid"]].min() and s0["depth"].max() < 50
    np.testing.assert_allclose(s0["K"][0, 0].item(), KITTI_F * 640 / 1242, rtol=1e-5)
    batch = collate([s0, s1])
    assert isinstance(batch["depth"], list) and batch["image"].shape == (2, 3, 192, 640)
    assert dm.metric_kwargs["crop_fractional"] and dm.metric_kwargs["max_depth"] == 50.0
    train = dm.datasets["train"][0]
    assert train["depth"].shape == (1, 192, 640) and train["valid"].any()


def test_annotated_ground_truth_and_frames_without_it(kitti_root, tmp_path):
    dm = datamodule("kitti", kitti_root, *KITTI_SPLITS, "dataset.gt=annotated")
    inv = dm.source.inventory("test")
    assert len(inv.records) == 6 and not inv.no_gt
    s = dm.source.load(inv.records[1])
    assert set(np.unique(s.depth)) == {0.0, 6.0}  # uint16 / 256
    assert (s.depth[:187] == 0).all()
    split = tmp_path / "eigen.txt"
    split.write_text(f"{DRIVE} 0 l\n{DRIVE} 1 r\n")  # no annotated PNG for the right camera
    dm = datamodule(
        "kitti", kitti_root, *KITTI_SPLITS, "dataset.gt=annotated", f"dataset.splits.test={split}"
    )
    dm.setup()
    inv = dm.source.inventory("test")
    assert len(dm.datasets["test"]) == 1 and inv.no_gt[0].endswith("image_03/0000000001.png")


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        (f"{DRIVE} 3", "1 listed file\\(s\\) missing .*image_02/data/0000000003.png"),
        (f"{DRIVE} x l", ":1: frame 'x' / side 'l' invalid"),
        (f"{DRIVE} 0 q", ":1: frame '0' / side 'q' invalid"),
        ("no_drive_here 0 l", ":1: 'no_drive_here 0 l' is not '<date>/<drive> <frame> <l|r>'"),
    ],
)
def test_bad_split_lines_and_missing_files(kitti_root, tmp_path, line, needle):
    split = tmp_path / "split.txt"
    split.write_text(line + "\n")
    with pytest.raises(CreamError, match=needle):
        datamodule("kitti", kitti_root, *KITTI_SPLITS, f"dataset.splits.train={split}").setup()


def test_missing_calibration_and_corrupt_scan(tmp_path):
    make_kitti(tmp_path, frames=1, points=50)
    (tmp_path / DRIVE / "velodyne_points/data/0000000000.bin").write_bytes(b"\0" * 10)
    dm = datamodule("kitti", tmp_path, *KITTI_SPLITS)
    dm.setup()
    with pytest.raises(CreamError, match="corrupt Velodyne scan .*0000000000.bin"):
        dm.datasets["test"][0]
    (tmp_path / DATE / "calib_velo_to_cam.txt").unlink()
    with pytest.raises(CreamError, match="KITTI calibration file not found: .*calib_velo_to_cam.txt"):
        datamodule("kitti", tmp_path, *KITTI_SPLITS).setup()


def test_missing_root(tmp_path):
    with pytest.raises(CreamError, match=f"kitti root not found: {tmp_path}/nope \\(expected <date>/"):
        datamodule("kitti", tmp_path / "nope").setup()
