"""Bad input ends in one line on stderr and exit code 2, never a traceback (issue 13, items 3 to 6).

Resume checkpoints of another regime or network, values that are valid YAML but not valid settings,
`dataset.limit`, and folders or disks that cannot be written. The checks run in-process where they can; one
subprocess per item checks the exit code and the single stderr line.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
import torch
from omegaconf import open_dict

from cream.errors import CreamError, exit_on_error
from cream.settings.composed import validate, validate_dataset
from helpers.cli import run_cli
from helpers.config import compose_cfg, composition_message, group_options


def one_error_line(proc) -> str:
    """Exit code 2 and one `error:` line, the last on stderr (log lines such as the seed's may precede)."""
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    errors = [line for line in lines if "error" in line.lower() or "Traceback" in line]
    assert errors == [lines[-1]] and lines[-1].startswith("error: "), proc.stderr[-3000:]
    return lines[-1]


def a_file(tmp_path: Path) -> Path:
    """A regular file where a folder should be: mkdir below it fails (ENOTDIR) even for root."""
    path = tmp_path / "file"
    path.write_text("not a folder")
    return path


# ----- item 3: resume= a checkpoint of another regime or network ------------------------------------------
def fake_checkpoint(make_cfg, path: Path, overrides: list[str], regime: str | None = None) -> Path:
    """What train.py's last.ckpt holds for these overrides, without training (weights and hparams)."""
    from cream.regimes.factory import build_module
    from cream.settings.training import train_settings

    cfg = validate(make_cfg(["debug=fast", *overrides]))
    module = build_module(train_settings(cfg), metric_kwargs={}, teacher=None)
    hparams = dict(module.hparams)
    if regime is not None:
        hparams["regime"] = regime
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams, "global_step": 3}, path)
    return path


def test_resume_of_a_teacher_checkpoint_in_a_student_run(make_cfg, tmp_path):
    from cream.tasks.train import train

    ckpt = fake_checkpoint(make_cfg, tmp_path / "teacher_last.ckpt", ["regime=teacher"])
    with pytest.raises(CreamError) as err:
        train(make_cfg(["debug=fast", f"resume={ckpt}"]))
    msg = str(err.value)
    assert msg.startswith(
        f"resume checkpoint {ckpt} holds regime teacher, network teacher(layers=[1, 1, 1, 1]"
    )
    assert "this run trains regime r, network student(nd_kernels=[5, 5, 7]" in msg
    assert msg.endswith("use resume=auto, or a checkpoint of this regime and network")


def test_resume_of_another_regime_of_the_same_network(make_cfg, tmp_path):
    from cream.tasks.train import train

    ckpt = fake_checkpoint(make_cfg, tmp_path / "tr_last.ckpt", [], regime="tr")
    with pytest.raises(
        CreamError, match=r"holds regime tr, network student.*trains regime r.*another regime"
    ):
        train(make_cfg(["debug=fast", f"resume={ckpt}"]))


def test_resume_of_a_fitting_checkpoint_passes(make_cfg, tmp_path):
    from cream.regimes.factory import build_module
    from cream.runtime.checkpoint import check_resume_fits
    from cream.settings.training import train_settings

    ckpt = fake_checkpoint(make_cfg, tmp_path / "r_last.ckpt", [])
    check_resume_fits(
        ckpt, build_module(train_settings(validate(make_cfg(["debug=fast"]))), metric_kwargs={}, teacher=None)
    )
    bigger = build_module(
        train_settings(validate(make_cfg(["debug=fast", "model.nd_kernels=[5,5,9]"]))),
        metric_kwargs={},
        teacher=None,
    )
    with pytest.raises(CreamError, match=r"is \S+ there, \S+ here\); set resume=null to start afresh$"):
        check_resume_fits(ckpt, bigger, auto=True)


@pytest.mark.slow
def test_resume_mismatch_exits_with_one_line(make_cfg, tmp_path, data_dir):
    ckpt = fake_checkpoint(make_cfg, tmp_path / "teacher_last.ckpt", ["regime=teacher"])
    line = one_error_line(run_cli(["train.py", "debug=fast", f"resume={ckpt}"], tmp_path, data_dir))
    assert line.startswith(f"error: resume checkpoint {ckpt} holds regime teacher") and "resume=auto" in line


# ----- item 4: valid YAML, invalid settings ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("seed=abc", "seed must be an integer in [0, 2**32), got 'abc'"),
        ("seed=-1", "seed must be an integer in [0, 2**32), got -1"),
        ("dataset.batch_size=0", "dataset.batch_size must be an integer >= 1, got 0"),
        ("dataset.eval_batch_size=-2", "dataset.eval_batch_size must be an integer >= 1, got -2"),
        ("dataset.height=0", "dataset.height must be > 0 and divisible by 8, got 0"),
        ("dataset.width=-64", "dataset.width must be > 0 and divisible by 8, got -64"),
        ("dataset.num_workers=-1", "dataset.num_workers must be an integer >= 0, got -1"),
        ("dataset.min_depth=0", "dataset.min_depth must be > 0 metres"),
        ("dataset.max_depth=0.0001", "dataset.max_depth must be greater than dataset.min_depth"),
        ("optim.lr=-1", "optim.lr must be a number > 0, got -1"),
        ("optim.lr=abc", "optim.lr must be a number > 0, got 'abc'"),
        ("optim.weight_decay=-0.1", "optim.weight_decay must be a number >= 0"),
        ("optim.lr_step_epochs=0", "optim.lr_step_epochs must be an integer >= 1, got 0"),
        ("optim.lr_gamma=0", "optim.lr_gamma must be in (0, 1], got 0"),
        ("optim.lr_gamma=1.5", "optim.lr_gamma must be in (0, 1], got 1.5"),
    ],
)
def test_invalid_values_are_one_line(override, needle, make_cfg):
    with pytest.raises(CreamError) as err:
        validate(make_cfg(["debug=fast", override]))
    assert needle in str(err.value)


def test_eval_batch_size_and_export_dataset_values(tmp_path, data_dir):
    from cream.tasks.evaluate import evaluate
    from cream.tasks.export import export

    cfg = compose_cfg([f"ckpt={tmp_path}/none.ckpt", "batch_size=0"], tmp_path, data_dir, name="eval")
    with pytest.raises(CreamError, match="batch_size must be an integer >= 1, got 0"):
        evaluate(cfg, overrides=[])
    cfg = compose_cfg(["ckpt=null", "dataset.height=0"], tmp_path, data_dir, name="export")
    with pytest.raises(CreamError, match="dataset.height must be > 0"):
        export(cfg)


@pytest.mark.parametrize(
    ("overrides", "cuda", "needle"),
    [
        (["trainer=gpu"], (False, 0), "trainer.accelerator=gpu needs a CUDA GPU, but this machine has none"),
        (["trainer=ddp"], (False, 0), "use trainer=cpu"),
        (
            ["trainer=gpu", "trainer.devices=4"],
            (True, 1),
            "trainer.devices=4 asks for 4 GPUs, but this machine",
        ),
        (["trainer=gpu", "trainer.devices=[0,2]"], (True, 2), "asks for 3 GPUs, but this machine has 2"),
        (["trainer.devices=0"], (False, 0), "trainer.devices must be an integer >= 1"),
        (["trainer.devices=[0,1]"], (False, 0), "on the CPU, devices is a number of processes"),
    ],
)
def test_trainer_the_machine_lacks(overrides, cuda, needle, make_cfg, monkeypatch):
    from cream.settings.checks import check_trainer

    monkeypatch.setattr(torch.cuda, "is_available", lambda: cuda[0])
    monkeypatch.setattr(torch.cuda, "device_count", lambda: cuda[1])
    with pytest.raises(CreamError) as err:
        check_trainer(make_cfg(overrides))
    assert needle in str(err.value)


def test_a_precision_lightning_does_not_know_stops_train_before_any_work(make_cfg, tmp_path):
    from cream.tasks.train import train

    cfg = make_cfg(["debug=fast", "trainer.precision=bf17", f"paths.output_dir={tmp_path / 'run'}"])
    with pytest.raises(
        CreamError, match=r"^trainer.precision='bf17' is not a precision Lightning knows"
    ) as err:
        train(cfg)
    assert "\n" not in str(err.value) and not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.slow  # composes and builds a trainer per option (more than 2 s on a 2-core AVX2 CPU)
def test_trainers_this_machine_has_pass(make_cfg, monkeypatch):
    from cream.settings.checks import check_trainer

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    for overrides in (
        ["trainer=gpu"],
        ["trainer=ddp"],
        ["trainer=gpu", "trainer.devices=auto"],
        ["trainer=cpu"],
    ):
        check_trainer(make_cfg(overrides))
    check_trainer(make_cfg(["trainer.devices=4"]))  # CPU: devices are processes, any number


@pytest.mark.parametrize(
    "arg",
    [
        pytest.param(
            "trainer=gpu",
            marks=pytest.mark.skipif(
                torch.cuda.is_available(), reason="this machine has a GPU: trainer=gpu is valid here"
            ),
        ),
        "seed=abc",
        "optim.lr=-1",
    ],
)
@pytest.mark.slow
def test_invalid_settings_exit_with_one_line(arg, tmp_path, data_dir):
    line = one_error_line(run_cli(["train.py", "debug=fast", arg], tmp_path, data_dir))
    key = arg.split("=")[0]
    assert line.startswith(f"error: {arg if key == 'trainer' else key}"), line
    if key == "trainer":
        assert line.endswith("use trainer=cpu")


def test_debug_fast_with_the_default_callbacks_builds_a_trainer(make_cfg):
    import lightning as L
    from lightning.pytorch.callbacks import LearningRateMonitor, ProgressBar

    from cream.runtime.trainer_setup import trainer_callbacks
    from cream.settings.training import train_settings

    s = train_settings(make_cfg(["debug=fast", "callbacks=default"]))  # precision=auto: Lightning's value
    callbacks = trainer_callbacks(s.callbacks, s.trainer, [])
    names = {type(cb).__name__ for cb in callbacks}
    assert {"ModelCheckpoint", "DepthPanels", "ExportOnTrainEnd"} <= names
    assert not any(isinstance(cb, ProgressBar | LearningRateMonitor) for cb in callbacks)
    L.Trainer(**s.trainer, logger=False, callbacks=callbacks)  # Lightning refused it before


def test_constant_baseline_never_syncs_across_ranks(make_cfg, monkeypatch):
    """Under DDP only rank 0 scores the baseline: a sync would wait for ranks that never join (devices=4)."""
    from cream.data import build_datamodule
    from cream.evaluation import constant_baseline

    dm = build_datamodule(make_cfg(["debug=fast"]).dataset)
    dm.prepare_data()
    dm.setup()
    batches = list(dm.test_dataloader())
    monkeypatch.setattr(torch.distributed, "is_initialized", lambda: True)  # as inside a DDP run
    scores = constant_baseline(batches, 3.0, dm.metric_kwargs, "image")
    assert 0.0 <= scores["delta1"] <= 1.0


# ----- item 5: dataset.limit -------------------------------------------------------------------------------
@pytest.mark.parametrize("dataset", group_options("dataset"))
def test_the_documented_limit_composes_for_every_dataset(dataset, make_cfg):
    cfg = make_cfg([f"dataset={dataset}", "dataset.limit={train: 24}", "dataset.limit.test=5"])
    limit = validate_dataset(cfg).limit
    assert dict(limit) == {"train": 24, "val": None, "test": 5}


def test_limit_caps_the_frames_of_a_split(make_cfg):
    from cream.data import build_datamodule

    dm = build_datamodule(validate(make_cfg(["debug=fast", "dataset.limit={train: 5}"])).dataset)
    dm.setup()
    assert len(dm.datasets["train"]) == 5 and len(dm.datasets["val"]) == 6  # val: the whole split


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("dataset.limit={train: 0}", "dataset.limit.train must be >= 1, got 0 (omit it for no limit)"),
        ("dataset.limit.val=-3", "dataset.limit.val must be >= 1, got -3 (omit it for no limit)"),
    ],
)
def test_limit_of_zero_is_not_no_limit(override, needle, make_cfg):
    with pytest.raises(CreamError) as err:
        validate(make_cfg(["debug=fast", override]))
    assert needle in str(err.value)


@pytest.mark.parametrize("arg", ["dataset.limit={trian: 24}", "dataset.limit.trian=24"])
def test_unknown_split_in_limit(arg):
    needle = "unknown key 'dataset.limit.trian' (valid dataset.limit keys: train, val, test)"
    assert composition_message(["dataset=nyu", arg]) == needle


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["dataset.limit={trian: 24}"], "unknown key 'dataset.limit.trian' (valid dataset.limit keys: "),
        (
            ["-m", "regime=r,tx"],
            "unknown regime 'tx' (valid: kd, r, r_all, t, t_tr, t_video_kd, teacher, teacher_head, tr",
        ),
    ],
)
def test_composition_errors_exit_with_one_line(args, line, tmp_path, data_dir):
    """Hydra composes every job of a multirun before the first runs: a bad option in a sweep stops it all."""
    assert one_error_line(run_cli(["train.py", *args, "debug=fast"], tmp_path, data_dir)).startswith(
        f"error: {line}"
    )
    assert not (tmp_path / "logs" / "train" / "multiruns").exists() or not any(
        (tmp_path / "logs" / "train" / "multiruns").rglob("*.ckpt")
    )


# ----- item 6: folders and disks that cannot be written ----------------------------------------------------
@pytest.mark.parametrize("script", ["export.py", "bench.py"])
@pytest.mark.slow
def test_export_and_bench_check_the_run_folder(script, tmp_path, data_dir):
    args = [script, "ckpt=null", f"paths.log_dir={a_file(tmp_path)}/logs"]
    line = one_error_line(run_cli(args, tmp_path, data_dir))
    assert line.startswith(f"error: output folder {tmp_path}/file/logs/{script[:-3]}/runs/"), line
    assert "is not writable" in line and "paths.log_dir=" in line


def test_export_checks_out_dir_before_any_work(tmp_path, data_dir):
    from cream.tasks.export import export

    cfg = compose_cfg(["ckpt=null", f"out_dir={a_file(tmp_path)}/out"], tmp_path, data_dir, name="export")
    with pytest.raises(
        CreamError, match=rf"cannot write into {tmp_path}/file/out: Not a directory \(ENOTDIR\)"
    ):
        export(cfg)


def test_read_only_data_dir_is_one_line_before_rendering(make_cfg, tmp_path, monkeypatch):
    import cream.data.synthetic as synthetic
    from cream.tasks.train import train

    rendered = []
    monkeypatch.setattr(synthetic, "_render_split", lambda *a: rendered.append(a))
    cfg = make_cfg(["debug=fast"])
    with open_dict(cfg):
        cfg.paths.data_dir = str(a_file(tmp_path) / "data")
    with pytest.raises(CreamError) as err:
        train(cfg)
    assert str(err.value).startswith(
        f"cannot write the synthetic world cache {tmp_path}/file/data/synthetic/"
    )
    assert "Not a directory (ENOTDIR)" in str(err.value) and "paths.data_dir=" in str(err.value)
    assert not rendered  # it failed before the minutes of rendering


@pytest.mark.slow
def test_read_only_data_dir_exits_with_one_line(tmp_path):
    line = one_error_line(run_cli(["train.py", "debug=fast"], tmp_path, a_file(tmp_path) / "data"))
    assert line.startswith(f"error: cannot write the synthetic world cache {tmp_path}/file/data/"), line


def no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_full_disk_leaves_no_file_and_names_it(tmp_path, monkeypatch):
    import cream.io
    from cream.io import atomic_write_json

    monkeypatch.setattr(cream.io.os, "fsync", no_space)
    with pytest.raises(CreamError) as err:
        atomic_write_json(tmp_path / "metrics.json", {"a": 1})
    assert str(err.value).startswith(
        f"cannot write {tmp_path}/metrics.json: No space left on device (ENOSPC); free space on that disk"
    )
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_full_disk_in_export_is_one_line(tmp_path, data_dir, monkeypatch, capsys):
    import cream.io
    from cream.tasks.export import export

    args = ["ckpt=null", "hardware=xavier_nx", "resolutions=[[48,64]]", "calib_images=0", "bundle=false"]
    cfg = compose_cfg([*args, "parity_tol=null"], tmp_path, data_dir, name="export")
    monkeypatch.setattr(cream.io.os, "fsync", no_space)
    with pytest.raises(SystemExit) as stop:
        exit_on_error(export)(cfg)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: cannot write {tmp_path}/run/student_64x48.onnx: No space left on device")
    assert "\n" not in err


@pytest.mark.parametrize(
    ("code", "start"),
    [
        (errno.EROFS, "error: cannot write /results/x.json: Read-only file system (EROFS); that file system"),
        (errno.EACCES, "error: cannot access /results/x.json: Permission denied (EACCES); fix the folder"),
        (errno.ENOSPC, "error: cannot write /results/x.json: No space left on device (ENOSPC); free space"),
    ],
)
def test_write_errors_at_the_task_boundary_are_one_line(code, start, capsys):
    def task():
        raise OSError(code, os.strerror(code), "/results/x.json")

    with pytest.raises(SystemExit) as stop:
        exit_on_error(task)()
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(start) and "paths.log_dir=" in err and "\n" not in err


def test_other_errors_still_raise():
    def task():
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", "/x")  # a bug, not the disk

    with pytest.raises(FileNotFoundError):
        exit_on_error(task)()
