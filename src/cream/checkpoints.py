"""Reading cream's own checkpoints back: the network, its architecture and the run config that trained it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from torch import nn

from cream.errors import CreamError
from cream.io import safe_load
from cream.models import build_network


@dataclass
class TrainedRun:
    net: nn.Module  # eval mode, on the CPU
    regime: str  # teacher, r, t, tr, t_tr
    arch: dict[str, Any]  # build_network() arguments
    config: dict[str, Any]  # the resolved run config (dataset, model, teacher, regime, loss, ...)
    path: Path


def load_trained(path: str | Path) -> TrainedRun:
    """Load a Lightning checkpoint written by `python train.py` (weights only, never code)."""
    path = Path(path)
    ckpt = safe_load(path, what="checkpoint", hint="pass ckpt=<run>/checkpoints/best-*.ckpt or last.ckpt")
    hp = ckpt.get("hyper_parameters", {})
    config = hp.get("config") or {}
    if "state_dict" not in ckpt or "arch" not in config:
        raise CreamError(f"checkpoint {path} was not written by cream's train.py (no run config inside)")
    state = {k.removeprefix("net."): v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    net = build_network(dict(config["arch"]))
    try:
        net.load_state_dict(state)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise CreamError(f"checkpoint {path} does not fit architecture {config['arch']}: {first}") from None
    return TrainedRun(net.eval(), hp.get("regime", "?"), dict(config["arch"]), config, path)
