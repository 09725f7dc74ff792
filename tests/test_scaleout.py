"""Scale-out configs without a cluster: SLURM job parameters, DDP groups, teacher waiting, rank failures."""

from __future__ import annotations

import threading
import time

import lightning as L
import pytest
import torch
from hydra import compose
from omegaconf import OmegaConf

from cream.data import build_datamodule
from cream.errors import CreamError, one_line
from cream.regimes.factory import build_module
from cream.settings.training import train_settings
from cream.transfer.teacher_supply import wait_for_file
from helpers.config import hydra_app
from helpers.trainer import quiet_trainer


def compose_with_hydra(overrides: list[str]):
    hydra_app()
    return compose("train", overrides=overrides, return_hydra_config=True)


@pytest.mark.parametrize("launcher", ["basic", "slurm"])
@pytest.mark.parametrize("trainer", ["cpu", "gpu", "ddp", "ddp_sim"])
def test_every_launcher_and_trainer_composes(launcher, trainer):
    cfg = compose_with_hydra([f"hydra/launcher={launcher}", f"trainer={trainer}"])
    OmegaConf.resolve(cfg.hydra.launcher)
    assert cfg.trainer.accelerator in ("cpu", "gpu")


def test_slurm_job_parameters_follow_the_trainer():
    cfg = compose_with_hydra(
        [
            "hydra/launcher=slurm",
            "trainer=ddp",
            "trainer.devices=4",
            "trainer.num_nodes=2",
            "hydra.launcher.partition=gpu",
            "hydra.launcher.timeout_min=60",
            "regime=tr",
        ]
    )
    job = OmegaConf.to_container(cfg.hydra.launcher, resolve=True)
    assert job["_target_"] == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert (job["nodes"], job["tasks_per_node"], job["gpus_per_node"]) == (2, 4, 4)  # one task per GPU
    assert job["partition"] == "gpu" and job["timeout_min"] == 60 and job["mem_gb"] == 64
    assert job["name"] == "cream-tr-synthetic"
    assert cfg.trainer.strategy.startswith("ddp") and cfg.trainer.sync_batchnorm is True


def test_slurm_ablation_experiment_makes_students_wait_for_the_teacher():
    cfg = compose_with_hydra(["experiment=ablation_slurm"])
    assert cfg.hydra.launcher.tasks_per_node == cfg.trainer.devices
    assert cfg.teacher.wait_min > 0 and cfg.experiment_name == "ablation"


def test_waiting_for_a_teacher_file(tmp_path):
    path = tmp_path / "teacher.pt"
    threading.Timer(0.3, path.write_bytes, args=(b"x",)).start()
    start = time.time()
    wait_for_file(path, minutes=1, poll_s=0.05)
    assert path.exists() and time.time() - start < 5
    missing = tmp_path / "never.pt"
    start = time.time()
    wait_for_file(missing, minutes=0.01, poll_s=0.05)  # gives up after 0.6 s
    assert not missing.exists() and 0.5 < time.time() - start < 5


class FailOnRankOne(L.Callback):
    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_rank == 1:
            raise CreamError("rank one failed on purpose")


@pytest.mark.slow
def test_one_failing_rank_stops_the_whole_run_with_its_error(make_cfg):
    cfg = make_cfg(["debug=fast"])
    dm = build_datamodule(cfg.dataset)
    module = build_module(train_settings(cfg), metric_kwargs=dm.metric_kwargs, teacher=None)
    trainer = quiet_trainer(devices=2, strategy="ddp_spawn", max_epochs=1, callbacks=[FailOnRankOne()])
    start = time.time()
    with pytest.raises(torch.multiprocessing.ProcessRaisedException) as err:
        trainer.fit(module, datamodule=dm)
    assert time.time() - start < 120  # no hang
    assert one_line(err.value) == "rank 1: rank one failed on purpose"
