"""The settings of eval.py, checked before anything is built, exported, read or timed: each
mistake is one line naming the key and a valid example (a CreamError)."""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from cream.config import to_dict
from cream.device import resolve_device
from cream.errors import CreamError
from cream.reporting.wandb_online import INIT_TIMEOUT_S, check_online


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
