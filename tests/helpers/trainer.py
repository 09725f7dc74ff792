"""A quiet CPU Lightning Trainer for in-process tests."""

from __future__ import annotations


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
