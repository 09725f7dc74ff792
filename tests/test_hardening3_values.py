"""Hardening III, values (issue 37, items 4, 5, 10 and parts of 7 and of the tracebacks): NaN and inf never
pass a range, depth_scale is a finite number > 0 wherever it is read, a huge steps_per_epoch costs no memory,
a labelled fraction that rounds is said, the pool teacher's hints name the keys to set, teacher.target imports
nothing before it is refused, and the last value tracebacks are one line with exit code 2."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from cream.errors import CreamError, exit_on_error
from cream.settings.composed import validate, validate_dataset
from cream.typed import require_number
from helpers.cli import run_cli
from helpers.config import compose_cfg


def one_error_line(proc) -> str:
    """Exit code 2, no traceback, and one `error:` line, the last on stderr (log lines may precede it)."""
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    errors = [line for line in lines if "error" in line.lower()]
    assert errors == [lines[-1]] and lines[-1].startswith("error: "), proc.stderr[-3000:]
    return lines[-1]


def refused(cfg) -> str:
    with pytest.raises(CreamError) as err:
        validate(cfg)
    assert "\n" not in str(err.value)
    return str(err.value)


@pytest.fixture(scope="module")
def composed(tmp_path_factory, data_dir):
    """compose(base) -> a fresh copy of the train config `debug=fast <base>` composes, each base composed once
    (composing is most of a case's time); `keys` are then set as a command line would set them."""
    root, cache = tmp_path_factory.mktemp("values"), {}

    def make(*base: str, **keys: Any) -> DictConfig:
        if base not in cache:
            cache[base] = compose_cfg(["debug=fast", *base], root, data_dir)
        cfg = copy.deepcopy(cache[base])
        with open_dict(cfg):
            for key, value in keys.items():
                OmegaConf.update(cfg, key.replace("__", "."), value, force_add=True)
        return cfg

    return make


NAN, INF = math.nan, math.inf
KD, MODULE = ("regime=kd", "loss=silog"), ("regime=t", "teacher=module")
FEW = ("experiment=few_labels", "regime=t")


# ----- item 4: every float key finite and in range -----------------------------------------------------
@pytest.mark.parametrize(
    ("base", "key", "value", "start"),
    [
        ((), "dataset.max_depth", NAN, "dataset.max_depth must be a finite number greater than dataset.min_"),
        ((), "dataset.max_depth", INF, "dataset.max_depth must be a finite number greater than dataset.min_"),
        ((), "dataset.min_depth", NAN, "dataset.min_depth must be a finite number > 0 metres, got nan"),
        ((), "dataset.min_depth", -INF, "dataset.min_depth must be a finite number > 0 metres, got -inf"),
        ((), "dataset.labelled_fraction", NAN, "dataset.labelled_fraction must be a finite number in [0, 1]"),
        ((), "dataset.rgb_noise", NAN, "dataset.rgb_noise must be a finite number in [0, 1], got nan"),
        ((), "dataset.depth_noise", 1.0, "dataset.depth_noise must be in [0, 1), got 1.0"),
        ((), "dataset.fps", INF, "dataset.fps must be a finite number > 0, got inf"),
        ((), "dataset.hfov_deg", 180.0, "dataset.hfov_deg must be in (0, 180), got 180.0"),
        ((), "dataset.frames_per_scene", 0, "dataset.frames_per_scene must be an integer >= 1, got 0"),
        ((), "optim.lr", NAN, "optim.lr must be a finite number > 0, got nan (e.g. optim.lr=1e-4)"),
        ((), "optim.lr", INF, "optim.lr must be a finite number > 0, got inf"),
        ((), "optim.lr", True, "optim.lr must be a number > 0, got True"),
        ((), "optim.weight_decay", NAN, "optim.weight_decay must be a finite number >= 0, got nan"),
        ((), "optim.lr_gamma", NAN, "optim.lr_gamma must be a finite number in (0, 1], got nan"),
        ((), "regime.tensor_loss_weight", NAN, "regime.tensor_loss_weight must be a finite number > 0"),
        ((), "regime.tensor_loss_weight", 0.0, "regime.tensor_loss_weight must be a number > 0, got 0.0"),
        ((), "regime.stage1.lr", NAN, "regime.stage1.lr must be a finite number > 0, got nan"),
        (KD, "regime.distil_weight", INF, "regime.distil_weight must be a finite number >= 0, got inf"),
        (KD, "regime.distil_weight", -1.0, "regime.distil_weight must be a number >= 0, got -1.0"),
        (KD, "loss.lambd", NAN, "loss.lambd must be a finite number in [0, 1], got nan"),
        (KD, "loss.scale", 0, "loss.scale must be a number > 0, got 0"),
        (MODULE, "regime.stage2.lr_gamma", INF, "regime.stage2.lr_gamma must be a finite number in (0, 1]"),
        ((), "teacher.wait_min", INF, "teacher.wait_min must be a finite number >= 0, got inf"),
        ((), "teacher.wait_min", -1, "teacher.wait_min must be a number >= 0, got -1"),
    ],
)
def test_nan_inf_and_out_of_range_numbers_are_refused(base, key, value, start, composed):
    assert refused(composed(*base, **{key: value})).startswith(start)


@pytest.mark.parametrize(
    ("dataset", "key", "value", "start"),
    [
        ("nyu", "augment.gamma", NAN, "dataset.augment.gamma must be a finite number in [0, 1), got nan"),
        ("nyu", "augment.brightness", 1.5, "dataset.augment.brightness must be in [0, 1], got 1.5"),
        ("nyu", "augment.rotate_deg", INF, "dataset.augment.rotate_deg must be a finite number in [0, 180]"),
        ("nyu", "augment.scale", [1, NAN], "dataset.augment.scale[1] must be a finite number in (0, 4]"),
        ("nyu", "augment.scale", [1.2, 1.0], "dataset.augment.scale must be [min, max] with min <= max"),
        ("nyu", "val_scenes", 1.0, "dataset.val_scenes must be in [0, 1), got 1.0"),
        ("nyu", "crop", [45, 471, 41, NAN], "dataset.crop[3] must be a finite number >= 0, got nan"),
        ("nyu", "crop", [45, 40, 41, 601], "dataset.crop must be [top, bottom, left, right] with top < bot"),
        ("nyu", "intrinsics", [0, 519, 325, 253], "dataset.intrinsics fx must be a number > 0, got 0.0"),
        ("nyu", "intrinsics", [518, 519, NAN, 253], "dataset.intrinsics cx must be a finite number >= 0"),
        ("tum", "max_dt", NAN, "dataset.max_dt must be a finite number > 0, got nan"),
        ("folder", "invalid_value", NAN, "dataset.invalid_value must be a finite number, got nan"),
        ("kitti", "crop", [0.4, 0.99, 0.03, 1.5], "dataset.crop[3] must be in [0, 1], got 1.5"),
    ],
)
def test_real_dataset_numbers_are_refused(dataset, key, value, start, composed):
    with pytest.raises(CreamError) as err:
        validate_dataset(composed(f"dataset={dataset}", **{f"dataset.{key}": value}))
    assert str(err.value).startswith(start), str(err.value)


def test_the_shipped_configs_pass(composed):
    for base in [(), ("dataset=nyu",), ("dataset=tum",), ("dataset=folder",), ("dataset=kitti",), KD, FEW]:
        validate(composed(*base))


def test_require_number():
    assert require_number(3, "k", gt=0) == 3.0 and isinstance(require_number(3, "k", gt=0), float)
    for value, message in [
        (NAN, "k must be a finite number in [0, 1], got nan"),
        (True, "k must be in [0, 1], got True"),
        ("0.5", "k must be in [0, 1], got '0.5'"),
        (2, "k must be in [0, 1], got 2"),
    ]:
        with pytest.raises(CreamError) as err:
            require_number(value, "k", ge=0, le=1)
        assert str(err.value) == message


@pytest.fixture(scope="module")
def header(composed) -> tuple[dict, dict]:
    """The state_dict and hyper_parameters train.py writes for an untrained debug=fast student."""
    from cream.regimes.factory import build_module
    from cream.settings.training import train_settings

    module = build_module(train_settings(validate(composed())), metric_kwargs={}, teacher=None)
    return module.state_dict(), dict(module.hparams)


def fake_checkpoint(header, path: Path, **dataset) -> Path:
    """A train.py checkpoint whose recorded dataset config has `dataset` set."""
    state, hparams = header
    hparams = copy.deepcopy(hparams)
    hparams["config"]["dataset"].update(dataset)
    torch.save({"state_dict": state, "hyper_parameters": hparams}, path)
    return path


@pytest.mark.parametrize("cap", ["min_depth", "max_depth"])
def test_a_checkpoint_with_nan_caps_is_refused_when_loaded(cap, header, tmp_path):
    from cream.runtime.checkpoint import load_trained
    from cream.runtime.predictor import load_predictor

    ckpt = fake_checkpoint(header, tmp_path / "nan.ckpt", **{cap: NAN})
    for load in (load_trained, load_predictor):
        with pytest.raises(CreamError) as err:
            load(str(ckpt))
        msg = str(err.value)
        assert msg.startswith(f"checkpoint {ckpt}: config.dataset.{cap} must be a finite number"), msg
        assert msg.endswith("got nan; retrain it, or pass another checkpoint")


def test_eval_of_a_checkpoint_with_inf_caps_is_one_line(header, tmp_path, data_dir, capsys):
    from cream.tasks.evaluate import evaluate

    ckpt = fake_checkpoint(header, tmp_path / "inf.ckpt", max_depth=INF)
    cfg = compose_cfg([f"ckpt={ckpt}"], tmp_path, data_dir, name="eval")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(evaluate)(cfg, overrides=[])
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and "\n" not in err
    assert err.startswith(f"error: checkpoint {ckpt}: config.dataset.max_depth must be a finite number")


# ----- item 5: depth_scale ---------------------------------------------------------------------------------
@pytest.mark.parametrize("dataset", ["nyu", "tum", "folder"])
@pytest.mark.parametrize("scale", [0, -1000, NAN, INF])
def test_dataset_depth_scale_must_be_a_finite_number_above_zero(dataset, scale, composed):
    with pytest.raises(CreamError) as err:
        validate_dataset(composed(f"dataset={dataset}", dataset__depth_scale=scale))
    assert str(err.value).startswith("dataset.depth_scale must be a ")
    assert "> 0, got " in str(err.value) and "1000 for millimetres" in str(err.value)


def test_predict_depth_scale_zero_is_refused_before_any_work(tmp_path, data_dir, capsys):
    from cream.tasks.predict import predict

    image = tmp_path / "im.png"
    cv2.imwrite(str(image), np.zeros((48, 64, 3), np.uint8))
    out = tmp_path / "out"
    cfg = compose_cfg(
        [f"input={image}", f"output={out}", "depth_scale=0"], tmp_path, data_dir, name="predict"
    )
    with pytest.raises(SystemExit) as stop:
        exit_on_error(predict)(cfg)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and "\n" not in err
    assert err.startswith("error: depth_scale must be a number > 0, got 0 (PNG value / depth_scale = metres")
    assert not out.exists()  # nothing written, no 5000 chosen instead


@pytest.mark.parametrize("scale", [0, NAN])
def test_slam_sequence_depth_scale_must_be_a_finite_number_above_zero(scale, tmp_path):
    from cream.settings.slam_keys import sequence_settings

    needle = r"^sequence.depth_scale must be a (finite )?number > 0, got (0|nan)"
    with pytest.raises(CreamError, match=needle):
        sequence_settings(
            {"source": "tum", "depth_scale": scale, "root": str(tmp_path), "name": "seq", "max_dt": 0.02}
        )


def test_check_data_fails_a_split_without_one_valid_depth_pixel():
    from cream.data.check import problems

    split = {"samples": 3, "missing": 0, "without_gt": 0, "corrupt_count": 0, "checked_frames": 3}
    report = {"splits": {"train": {**split, "depth": {"valid_fraction": 0.0}}}}
    assert problems(report) == [
        "train: no valid depth pixel in the 3 frame(s) read (check the depth files, dataset.depth_scale "
        "and dataset.invalid_value)"
    ]
    report["splits"]["train"]["depth"]["valid_fraction"] = 0.5
    assert problems(report) == []


def test_check_data_intrinsics_of_two_numbers_is_one_line(tmp_path, data_dir, capsys):
    from cream.tasks.check_data import check_data

    cfg = compose_cfg(["dataset=folder", "dataset.intrinsics=[1,2]"], tmp_path, data_dir, name="check_data")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(check_data)(cfg)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and "\n" not in err
    assert err.startswith("error: dataset.intrinsics must be 4 numbers [fx, fy, cx, cy] in pixels"), err
    assert "got [1.0, 2.0]" in err


# ----- item 10: steps_per_epoch ----------------------------------------------------------------------------
def eager_order(pool: list[int], seed: int, epoch: int, total: int, rank: int, ranks: int) -> list[int]:
    """The order the sampler built as one list before (the reference the lazy draw must reproduce)."""
    pool_t, g, parts, n = torch.tensor(pool), torch.Generator().manual_seed(seed + epoch), [], 0
    while n < total:
        parts.append(pool_t[torch.randperm(len(pool_t), generator=g)])
        n += len(pool_t)
    return torch.cat(parts)[:total][rank::ranks].tolist()


def sampler(pool: list[int], samples: int | None, rank: int = 0, ranks: int = 1):
    from cream.data.resumable import ResumableSampler

    s = ResumableSampler(list(range(20)), seed=7, pool=lambda: pool, samples=samples, epoch=lambda: 2)
    s.num_replicas, s.rank = ranks, rank
    return s


@pytest.mark.parametrize(("samples", "ranks", "skip"), [(None, 1, 0), (23, 1, 5), (17, 3, 4), (40, 2, 0)])
def test_the_lazy_order_is_the_one_the_list_gave(samples, ranks, skip):
    pool = [1, 3, 4, 8, 9, 12, 15]
    for rank in range(ranks):
        s = sampler(pool, samples, rank, ranks)
        total = len(s) * ranks
        s.resume_at = (2, skip)
        assert list(s) == eager_order(pool, 7, 2, total, rank, ranks)[skip:]


def test_a_billion_steps_builds_no_index_list():
    import itertools
    import time
    import tracemalloc

    s = sampler(list(range(10)), samples=10**9 * 12)  # steps_per_epoch=10**9 at batch 12
    tracemalloc.start()
    tic = time.perf_counter()
    first = list(itertools.islice(iter(s), 25))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(s) == 12 * 10**9 and len(first) == 25 and set(first) <= set(range(10))
    assert peak < 1_000_000 and time.perf_counter() - tic < 1.0  # the pool's size, not the epoch's


# ----- item 7: labelled_fraction, teacher.target, the pool teacher's hints ---------------------------------
def test_a_fraction_that_rounds_is_said_with_the_real_count(composed, caplog):
    from cream.data import build_datamodule

    dm = build_datamodule(validate(composed(dataset__labelled_fraction=1e-9)).dataset)
    dm.prepare_data()
    with caplog.at_level("WARNING", logger="cream.data.datamodule"):
        dm.setup()
    counts = dm.frame_counts()
    frames = counts["labelled"] + counts["unlabelled"]
    said = [m for m in caplog.messages if "labelled_fraction" in m]
    assert said == [
        f"dataset.labelled_fraction=1e-09 labels {counts['labelled']} of the {frames} training frames, a "
        f"fraction of {counts['labelled'] / frames:.3g} (whole scenes of {dm.label_unit()} frames, at least "
        "one); metrics.json records the real count (frames.labelled)"
    ]


def test_an_exact_fraction_is_not_said(caplog):
    from cream.data.datamodule import say_rounded_fraction

    with caplog.at_level("WARNING", logger="cream.data.datamodule"):
        say_rounded_fraction(0.25, 12, 48, 12)
        say_rounded_fraction(1.0, 48, 48, 12)
    assert caplog.messages == []


def test_teacher_target_in_the_standard_library_is_refused_before_any_import(composed):
    sys.modules.pop("this", None)
    msg = refused(composed(*MODULE, teacher__features="body", teacher__target="this.X"))
    assert msg.startswith("teacher.target=this.X names Python's standard library (this)")
    assert "this" not in sys.modules  # `import this` prints the Zen of Python: nothing ran
    msg = refused(composed(*MODULE, teacher__features="body", teacher__target="no_such_pkg_zz.Net"))
    assert msg == (
        "teacher.target=no_such_pkg_zz.Net: no installed package 'no_such_pkg_zz' (pip install it, or fix "
        "teacher.target)"
    )


def test_the_module_teacher_builder_refuses_the_standard_library_before_importing():
    """The builder every path reaches (a head file's config, eval's diagnostics), not only train's check."""
    from cream.models.pretrained import teacher_class

    sys.modules.pop("this", None)
    with pytest.raises(CreamError, match=r"^teacher.target=this.X names Python's standard library \(this\)"):
        teacher_class("this.X")
    assert "this" not in sys.modules


def test_pool_epochs_zero_names_the_pool_key(composed):
    msg = refused(composed(*FEW, teacher__pool__epochs=0))
    assert msg == "teacher.pool.epochs must be an integer >= 1, got 0 (e.g. teacher.pool.epochs=4)"


def test_a_misspelt_pool_dataset_key_lists_the_valid_ones(composed):
    msg = refused(composed(*FEW, teacher__pool__dataset__heigth=8))
    assert msg.startswith("unknown key 'teacher.pool.dataset.heigth' (valid teacher.pool.dataset keys: name,")
    assert ", height, width," in msg


def test_a_truncated_pool_teacher_names_the_pool_not_a_train_command(composed, tmp_path):
    from cream.settings.training import teacher_settings
    from cream.transfer.teacher_supply import teacher_for

    path = tmp_path / "small-pool.pt"
    cfg = validate(composed(*FEW, teacher__checkpoint=str(path)))
    path.write_bytes(b"PK\x03\x04 truncated")

    def train(_):
        raise AssertionError("nothing trains: the file is there")

    with pytest.raises(CreamError) as err:
        teacher_for(teacher_settings(cfg), train)
    msg = str(err.value)
    assert msg.startswith(f"teacher checkpoint {path} is corrupt or not a torch file")
    assert msg.endswith(
        f"; delete {path} and rerun: the first student that finds no file trains it again on teacher.pool "
        "(teacher.pool.epochs, teacher.pool.dataset), or set teacher.checkpoint=<a teacher file>"
    )
    assert "regime=teacher" not in msg


def test_wait_min_that_is_no_number(composed):
    from cream.settings.training import teacher_settings
    from cream.transfer.teacher_supply import wait_minutes

    cfg = composed(teacher__wait_min="abc")
    assert refused(cfg) == "teacher.wait_min must be a number >= 0, got 'abc' (0: do not wait)"
    with pytest.raises(CreamError, match="teacher.wait_min must be a number >= 0, got 'abc'"):
        wait_minutes(teacher_settings(cfg))


# ----- the same through the root scripts -------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "start"),
    [
        (["dataset.max_depth=nan"], "error: dataset.max_depth must be a finite number greater than"),
        (["teacher.wait_min=abc"], "error: teacher.wait_min must be a number >= 0, got 'abc'"),
        (
            ["experiment=few_labels", "+teacher.pool.dataset.heigth=8"],
            "error: unknown key 'teacher.pool.dataset.heigth' (valid teacher.pool.dataset keys: ",
        ),
    ],
)
def test_train_refuses_with_one_line(args, start, tmp_path, data_dir):
    line = one_error_line(run_cli(["train.py", "debug=fast", *args], tmp_path, data_dir))
    assert line.startswith(start), line
    assert not list(tmp_path.rglob("*.ckpt"))


@pytest.mark.slow
def test_eval_refuses_a_checkpoint_with_nan_caps(header, tmp_path, data_dir):
    ckpt = fake_checkpoint(header, tmp_path / "nan.ckpt", max_depth=NAN)
    line = one_error_line(run_cli(["eval.py", f"ckpt={ckpt}"], tmp_path, data_dir))
    assert line.startswith(f"error: checkpoint {ckpt}: config.dataset.max_depth must be a finite number")
    assert not list((tmp_path / "logs").rglob("metrics.json"))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "start"),
    [
        (["dataset.depth_scale=0"], "error: dataset.depth_scale must be a number > 0, got 0.0"),
        (["dataset.intrinsics=[1,2]"], "error: dataset.intrinsics must be 4 numbers [fx, fy, cx, cy]"),
    ],
)
def test_check_data_refuses_with_one_line(args, start, tmp_path, data_dir):
    line = one_error_line(run_cli(["check_data.py", "dataset=folder", *args], tmp_path, data_dir))
    assert line.startswith(start), line
    assert not list(tmp_path.rglob("report.json"))


@pytest.mark.slow
def test_predict_refuses_depth_scale_zero(tmp_path, data_dir):
    image = tmp_path / "im.png"
    cv2.imwrite(str(image), np.zeros((48, 64, 3), np.uint8))
    out = tmp_path / "out"
    args = ["predict.py", f"input={image}", f"output={out}", "depth_scale=0"]
    line = one_error_line(run_cli(args, tmp_path, data_dir))
    assert line.startswith("error: depth_scale must be a number > 0, got 0"), line
    assert not out.exists()
