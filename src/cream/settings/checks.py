"""Values that are valid YAML but not valid settings, checked before anything is built.

Each check names the key, the value given and the fix in one line (a CreamError). The checks look only at the
keys a command's config has: `seed`, `steps_per_epoch`, `dataset.*`, `optim.*`, `loss.*`, `teacher.*`,
`regime.*` (cream.settings.composed.validate), `trainer.*`, eval's `batch_size`; the dataset's own numbers
are cream.settings.ranges'. Every number is checked by require_number or require_int (cream.typed,
re-exported here for the commands): finite, in its range, never a bool or a string.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import logging
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from cream.errors import CreamError, cannot_write
from cream.settings.ranges import check_dataset_values
from cream.typed import is_int, require_int, require_number

log = logging.getLogger(__name__)


def check_import_path(target: Any, key: str) -> None:
    """A module teacher's class path, refused before anything is imported: Python's standard library holds no
    depth network (`this.X`, `os.system`), and a package that is not installed is named as such."""
    root = str(target).split(".")[0]
    if root in sys.stdlib_module_names or root in sys.builtin_module_names:
        raise CreamError(
            f"{key}={target} names Python's standard library ({root}), which holds no depth network: name "
            "your network's class, e.g. mynets.depth.MyDepthNet"
        )
    if root.isidentifier() and root not in sys.modules and importlib.util.find_spec(root) is None:
        raise CreamError(f"{key}={target}: no installed package '{root}' (pip install it, or fix {key})")


# ----- run settings ----------------------------------------------------------------------------------------
def check_optim(optim: DictConfig, key: str = "optim") -> None:
    """Optimiser values of `optim` or of a regime stage (key `regime.stage1`); None keeps the recipe's."""
    if optim.get("lr") is not None:
        require_number(optim.lr, f"{key}.lr", gt=0, example="1e-4")
    if optim.get("weight_decay") is not None:
        require_number(optim.weight_decay, f"{key}.weight_decay", ge=0, hint="0 for none")
    if optim.get("lr_step_epochs") is not None:
        require_int(optim.lr_step_epochs, f"{key}.lr_step_epochs", 1, "2")
    if optim.get("lr_gamma") is not None:
        require_number(optim.lr_gamma, f"{key}.lr_gamma", gt=0, le=1, hint="1 keeps the learning rate")


def check_regime_values(regime: DictConfig) -> None:
    """The loss weights of a (typed) regime node and its stages' optimisers."""
    require_number(regime.tensor_loss_weight, "regime.tensor_loss_weight", gt=0, example="1.0")
    require_number(regime.distil_weight, "regime.distil_weight", ge=0, example="1.0")
    for i, node in enumerate((regime.get("stage1"), regime.get("stage2")), 1):
        if node is not None:
            check_optim(node, f"regime.stage{i}")


# loss.* numbers (cream.losses): SILog's variance weight and output scale, berHu's threshold
LOSS_NUMBERS: dict[str, dict[str, Any]] = {
    "lambd": {"ge": 0, "le": 1},  # above 1 the variance term can go negative
    "scale": {"gt": 0},
    "threshold_ratio": {"gt": 0, "le": 1},
    "eps": {"gt": 0},
}


def check_loss(loss: DictConfig) -> None:
    for name, bounds in LOSS_NUMBERS.items():
        if name in loss:
            require_number(loss[name], f"loss.{name}", **bounds)


def check_pool(cfg: DictConfig) -> None:
    """teacher.pool: the pool teacher's epochs and seed, and its dataset keys merged into the (typed) dataset
    as pool_config will, so a misspelt key stops the student now, not after it started."""
    pool = cfg.teacher.get("pool")
    if not pool:
        return
    require_int(pool.get("epochs"), "teacher.pool.epochs", 1, "4")
    require_int(pool.get("seed"), "teacher.pool.seed", 0, "0")
    if pool.get("steps_per_epoch") is not None:
        require_int(pool.steps_per_epoch, "teacher.pool.steps_per_epoch", 1, "50")
    overrides = dict(pool.get("dataset") or {})
    if not isinstance(cfg.get("dataset"), DictConfig):
        return
    if cfg.dataset.get("name") != "synthetic":  # pool_config says what to set, if it has to train the teacher
        overrides.pop("train_split", None)
    if not overrides:
        return
    try:
        merged = OmegaConf.merge(cfg.dataset, overrides)
    except OmegaConfBaseException as err:
        key = str(getattr(err, "full_key", "") or getattr(err, "key", "")).removeprefix("dataset.")
        schema = getattr(err, "object_type", None)
        valid = [f.name for f in dataclasses.fields(schema)] if dataclasses.is_dataclass(schema) else []
        if valid and key.split(".")[-1] not in valid:
            parent = ".".join(["teacher.pool.dataset", *key.split(".")[:-1]])
            raise CreamError(
                f"unknown key 'teacher.pool.dataset.{key}' (valid {parent} keys: {', '.join(valid)})"
            ) from None
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise CreamError(f"teacher.pool.dataset.{key}: {first}") from None
    check_dataset_values(merged, "teacher.pool.dataset")


def check_teacher_values(cfg: DictConfig) -> None:
    teacher = cfg.teacher
    if teacher.get("wait_min") is not None:
        require_number(teacher.wait_min, "teacher.wait_min", ge=0, hint="0: do not wait")
    if teacher.get("head_epochs") is not None:
        require_int(teacher.head_epochs, "teacher.head_epochs", 1, "3")
    if teacher.get("arch") == "module" and not OmegaConf.is_missing(teacher, "target"):
        check_import_path(teacher.target, "teacher.target")
    check_pool(cfg)


def check_values(cfg: DictConfig) -> None:
    """Every value check whose key this config has (not the machine-dependent trainer: check_trainer)."""
    if "seed" in cfg and (not is_int(cfg.seed) or not 0 <= cfg.seed < 2**32):
        raise CreamError(f"seed must be an integer in [0, 2**32), got {cfg.seed!r} (e.g. seed=42)")
    if cfg.get("steps_per_epoch") is not None:
        require_int(cfg.steps_per_epoch, "steps_per_epoch", 1, "50")
    if cfg.get("dataset") is not None:
        check_dataset_values(cfg.dataset)
    if cfg.get("optim") is not None:
        check_optim(cfg.optim)
    if isinstance(cfg.get("loss"), DictConfig):
        check_loss(cfg.loss)
    if isinstance(cfg.get("teacher"), DictConfig):
        check_teacher_values(cfg)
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
    if is_int(devices) and devices >= 1:
        return devices
    if isinstance(devices, list | tuple) and devices and all(is_int(d) and d >= 0 for d in devices):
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
