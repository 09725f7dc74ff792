"""eval.py's own keys (the device, figure and diagnostics rows), checked before the checkpoint is read: each
mistake is one line naming the key and a valid example (a CreamError)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from cream.device import resolve_device
from cream.errors import CreamError
from cream.settings.nodes import FrozenNode, frozen, to_dict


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
    return resolve_device(cfg.device)


@dataclass(frozen=True, kw_only=True)
class EvalSettings:
    """What one evaluation is: the checkpoint, the split and how it is scored, what is written."""

    ckpt: str
    log_dir: str
    output_dir: str
    split: str
    batch_size: int | None
    device: torch.device
    precision: str
    backend: str
    channels_last: bool
    median_scaling: bool
    flip_tta: bool
    metrics_averaging: str | None  # null: the checkpoint's own
    save_predictions: bool
    figure_indices: tuple[int, ...]
    diagnostics: FrozenNode  # teacher, images, indices
    wandb: FrozenNode  # enabled, offline, init_timeout, project, group
    positions: dict[str, list[int]]  # figure rows (and diagnostics rows with a teacher) by key


def eval_settings(cfg: DictConfig) -> EvalSettings:
    """Check eval.py's own keys (one line each) and freeze them; the dataset is the task's rule."""
    device = check_eval_settings(cfg)
    keys = ["figure.indices"] + (["diagnostics.indices"] if cfg.diagnostics.teacher else [])
    return EvalSettings(
        ckpt=str(cfg.ckpt),
        log_dir=str(cfg.paths.log_dir),
        output_dir=str(cfg.paths.output_dir),
        split=str(cfg.split),
        batch_size=cfg.batch_size,
        device=device,
        precision=cfg.precision,
        backend=str(cfg.get("backend", "torch")),
        channels_last=bool(cfg.channels_last),
        median_scaling=bool(cfg.get("median_scaling", False)),
        flip_tta=bool(cfg.flip_tta),
        metrics_averaging=cfg.metrics_averaging,
        save_predictions=bool(cfg.save_predictions),
        figure_indices=tuple(image_positions(cfg.figure.indices, "figure.indices")),
        diagnostics=frozen(cfg.diagnostics),
        wandb=frozen(cfg.wandb),
        positions={key: image_positions(OmegaConf.select(cfg, key), key) for key in keys},
    )


def check_positions(s: EvalSettings, images: int) -> None:
    """The figure rows exist in the split: before scoring, not after."""
    for key, positions in s.positions.items():
        outside = [i for i in positions if i >= images]
        if outside:
            raise CreamError(
                f"{key}: position {outside[0]} is outside the {s.split} split's {images} images "
                f"(0..{images - 1}); set {key}=[...] within it, or {key}=[] for none"
            )
