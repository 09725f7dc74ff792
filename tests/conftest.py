"""Shared fixtures: Hydra composition against conf/, one synthetic-world cache per test session."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, open_dict

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

torch.set_num_threads(min(2, os.cpu_count() or 1))


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("data")


def compose_cfg(
    overrides: list[str], root: Path, data_dir: Path, name: str = "train", hydra: bool = False
) -> DictConfig:
    """The config `python train.py <overrides>` would run, with every path inside `root` (hydra=True: with
    the `hydra` node, as Hydra composes it before building its callbacks, logging and launcher)."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=name, overrides=overrides, return_hydra_config=hydra)
    with open_dict(cfg):
        cfg.paths.root_dir = str(root)
        cfg.paths.data_dir = str(data_dir)
        cfg.paths.output_dir = str(root / "run")
    return cfg


@pytest.fixture
def make_cfg(tmp_path, data_dir):
    def make(overrides: list[str], root: Path | None = None) -> DictConfig:
        return compose_cfg(overrides, root or tmp_path, data_dir)

    return make


def quiet_trainer(**kwargs):
    """A CPU Lightning Trainer without logger, checkpoints, progress bar or summary (in-process tests)."""
    import lightning as L

    quiet = {
        "accelerator": "cpu",
        "logger": False,
        "enable_checkpointing": False,
        "enable_progress_bar": False,
        "enable_model_summary": False,
    }
    return L.Trainer(**{**quiet, **kwargs})


def run_cli(args: list[str], root: Path, data_dir: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    """Run a root script as a user would, with logs and data inside the test's folders."""
    env = {**os.environ, "CREAM_ROOT": str(root), "WANDB_SILENT": "true"}
    cmd = [sys.executable, str(ROOT / args[0]), *args[1:], f"paths.data_dir={data_dir}"]
    return subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout)


def reference_metrics(pred: np.ndarray, gt: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    """The 8 metrics of one image from their definitions (monodepth2 style; numpy), over already-valid 1D
    arrays: an independent reference for cream.metrics."""
    pred = np.clip(pred, min_depth, max_depth)
    thresh = np.maximum(gt / pred, pred / gt)
    return np.array(
        [
            np.mean(np.abs(gt - pred) / gt),
            np.mean((gt - pred) ** 2 / gt),
            np.sqrt(np.mean((gt - pred) ** 2)),
            np.sqrt(np.mean((np.log(gt) - np.log(pred)) ** 2)),
            np.mean(np.abs(np.log10(gt) - np.log10(pred))),
            np.mean(thresh < 1.25),
            np.mean(thresh < 1.25**2),
            np.mean(thresh < 1.25**3),
        ]
    )
