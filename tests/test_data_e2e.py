"""`python train.py dataset=<nyu|kitti|tum|folder> dataset.root=<tree>` and `check_data.py` end to end on tiny
trees in the real layouts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.tasks.check_data import check_data
from cream.tasks.train import train
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.data import KITTI_SPLITS, make_folder, make_kitti, make_nyu_labelled, make_tum, tum_sequences

pytestmark = pytest.mark.slow  # every test trains on or runs check_data.py over the four dataset trees


@pytest.fixture(scope="module")
def trees(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("trees")
    make_nyu_labelled(base / "nyu", n=6, train=(1, 2, 3, 4), test=(5, 6), per_scene=2)  # 2 scenes
    make_kitti(
        base / "kitti", frames=2, points=4000, sizes={"2011_09_26": (375, 1242), "2011_09_28": (370, 1224)}
    )
    mixed = [f"{d}/{d}_drive_0001_sync 0 l" for d in ("2011_09_26", "2011_09_28")]  # two native sizes
    (base / "kitti/splits/tiny/mixed.txt").write_text("\n".join(mixed) + "\n")
    make_tum(base / "tum", frames=5, size=(120, 160))
    make_folder(base / "folder", per_split=2)
    return base


ARGS = {
    "nyu": [],
    "kitti": [
        *KITTI_SPLITS,
        "dataset.splits.test=splits/tiny/mixed.txt",
        "dataset.height=32",
        "dataset.width=96",
    ],
    "tum": tum_sequences(),
    "folder": [],
}


def fast_cfg(name: str, trees: Path, out: Path, *extra: str):
    return compose_cfg(
        [
            "debug=fast",
            f"dataset={name}",
            f"dataset.root={trees / name}",
            "dataset.batch_size=2",
            "dataset.eval_batch_size=2",
            "dataset.num_workers=0",
            *ARGS[name],
            *extra,
        ],
        out,
        out / "data",
    )


@pytest.mark.parametrize("name", ["nyu", "kitti", "tum", "folder"])
def test_train_runs_end_to_end(name, trees, tmp_path):
    result = train(fast_cfg(name, trees, tmp_path))
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written["dataset"] == name and set(written["test"]) == set(METRIC_KEYS)
    assert written["protocol"]["max_depth"] == {"kitti": 50.0}.get(name, 10.0)
    assert result["test"]["abs_rel"] >= 0
    assert written["protocol"].get("gt") or name == "folder"  # the ground truth source is named


def test_a_training_split_smaller_than_a_batch_is_one_line(trees, tmp_path):
    with pytest.raises(
        CreamError, match=r"nyu training split has 2 frame\(s\), fewer than dataset.batch_size=3"
    ):
        train(fast_cfg("nyu", trees, tmp_path, "dataset.batch_size=3"))


def test_check_command_reports_previews_and_dumps(trees, tmp_path):
    proc = run_cli(
        ["check_data.py", "dataset=nyu", f"dataset.root={trees / 'nyu'}", "dump=1"], tmp_path, tmp_path / "d"
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = next((tmp_path / "logs/check_data/runs").iterdir())
    report = json.loads((out / "report.json").read_text())
    assert report["ok"] and report["protocol"]["gt"] == "labelled depths (filled)"
    assert report["protocol"]["crop"] == [45, 471, 41, 601] and report["protocol"]["max_depth"] == 10.0
    test = report["splits"]["test"]
    assert (
        test["samples"] == 2
        and test["native_sizes"] == ["640x480"]
        and test["depth"]["valid_fraction"] == 1.0
    )
    assert (out / "preview_train.png").is_file() and (out / "report.md").is_file()
    import numpy as np

    depth = np.load(out / "sample_1_depth.npy")
    assert depth.dtype == np.float32 and depth.shape == (480, 640)
    assert (out / "sample_1_rgb.png").is_file()
    assert "| test | 2 | 0 |" in proc.stdout


def test_check_fails_on_missing_files_with_one_line(trees, tmp_path):
    split = tmp_path / "split.txt"
    split.write_text("2011_09_26/2011_09_26_drive_0001_sync 0 l\n2011_09_26/2011_09_26_drive_0001_sync 7 l\n")
    cfg = compose_cfg(
        ["dataset=kitti", f"dataset.root={trees / 'kitti'}", *KITTI_SPLITS, f"dataset.splits.test={split}"],
        tmp_path,
        tmp_path / "data",
        name="check_data",
    )
    with pytest.raises(
        CreamError, match="data check failed: test: 1 file\\(s\\) missing, first .*0000000007.png"
    ):
        check_data(cfg)
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert not report["ok"] and report["splits"]["test"]["samples"] == 1
    assert report["protocol"]["gt"].startswith("velodyne") and report["protocol"]["crop_fractional"]
