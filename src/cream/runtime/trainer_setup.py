"""What the Lightning trainer of a training run is built with: its loggers (a resumed run continues its W&B
run) and the callbacks the config leaves in."""

from __future__ import annotations

import copy
import logging
from collections.abc import Mapping
from typing import Any

from cream.settings.targets import instantiate_entries

log = logging.getLogger(__name__)


def build_loggers(logger: Mapping[str, Any], previous: Mapping[str, Any] | None) -> list:
    """The logger group's loggers; a resumed run (`previous`: its run.json) continues its W&B run."""
    entries = copy.deepcopy(dict(logger or {}))
    if previous and previous.get("wandb_id") and "wandb" in entries:
        entries["wandb"] = {**entries["wandb"], "id": previous["wandb_id"], "resume": "allow"}
    return instantiate_entries(entries, "logger")


def trainer_callbacks(callbacks: Mapping[str, Any], trainer: Mapping[str, Any], loggers: list) -> list:
    """The callbacks group, less those the rest of the config switches off.

    `debug=fast callbacks=default`: debug=fast turns off the progress bar and model summary
    (trainer.enable_*=false) and the logger (logger=none); Lightning then refuses a progress-bar callback
    and an LR monitor. The trainer flags and the logger choice win; the other callbacks (checkpoints,
    panels, export) stay.
    """
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelSummary, ProgressBar

    off: list[tuple[type, str]] = [
        (kind, f"trainer.{flag}=false")
        for flag, kind in (("enable_progress_bar", ProgressBar), ("enable_model_summary", ModelSummary))
        if trainer.get(flag) is False
    ]
    if not loggers:
        off.append((LearningRateMonitor, "no logger"))
    kept = []
    for cb in instantiate_entries(dict(callbacks or {}), "callbacks"):
        why = next((reason for kind, reason in off if isinstance(cb, kind)), None)
        if why is None:
            kept.append(cb)
        else:
            log.info("callbacks: leaving out %s (%s)", type(cb).__name__, why)
    return kept
