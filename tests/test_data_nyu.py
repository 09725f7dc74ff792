"""NYU Depth v2: the labelled .mat (HDF5, lazily read) with splits.mat, and the sync list layout."""

from __future__ import annotations

import pickle

import h5py
import numpy as np
import pytest
import scipy.io
import torch

from cream.data.nyu import NyuSource
from cream.errors import CreamError
from helpers.data import (
    NYU_H,
    NYU_W,
    datamodule,
    make_nyu_labelled,
    make_nyu_sync,
    nyu_depth,
    rgb_image,
    write_png,
)


@pytest.fixture(scope="module")
def nyu_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("nyu")
    make_nyu_labelled(root)  # train = MATLAB frames 1, 3; test = 2, 4
    return root


@pytest.fixture(scope="module")
def sync_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("nyusync")
    make_nyu_sync(root)
    return root


def test_labelled_axis_order_metric_depth_and_splits(nyu_root):
    dm = datamodule("nyu", nyu_root)
    dm.setup()
    assert [r.rgb for r in dm.datasets["test"].records] == [1, 3]  # 1-based MATLAB indices
    train, val = ([r.rgb for r in dm.datasets[s].records] for s in ("train", "val"))
    assert sorted(train + val) == [0, 2] and len(val) == 1  # one of the two training scenes, held out
    assert dm.val_split == "val"
    frame = dm.source.load(dm.datasets["test"].records[0])
    assert frame.rgb.shape == (NYU_H, NYU_W, 3) and frame.depth.shape == (NYU_H, NYU_W)
    np.testing.assert_array_equal(frame.rgb, rgb_image(NYU_H, NYU_W, 1))
    np.testing.assert_allclose(frame.depth, nyu_depth(1))
    sample = dm.datasets["test"][0]
    assert sample["image"].shape == (3, 240, 320)  # the network input at the training resolution
    assert sample["depth"].shape == (1, 480, 640)  # the ground truth at native resolution
    np.testing.assert_allclose(
        sample["K"][0].numpy(), [518.8579 / 2, 0, (325.5824 + 0.5) / 2 - 0.5], rtol=1e-5
    )
    assert dm.metric_kwargs == {
        "min_depth": 0.001,
        "max_depth": 10.0,
        "crop": (45, 471, 41, 601),
        "crop_fractional": False,
    }
    assert dm.protocol().source["gt"] == "labelled depths (filled)"


def test_validation_holds_out_whole_training_scenes(tmp_path):
    make_nyu_labelled(tmp_path, n=20, train=tuple(range(1, 17)), test=(17, 18, 19, 20), per_scene=2)
    dm = datamodule("nyu", tmp_path)
    dm.setup()
    names = dm.source._scene_names()
    train = {names[r.rgb] for r in dm.datasets["train"].records}
    val = {names[r.rgb] for r in dm.datasets["val"].records}
    assert len(val) == 1 and not train & val  # 10% of 8 scenes, rounded up to one; no room in both
    assert len(dm.datasets["train"]) + len(dm.datasets["val"]) == 16 and dm.val_split == "val"
    more = datamodule("nyu", tmp_path, "dataset.val_scenes=0.25")
    more.setup()
    assert len(more.datasets["val"]) == 4
    on_test = datamodule("nyu", tmp_path, "dataset.val_scenes=0")
    on_test.setup()
    assert [r.rgb for r in on_test.datasets["val"].records] == [16, 17, 18, 19]
    assert on_test.val_split == "test" and len(on_test.datasets["train"]) == 16


def test_sync_validation_holds_out_scene_folders(sync_root):
    dm = datamodule("nyu", sync_root, "dataset.layout=sync", "dataset.val_scenes=0.5")
    dm.setup()
    folder = lambda ds: {str(r.rgb).split("/")[-2] for r in ds.records}  # noqa: E731
    assert folder(dm.datasets["val"]) and not folder(dm.datasets["val"]) & folder(dm.datasets["train"])


def test_raw_depths_holes_are_invalid_and_val_count_holds_out_train(nyu_root):
    dm = datamodule("nyu", nyu_root, "dataset.gt=rawDepths", "dataset.val_count=1")
    dm.setup()
    assert [r.rgb for r in dm.datasets["train"].records] == [0] and [
        r.rgb for r in dm.datasets["val"].records
    ] == [2]
    s = dm.datasets["test"][0]
    assert not s["valid"][0, ::7, ::5].any() and s["valid"][0, 1::7, 1::5].all()
    assert (s["depth"][~s["valid"]] == 0).all()
    assert "rawDepths" in dm.protocol().source["gt"]


def test_labelled_file_is_opened_lazily_per_process_and_pickles(nyu_root):
    source = NyuSource(dict(datamodule("nyu", nyu_root).source.cfg))
    assert source._h5 is None  # nothing opened in __init__
    source.load(source.inventory("train").records[0])
    assert source._h5 is not None
    clone = pickle.loads(pickle.dumps(source))  # what a spawned loader worker receives
    assert clone._h5 is None


def test_labelled_loader_with_two_workers(nyu_root):
    dm = datamodule(
        "nyu",
        nyu_root,
        "dataset.num_workers=2",
        "dataset.val_scenes=0",
        "dataset.batch_size=2",
        "dataset.height=48",
        "dataset.width=64",
    )
    dm.setup()
    batch = next(iter(dm.train_dataloader()))
    assert batch["image"].shape == (2, 3, 48, 64) and batch["depth"].shape == (2, 1, 48, 64)
    assert batch["valid"].any() and torch.isfinite(batch["K"]).all()


def test_sync_layout_millimetre_pngs_and_focal(sync_root):
    dm = datamodule("nyu", sync_root, "dataset.layout=sync")
    dm.setup()
    # the train list's 3 frames over 2 scene folders: one folder is held out as val
    assert len(dm.datasets["train"]) + len(dm.datasets["val"]) == 3 and len(dm.datasets["test"]) == 1
    frame = dm.source.load(dm.datasets["test"].records[0])
    np.testing.assert_allclose(frame.depth, np.round(nyu_depth(3) * 1000) / 1000, atol=1e-6)
    assert frame.K[0, 0] == frame.K[1, 1] == pytest.approx(518.8579)


# ---------------------------------------------------------------------------------------------- bad input
def fails(match: str, *args, split: str = "train"):
    with pytest.raises(CreamError, match=match):
        dm = datamodule(*args)
        dm.setup()
        dm.datasets[split][0]


def test_missing_root_names_the_path_and_layout(tmp_path):
    fails(
        f"nyu root not found: {tmp_path}/absent \\(expected nyu_depth_v2_labeled.mat and splits.mat\\)",
        "nyu",
        tmp_path / "absent",
    )


def test_not_hdf5_and_missing_datasets(tmp_path):
    (tmp_path / "nyu_depth_v2_labeled.mat").write_bytes(b"MATLAB 5.0 MAT-file" + bytes(200))
    fails("is not a MATLAB v7.3 \\(HDF5\\) file", "nyu", tmp_path)
    with h5py.File(tmp_path / "nyu_depth_v2_labeled.mat", "w") as f:
        f.create_dataset("images", (2, 3, 8, 6), np.uint8)
    fails("has no dataset 'depths' \\(found: images\\)", "nyu", tmp_path)


def test_splits_file_without_test_indices(tmp_path):
    make_nyu_labelled(tmp_path, n=2, train=(1,), test=(2,))
    scipy.io.savemat(str(tmp_path / "splits.mat"), {"trainNdxs": np.array([[1.0]])})
    fails("splits.mat has no 'testNdxs' \\(found: trainNdxs\\)", "nyu", tmp_path)


def test_sync_list_errors(tmp_path, sync_root):
    bad = tmp_path / "list.txt"
    bad.write_text(
        "# a comment\nkitchen_0000/rgb_00000.jpg kitchen_0000/sync_depth_00000.png 518.8\nonly_one_field\n"
    )
    fails(f"{bad}:3: 1 fields", "nyu", sync_root, "dataset.layout=sync", f"dataset.lists.train={bad}")
    bad.write_text("kitchen_0000/rgb_00000.jpg kitchen_0000/missing.png 518.8\n")
    fails(
        "1 listed file\\(s\\) missing .*missing.png; .*dataset.skip_corrupt=true",
        "nyu",
        sync_root,
        "dataset.layout=sync",
        f"dataset.lists.train={bad}",
    )


def test_eight_bit_depth_png_is_refused_and_skip_corrupt_skips(tmp_path):
    make_nyu_sync(tmp_path)
    write_png(tmp_path / "kitchen_0000/sync_depth_00000.png", np.full((NYU_H, NYU_W), 30, np.uint8))
    fails("sync_depth_00000.png is 8-bit, expected 16-bit", "nyu", tmp_path, "dataset.layout=sync")
    dm = datamodule("nyu", tmp_path, "dataset.layout=sync", "dataset.skip_corrupt=true")
    dm.setup()
    sample = dm.datasets["train"][0]  # the corrupt frame 0 is skipped, frame 1 comes instead
    assert sample["path"].endswith("rgb_00001.jpg") and dm.datasets["train"].skipped == 1
