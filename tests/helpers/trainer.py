"""A quiet CPU Lightning Trainer for in-process tests, and train.py's task run in-process."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from omegaconf import open_dict

from helpers.config import compose_cfg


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


def fit(overrides: list[str], root: Path, data_dir: Path, out: str) -> dict:
    """train.py's task in-process (debug=fast + overrides) into root/out; its metrics.json."""
    from cream.tasks.train import train

    cfg = compose_cfg(["debug=fast", *overrides], root, data_dir)
    with open_dict(cfg):
        cfg.paths.output_dir = str(root / out)
    train(cfg)
    return json.loads((root / out / "metrics.json").read_text())


def student_solver(run: Path) -> dict[str, torch.Tensor]:
    """The solver layer's tensors in a run's best checkpoint."""
    state = torch.load(next((run / "checkpoints").glob("best-*.ckpt")), weights_only=True)["state_dict"]
    return {k.removeprefix("net.solver."): v for k, v in state.items() if k.startswith("net.solver.")}
