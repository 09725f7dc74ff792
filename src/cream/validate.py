"""Values that are valid YAML but not valid settings, checked before anything is built.

Each check names the key, the value given and the fix in one line (a CreamError). The checks look only at the
keys a command's config has: `seed`, `dataset.*`, `optim.*`, `trainer.*`, eval's `batch_size`.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from cream.data.datamodule import SPLITS
from cream.errors import CreamError, cannot_write

log = logging.getLogger(__name__)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def require_int(value: Any, key: str, minimum: int, example: str | None = None) -> int:
    if not _is_int(value) or value < minimum:
        fix = f" (e.g. {key}={example})" if example is not None else ""
        raise CreamError(f"{key} must be an integer >= {minimum}, got {value!r}{fix}")
    return value


# ----- dataset -------------------------------------------------------------------------------------------
def check_limit(limit: Any, key: str = "dataset.limit") -> None:
    """`limit` caps frames per split: keys train/val/test, values >= 1 or null (no cap)."""
    if limit is None:
        return
    if not isinstance(limit, Mapping):
        raise CreamError(f"{key} must map split names to frame counts, e.g. '{key}={{train: 24}}'")
    for split, value in limit.items():
        if split not in SPLITS:
            raise CreamError(f"unknown split '{split}' in {key} (valid: {', '.join(SPLITS)})")
        if value is None:
            continue
        if not _is_int(value) or value < 1:
            raise CreamError(f"{key}.{split} must be >= 1, got {value!r} (omit it for no limit)")


def check_dataset_values(dataset: DictConfig, where: str = "dataset") -> None:
    """Loader sizes, resolution, depth caps and limit of a (typed) dataset node."""
    for name in ("height", "width"):
        value = dataset.get(name)
        if not _is_int(value) or value <= 0 or value % 8:
            key = f"{where}.{name}"
            raise CreamError(f"{key} must be > 0 and divisible by 8, got {value!r} (e.g. {key}=96)")
    for name in ("batch_size", "eval_batch_size"):
        if name in dataset:
            require_int(dataset[name], f"{where}.{name}", 1, "4")
    if "num_workers" in dataset:
        require_int(dataset.num_workers, f"{where}.num_workers", 0, "0")
    lo, hi = dataset.get("min_depth"), dataset.get("max_depth")
    if lo is not None and (not _is_number(lo) or lo <= 0):
        raise CreamError(f"{where}.min_depth must be > 0 metres, got {lo!r} (e.g. {where}.min_depth=0.001)")
    if hi is not None and lo is not None and (not _is_number(hi) or hi <= lo):
        raise CreamError(f"{where}.max_depth must be greater than {where}.min_depth ({lo}), got {hi!r}")
    check_limit(dataset.get("limit"), f"{where}.limit")
    fraction = dataset.get("labelled_fraction")
    if fraction is not None and (not _is_number(fraction) or not 0 < fraction <= 1):
        raise CreamError(
            f"{where}.labelled_fraction must be in (0, 1], got {fraction!r} "
            f"(e.g. {where}.labelled_fraction=0.1)"
        )
    if "unlabelled_step" in dataset:
        require_int(dataset.unlabelled_step, f"{where}.unlabelled_step", 1, "1")
    split, scenes = dataset.get("train_split"), dataset.get("scenes")
    if split is not None and scenes is not None and split not in scenes:
        raise CreamError(
            f"{where}.train_split={split} is not a split of {where}.scenes ({', '.join(scenes)}): add "
            f"{where}.scenes.{split}=<n> or set {where}.train_split=train"
        )


# ----- run settings ----------------------------------------------------------------------------------------
def check_optim(optim: DictConfig, key: str = "optim") -> None:
    """Optimiser values of `optim` or of a regime stage (key `regime.stage1`); None keeps the recipe's."""
    lr = optim.get("lr")
    if lr is not None and (not _is_number(lr) or lr <= 0):
        raise CreamError(f"{key}.lr must be a number > 0, got {lr!r} (e.g. {key}.lr=1e-4)")
    wd = optim.get("weight_decay")
    if wd is not None and (not _is_number(wd) or wd < 0):
        raise CreamError(f"{key}.weight_decay must be a number >= 0, got {wd!r} (0 for none)")
    if optim.get("lr_step_epochs") is not None:
        require_int(optim.lr_step_epochs, f"{key}.lr_step_epochs", 1, "2")
    gamma = optim.get("lr_gamma")
    if gamma is not None and (not _is_number(gamma) or not 0 < gamma <= 1):
        raise CreamError(f"{key}.lr_gamma must be in (0, 1], got {gamma!r} (1 keeps the learning rate)")


def check_values(cfg: DictConfig) -> None:
    """Every value check whose key this config has (not the machine-dependent trainer: check_trainer)."""
    if "seed" in cfg and (not _is_int(cfg.seed) or not 0 <= cfg.seed < 2**32):
        raise CreamError(f"seed must be an integer in [0, 2**32), got {cfg.seed!r} (e.g. seed=42)")
    if cfg.get("steps_per_epoch") is not None:
        require_int(cfg.steps_per_epoch, "steps_per_epoch", 1, "50")
    if cfg.get("dataset") is not None:
        check_dataset_values(cfg.dataset)
    if cfg.get("optim") is not None:
        check_optim(cfg.optim)
    if cfg.get("batch_size") is not None:  # eval.py's per-pass override of dataset.eval_batch_size
        require_int(cfg.batch_size, "batch_size", 1, "12")
    check_owned_trainer_keys(cfg)


# trainer.* keys that train.py sets itself, and what to set instead (Lightning habits get an answer)
OWNED_TRAINER_KEYS = {
    "max_epochs": "set regime.epochs={value} (t and t_tr: regime.tensor_epochs + regime.epochs; the trainer "
    "runs the regime's stages)",
    "min_epochs": "the regime's stages fix the epochs: set regime.epochs",
    "logger": "choose logger=wandb|csv|tensorboard|none",
    "callbacks": "choose callbacks=default|minimal, or set callbacks.<name>.<key>",
    "plugins": "cream writes checkpoints atomically with its own plugin",
    "default_root_dir": "the run folder is hydra.run.dir",
}


def owned_trainer_key(key: str, value: Any) -> str:
    """The one line for a trainer.* key cream sets itself (composed, or refused by Hydra's composition)."""
    fix = OWNED_TRAINER_KEYS[key].format(value=value)
    return f"trainer.{key} is set by cream, not by the trainer group: {fix}"


def check_owned_trainer_keys(cfg: DictConfig) -> None:
    trainer = cfg.get("trainer")
    if not isinstance(trainer, DictConfig):
        return
    for key in OWNED_TRAINER_KEYS:
        if key in trainer:
            raise CreamError(owned_trainer_key(key, trainer.get(key)))


# ----- trainer ---------------------------------------------------------------------------------------------
GPU_ACCELERATORS = ("gpu", "cuda")


def _trainer_choice() -> str | None:
    """The `trainer=` option this run composed (None outside a Hydra run)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    return HydraConfig.get().runtime.choices.get("trainer")


def _device_count(devices: Any, key: str, available: int) -> int:
    """How many devices `trainer.devices` asks for; -1 and auto mean all of them."""
    if devices in ("auto", -1, "-1"):
        return max(available, 1)
    if isinstance(devices, str):
        parts = [p.strip() for p in devices.split(",") if p.strip()]
        if len(parts) == 1 and "," not in devices and parts[0].isdigit():
            devices = int(parts[0])
        elif parts and all(p.isdigit() for p in parts):
            devices = [int(p) for p in parts]
    if _is_int(devices) and devices >= 1:
        return devices
    if isinstance(devices, list | tuple) and devices and all(_is_int(d) and d >= 0 for d in devices):
        return max(devices) + 1  # indices: the highest one must exist
    raise CreamError(f"{key} must be an integer >= 1, a list of device indices or auto, got {devices!r}")


def check_trainer(cfg: DictConfig) -> None:
    """The accelerator and device count this machine has: one line instead of Lightning's traceback."""
    import torch

    trainer = cfg.get("trainer")
    if trainer is None:
        return
    choice = _trainer_choice()
    name = f"trainer={choice}" if choice else f"trainer.accelerator={trainer.get('accelerator')}"
    accelerator = str(trainer.get("accelerator", "auto")).lower()
    cuda = torch.cuda.is_available()
    if accelerator in GPU_ACCELERATORS and not cuda:
        fix = "trainer=ddp_sim (2 CPU processes)" if choice == "ddp" else "trainer=cpu"
        raise CreamError(
            f"{name} needs a CUDA GPU, but this machine has none (torch.cuda.is_available() is False); "
            f"use {fix}"
        )
    if accelerator == "mps" and not torch.backends.mps.is_available():
        raise CreamError(f"{name} needs Apple's MPS backend, which this machine lacks; use trainer=cpu")
    if trainer.get("num_nodes") is not None:
        require_int(trainer.num_nodes, "trainer.num_nodes", 1, "1")
    devices = trainer.get("devices", "auto")
    if OmegaConf.is_list(devices):
        devices = list(devices)
    on_gpu = accelerator in GPU_ACCELERATORS or (accelerator == "auto" and cuda)
    if on_gpu:
        have = torch.cuda.device_count()
        want = _device_count(devices, "trainer.devices", have)
        if want > have:
            raise CreamError(
                f"trainer.devices={devices} asks for {want} GPUs, but this machine has {have}; "
                f"set trainer.devices={have} (or trainer.devices=auto)"
            )
    elif accelerator in ("cpu", "auto"):
        if isinstance(devices, list | tuple) or devices in (-1, "-1"):
            raise CreamError(
                f"trainer.devices={devices}: on the CPU, devices is a number of processes (an integer >= 1)"
            )
        want = _device_count(devices, "trainer.devices", 1)
        cores = os.cpu_count() or 1
        if want > cores:
            log.warning("trainer.devices=%d starts %d CPU processes on %d cores", want, want, cores)


# ----- output folders --------------------------------------------------------------------------------------
def check_writable(folder: str | Path, key: str) -> Path:
    """Make `folder` and write a scratch file there, before any work; one line naming `key` otherwise."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise cannot_write(f"into {folder}", err, f"set {key}=<a writable folder>") from err
    return folder
