"""`python train.py` end to end: every regime, the teacher hand-over, the ablation multirun, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf, open_dict

from cream.metrics import METRIC_KEYS
from cream.tasks.train import train
from helpers.cli import run_cli
from helpers.config import compose_cfg


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("e2e")


def run_regime(root: Path, data_dir: Path, regime: str, *extra: str) -> dict:
    cfg = compose_cfg(["debug=fast", f"regime={regime}", *extra], root, data_dir)
    with open_dict(cfg):
        cfg.paths.output_dir = str(root / f"run_{regime}")
    return train(cfg)


@pytest.fixture(scope="module")
def teacher_run(root, data_dir) -> dict:
    return run_regime(root, data_dir, "teacher")


@pytest.mark.slow
def test_teacher_run_publishes_its_weights(teacher_run, root):
    path = root / "logs/teachers/synthetic/default/small-seed42.pt"
    assert teacher_run["published_teacher"] == str(path)
    obj = torch.load(path, weights_only=True)
    assert obj["format"] == "cream-teacher-v1" and obj["arch"]["arch"] == "teacher"
    assert obj["state_dict"]["solver.weight"].shape == (1, 64, 3, 3)


@pytest.mark.parametrize("regime", ["r", "t", "tr", "t_tr"])
@pytest.mark.slow
def test_every_regime_trains_and_tests(regime, teacher_run, root, data_dir):
    extra = ["regime.tensor_epochs=1"] if regime in ("t", "t_tr") else []
    result = run_regime(root, data_dir, regime, *extra)
    out = root / f"run_{regime}"
    written = json.loads((out / "metrics.json").read_text())
    assert set(written["test"]) == set(METRIC_KEYS)
    assert written["test"] == pytest.approx(result["test"])
    assert written["protocol"]["averaging"] == "image" and written["protocol"]["max_depth"] == 10.0
    assert written["constant_baseline"]["depth_m"] > 0
    assert written["checkpoint_selection"] == {"split": "val", "monitor": "val/delta1", "mode": "max"}
    assert written["seed"] == 42 and written["experiment"] == "default"
    if regime != "r":
        assert written["teacher"]["path"].endswith("teachers/synthetic/default/small-seed42.pt")
        assert len(written["teacher"]["sha256"]) == 64
        assert json.loads((out / "run.json").read_text())["teacher"] == written["teacher"]
    ckpts = sorted(p.name for p in (out / "checkpoints").glob("*.ckpt"))
    assert "last.ckpt" in ckpts and any(n.startswith("best-") for n in ckpts)
    ckpt = torch.load(out / "checkpoints/last.ckpt", weights_only=True)  # loads without unpickling code
    assert all(k.startswith("net.") for k in ckpt["state_dict"])  # the teacher is never stored
    assert ckpt["cream"]["regime"] == regime
    assert (out / "metrics.md").read_text().startswith("| run |")


@pytest.mark.slow
def test_student_without_teacher_stops_at_once_with_the_fix(tmp_path, data_dir):
    proc = run_cli(["train.py", "debug=fast", "regime=tr"], tmp_path, data_dir)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert (
        f"teacher checkpoint not found: {tmp_path}/logs/teachers/synthetic/default/small-seed42.pt"
        in lines[0]
    )
    assert "python train.py regime=teacher dataset=synthetic teacher=small" in lines[0]


@pytest.mark.slow
def test_teacher_of_another_dataset_or_size_is_one_line(tmp_path, data_dir):
    from cream.models import Teacher
    from cream.runtime.teachers import save_teacher

    arch = {"arch": "teacher", "layers": [1, 1, 1, 1], "width": 8}
    for info, needle in (
        (
            {"dataset": "nyu", "height": 48, "width": 64},
            "was trained with dataset=nyu, but this student uses dataset=synthetic",
        ),
        (
            {"dataset": "synthetic", "height": 96, "width": 64},
            "was trained with height=96, but this student uses height=48",
        ),
    ):
        path = save_teacher(tmp_path / "other.pt", Teacher(layers=(1, 1, 1, 1), width=8), arch, info)
        proc = run_cli(
            ["train.py", "debug=fast", "regime=tr", f"teacher.checkpoint={path}"], tmp_path, data_dir
        )
        assert proc.returncode == 2
        (line,) = proc.stderr.strip().splitlines()
        assert needle in line and "teacher.checkpoint=" in line


@pytest.mark.slow
def test_corrupt_teacher_file_is_one_line(tmp_path, data_dir):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    proc = run_cli(["train.py", "debug=fast", "regime=t_tr", f"teacher.checkpoint={bad}"], tmp_path, data_dir)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith(f"error: teacher checkpoint {bad} is corrupt"), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("arg", ["regime=trr", "regime.epohcs=2", "loss=l3"])
@pytest.mark.slow
def test_typos_exit_non_zero_with_one_line(arg, tmp_path, data_dir):
    proc = run_cli(["train.py", arg], tmp_path, data_dir)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "valid" in proc.stderr, proc.stderr


@pytest.mark.slow
def test_ablation_multirun_over_seeds_with_wandb_lineage_and_report(tmp_path, data_dir):
    args = ["train.py", "-m", "debug=fast", "logger=wandb", "experiment=ablation", "seed=0,1"]
    proc = run_cli(args, tmp_path, data_dir, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sweep = next((tmp_path / "logs/train/multiruns").iterdir())
    jobs = sorted(
        (p for p in sweep.iterdir() if p.is_dir() and p.name[0].isdigit()),
        key=lambda p: int(p.name.split("_")[0]),
    )
    names = [p.name.split("_", 1)[1] for p in jobs]
    assert names[:2] == ["teacher_seed0", "teacher_seed1"]  # every teacher before its students
    assert sorted(names[2:]) == sorted(f"{r}_seed{s}" for r in ("r", "t", "tr", "t_tr") for s in (0, 1))
    teachers = tmp_path / "logs/teachers/synthetic/ablation" / sweep.name
    for job in jobs:
        result = json.loads((job / "metrics.json").read_text())
        regime, seed = result["regime"], result["seed"]
        assert job.name.endswith(f"_{regime}_seed{seed}") and result["experiment"] == "ablation"
        assert list((job / "wandb").glob("offline-run-*")), f"no offline W&B run in {job}"
        config = (job / ".hydra/config.yaml").read_text()
        assert "group: ${experiment_name}" in config and "job_type: ${regime.name}" in config
        teacher_artifact = f"teacher-synthetic-ablation-{sweep.name}-small-seed{seed}"
        if regime == "teacher":
            assert result["published_teacher"] == str(teachers / f"small-seed{seed}.pt")
            assert result["artifacts"] == [teacher_artifact]
        else:
            if regime != "r":  # its own seed's teacher of this sweep, declared as the W&B input of the run
                assert result["teacher"]["path"] == str(teachers / f"small-seed{seed}.pt")
                assert result["artifacts"][0] == teacher_artifact
            assert result["artifacts"][-1].startswith(f"student-{regime}-synthetic-ablation-")
            (wandb_file,) = (job / "wandb").glob("offline-run-*/run-*.wandb")
            blob = wandb_file.read_bytes()
            assert result["artifacts"][-1].encode() in blob and b"best-epoch" in blob
            assert (teacher_artifact.encode() in blob) == (regime != "r")  # its config's teacher_artifact
    proc = run_cli(["report.py", f"runs={sweep}"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (out,) = (tmp_path / "logs/report/runs").iterdir()
    report = json.loads((out / "report.json").read_text())
    assert [g["regime"] for g in report["seeds"]] == ["teacher", "r", "t", "t_tr", "tr"]
    assert all(g["seeds"] == [0, 1] for g in report["seeds"])
    assert "| R | 2 |" in (out / "report.md").read_text()


class Arbitrary:
    """Stands for any object whose unpickling would run code."""


def test_checkpoint_that_needs_unpickling_is_refused(tmp_path):
    from cream.errors import CreamError
    from cream.io import safe_load

    path = tmp_path / "evil.pt"
    torch.save({"state_dict": {}, "x": Arbitrary()}, path)
    with pytest.raises(
        CreamError, match=r"needs arbitrary unpickling \(Unsupported global: GLOBAL test_train_e2e"
    ):
        safe_load(path)
    truncated = tmp_path / "cut.pt"
    truncated.write_bytes(path.read_bytes()[:-40])
    with pytest.raises(CreamError, match="corrupt"):
        safe_load(truncated)


@pytest.mark.slow
def test_default_callbacks_write_panels_and_log_to_wandb_offline(tmp_path, data_dir):
    import cv2

    proc = run_cli(
        ["train.py", "debug=fast", "logger=wandb", "callbacks=default", "trainer.enable_progress_bar=true"],
        tmp_path,
        data_dir,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "LeafSpec" not in proc.stderr  # torch's deprecation of Lightning's internals is not the user's
    run = next((tmp_path / "logs/train/runs").iterdir())
    panel = cv2.imread(str(run / "panels/epoch000.png"))
    assert panel.shape == (4 * 48, 3 * 64, 3)  # 4 images x (RGB | ground truth | prediction) at 64x48
    wandb_run = next((run / "wandb").glob("offline-run-*"))
    assert list(wandb_run.glob("run-*.wandb"))
    assert list((wandb_run / "files/media/images").glob("val/depth_panels_*.png"))


def test_legacy_torch_save_format_loads(tmp_path):
    from cream.io import safe_load

    path = tmp_path / "legacy.pt"
    torch.save({"state_dict": {"w": torch.ones(2)}}, path, _use_new_zipfile_serialization=False)
    assert torch.equal(safe_load(path)["state_dict"]["w"], torch.ones(2))


def test_a_failing_run_still_finishes_the_w_and_b_run_it_opened(monkeypatch, tmp_path):
    import cream.tasks.train as task

    finished = []

    def fail(cfg, opened):
        opened.append("a W&B logger")
        raise RuntimeError("killed mid-fit")

    monkeypatch.setattr(task, "_train", fail)
    monkeypatch.setattr(task, "finish_wandb", lambda loggers: finished.append(list(loggers)))
    with pytest.raises(RuntimeError, match="killed mid-fit"):
        task.train(OmegaConf.create({"paths": {"output_dir": str(tmp_path)}}))
    assert finished == [["a W&B logger"]]
