"""The settings of bench.py and eval.py, checked before anything is built, exported, read or timed: each
mistake is one line naming the key and a valid example (a CreamError)."""

from __future__ import annotations

import os
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from cream.config import to_dict
from cream.device import resolve_device
from cream.errors import CreamError
from cream.export.profiles import check_resolutions, load_profile
from cream.models.peers import PEERS
from cream.reporting.wandb_online import INIT_TIMEOUT_S, check_online
from cream.runtime.backends import BACKENDS
from cream.validate import require_int


# ----- bench.py ---------------------------------------------------------------------------------------------
def models_of(cfg: DictConfig) -> list[str | None]:
    """The networks to time: `models` (peer names and checkpoints, checked), or [None]: `ckpt` alone."""
    models = to_dict(cfg.get("models"))
    if models is None:
        return [None]
    if not (isinstance(models, list) and models and all(isinstance(m, str) for m in models)):
        raise CreamError(
            f"models must be a list of peer names or checkpoints, e.g. models=[student,fastdepth], "
            f"got {models!r}"
        )
    seen: dict[str, str] = {}
    for m in models:
        if m not in PEERS and m != "latest" and not m.endswith(".ckpt") and "/" not in m:
            PEERS.lookup(m, where="in models")  # the one-line error naming the valid peers
        same = m if m in PEERS or m == "latest" else os.path.realpath(m)  # ./a.ckpt is a.ckpt
        if same in seen:  # two equal networks give one peers table column twice (and each ratio 1.00x)
            twice = m if seen[same] == m else f"{seen[same]} and {m} (the same file)"
            raise CreamError(
                f"models lists {twice} twice: name each network once, e.g. models=[student,fastdepth]"
            )
        seen[same] = m
    return list(models)


def sizes_of(cfg: DictConfig) -> list[tuple[int, int]]:
    """The (H, W) sizes to time: `resolutions`, or the hardware profile's when it is null."""
    if cfg.get("resolutions") is None:
        return check_resolutions(load_profile(cfg.hardware).resolutions, "hardware.resolutions")
    return check_resolutions(to_dict(cfg.resolutions), "resolutions")


def check_settings(cfg: DictConfig) -> None:
    """bench's own keys (types and ranges), one line each; the dataset keys are check_values'."""
    backends = to_dict(cfg.get("backends"))
    valid = ", ".join(BACKENDS)
    if not isinstance(backends, list) or not backends:
        raise CreamError(f"backends must be a non-empty list of backends, got {backends!r} (valid: {valid})")
    for i, name in enumerate(backends):
        BACKENDS.lookup(name, where="in backends")
        if name in backends[:i]:
            raise CreamError(f"backends lists {name} twice: name each backend once")
    require_int(cfg.runs, "runs", 1, "50")
    require_int(cfg.warmup, "warmup", 0, "10")
    if not isinstance(cfg.threads, int) or isinstance(cfg.threads, bool) or cfg.threads < 0:
        raise CreamError(
            f"threads must be an integer >= 0 (0: each library's default, all cores), got {cfg.threads!r}"
        )
    require_int(cfg.calib_images, "calib_images", 0, "64")
    require_int(cfg.opset, "opset", 7, "17")
    require_int(cfg.roofline_size, "roofline_size", 16, "2048")
    require_int(cfg.roofline_repeats, "roofline_repeats", 1, "5")
    if cfg.get("accuracy_images") is not None:
        require_int(cfg.accuracy_images, "accuracy_images", 1, "8")
    for key in ("accuracy", "wandb"):
        if not isinstance(cfg.get(key), bool):
            raise CreamError(f"{key} must be true or false, got {cfg.get(key)!r}")
    sizes_of(cfg)


# ----- eval.py: checked before the checkpoint is read ------------------------------------------------------
def image_positions(value: Any, key: str) -> list[int]:
    """figure.indices / diagnostics.indices: split positions, integers >= 0 ([] or null: none)."""
    items = to_dict(value)
    if items is None:
        return []
    positions = isinstance(items, list) and all(isinstance(i, int) and not isinstance(i, bool) for i in items)
    if not positions or any(i < 0 for i in items):
        raise CreamError(
            f"{key} must be a list of image positions (integers >= 0), got {items!r} (e.g. {key}=[0,1])"
        )
    return items


def check_eval_settings(cfg: DictConfig) -> torch.device:
    """The device, figure and diagnostics keys; the device this run uses."""
    image_positions(cfg.figure.indices, "figure.indices")
    image_positions(cfg.diagnostics.indices, "diagnostics.indices")
    images = cfg.diagnostics.images
    if images is not None and (not isinstance(images, int) or isinstance(images, bool) or images < 1):
        raise CreamError(f"diagnostics.images must be an integer >= 1 or null (all images), got {images!r}")
    if cfg.wandb.enabled:  # W&B online without a key: one line now, not after scoring
        check_online(cfg.wandb.offline, cfg.wandb.get("init_timeout", INIT_TIMEOUT_S), "wandb")
    return resolve_device(cfg.device)


def check_positions(cfg: DictConfig, images: int) -> None:
    """The figure rows exist in the split: before scoring, not after."""
    keys = ["figure.indices"] + (["diagnostics.indices"] if cfg.diagnostics.teacher else [])
    for key in keys:
        outside = [i for i in image_positions(OmegaConf.select(cfg, key), key) if i >= images]
        if outside:
            raise CreamError(
                f"{key}: position {outside[0]} is outside the {cfg.split} split's {images} images "
                f"(0..{images - 1}); set {key}=[...] within it, or {key}=[] for none"
            )
