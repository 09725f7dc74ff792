"""Simulated DDP (2 CPU processes): the same metrics as one process, and training end to end."""

from __future__ import annotations

import json

import pytest

from cream.data import build_datamodule
from cream.metrics import METRIC_KEYS
from cream.regimes.factory import build_module
from cream.settings.training import train_settings
from helpers.cli import run_cli
from helpers.trainer import quiet_trainer

pytestmark = pytest.mark.slow  # two processes (ddp_spawn) or train.py in a child process


def test_two_processes_score_like_one(make_cfg):
    cfg = make_cfg(["debug=fast"])
    dm = build_datamodule(cfg.dataset)
    module = build_module(train_settings(cfg), metric_kwargs=dm.metric_kwargs, teacher=None)
    one = quiet_trainer(devices=1).test(module, datamodule=dm, verbose=False)[0]
    two = quiet_trainer(devices=2, strategy="ddp_spawn").test(module, datamodule=dm, verbose=False)[0]
    for key in METRIC_KEYS:
        assert two[f"test/{key}"] == pytest.approx(one[f"test/{key}"], rel=1e-5, abs=1e-7), key


def test_ddp_sim_trains_end_to_end(tmp_path, data_dir):
    proc = run_cli(["train.py", "debug=fast", "trainer=ddp_sim"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = next((tmp_path / "logs/train/runs").iterdir())
    result = json.loads((run / "metrics.json").read_text())
    assert set(result["test"]) == set(METRIC_KEYS)
    assert (run / "checkpoints/last.ckpt").is_file()
