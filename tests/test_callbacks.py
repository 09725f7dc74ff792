"""cream.callbacks.ThroughputLog: images/s and an ETA in the log where no progress bar shows (issue 28)."""

from __future__ import annotations

import logging

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader

from cream.callbacks import ThroughputLog
from helpers.trainer import quiet_trainer


class Tiny(L.LightningModule):
    def __init__(self) -> None:
        super().__init__()
        self.layer = torch.nn.Linear(4, 1)

    def training_step(self, batch, batch_idx):
        return self.layer(batch["image"]).pow(2).mean()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.01)


def fit(callback: ThroughputLog) -> None:
    data = [{"image": torch.randn(3, 4)} for _ in range(5)]
    loader = DataLoader(data, batch_size=None)
    quiet_trainer(max_epochs=2, callbacks=[callback]).fit(Tiny(), loader)


def lines(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "cream.callbacks"]


def test_rate_and_eta_are_logged_without_a_terminal(caplog, monkeypatch):
    monkeypatch.setattr("sys.stdout.isatty", lambda: False)
    with caplog.at_level(logging.INFO, logger="cream.callbacks"):
        fit(ThroughputLog(every_s=0, first_s=0))
    logged = lines(caplog)
    assert len(logged) == 10  # every step, at every_s=0
    assert logged[0].startswith("epoch 1/2: ") and "images/s training" in logged[0]
    assert logged[0].endswith("(step 1/10)") and "ETA " in logged[0]
    assert logged[-1].startswith("epoch 2/2: ") and logged[-1].endswith("ETA 0:00 (step 10/10)")


@pytest.mark.parametrize("always", [False, True])
def test_a_terminal_shows_the_progress_bar_instead(caplog, monkeypatch, always):
    monkeypatch.setattr("sys.stdout.isatty", lambda: True)
    with caplog.at_level(logging.INFO, logger="cream.callbacks"):
        fit(ThroughputLog(every_s=0, first_s=0, always=always))
    assert bool(lines(caplog)) == always


def test_the_first_line_waits_first_s(caplog, monkeypatch):
    monkeypatch.setattr("sys.stdout.isatty", lambda: False)
    with caplog.at_level(logging.INFO, logger="cream.callbacks"):
        fit(ThroughputLog(every_s=30, first_s=3600))
    assert lines(caplog) == []
