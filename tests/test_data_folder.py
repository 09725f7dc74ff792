"""The bring-your-own-data folder dataset: pairing by name or list, scale, invalid value, K, errors."""

from __future__ import annotations

import numpy as np
import pytest

from cream.errors import CreamError
from helpers.data import datamodule, make_folder, nyu_depth, rgb_image, write_png


@pytest.fixture(scope="module")
def folder_root(tmp_path_factory):
    return make_folder(tmp_path_factory.mktemp("folder"))


def test_pairs_by_name_and_reports_unpaired(folder_root):
    dm = datamodule("folder", folder_root)
    dm.setup()
    inv = dm.source.inventory("train")
    assert len(inv.records) == 3 and inv.unpaired == [str(folder_root / "train/rgb/orphan.png")]
    frame = dm.source.load(inv.records[2])
    np.testing.assert_allclose(frame.depth, np.round(nyu_depth(2, 120, 160) * 1000) / 1000, atol=1e-6)
    assert frame.K is None and "K" not in dm.datasets["test"][0]


def test_scale_invalid_value_intrinsics_and_list_file(folder_root):
    lst = folder_root / "pairs.txt"
    lst.write_text("# rgb depth\ntrain/rgb/frame_001.png train/depth/frame_001.png\n")
    dm = datamodule(
        "folder",
        folder_root,
        f"dataset.splits.train={lst.name}",
        "dataset.depth_scale=100",
        "dataset.invalid_value=1000",
        "dataset.intrinsics=[100,100,79.5,59.5]",
    )
    dm.setup()
    assert len(dm.datasets["train"]) == 1
    frame = dm.source.load(dm.datasets["train"].records[0])
    raw = np.round(nyu_depth(1, 120, 160) * 1000)
    np.testing.assert_allclose(frame.depth, np.where(raw == 1000, 0, raw / 100), atol=1e-5)
    assert dm.datasets["train"][0]["K"].shape == (3, 3)


def test_size_mismatch_corrupt_image_and_empty_split(tmp_path):
    make_folder(tmp_path, per_split=1)
    write_png(tmp_path / "val/rgb/frame_000.png", rgb_image(60, 80, 0))
    (tmp_path / "test/rgb/frame_000.png").write_bytes(b"\x89PNG not really")
    dm = datamodule("folder", tmp_path)
    dm.setup()
    with pytest.raises(CreamError, match="is 80x60 but depth .*frame_000.png is 160x120"):
        dm.datasets["val"][0]
    with pytest.raises(CreamError, match="corrupt or unreadable image: .*test/rgb/frame_000.png"):
        dm.datasets["test"][0]
    (tmp_path / "empty/rgb").mkdir(parents=True)
    (tmp_path / "empty/depth").mkdir()
    with pytest.raises(CreamError, match="folder train split is empty"):
        datamodule("folder", tmp_path, "dataset.splits.train=empty").setup()
