"""report.py's settings: the run folders, the title, allow_mixed and the `wandb` node, frozen."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

INIT_TIMEOUT_S = 30.0  # wandb's own default is 90 s (then a CommError): a dead network costs this once


@dataclass(frozen=True, kw_only=True)
class WandbSettings:
    """A command's `wandb` node (report.py, eval.py): whether and where its tables are logged."""

    enabled: bool
    offline: Any  # checked by cream.reporting.wandb_online.check_online (true, false)
    init_timeout: Any  # seconds, checked there too
    project: str
    group: str | None  # None: the experiment of the runs, where they record one


@dataclass(frozen=True, kw_only=True)
class ReportSettings:
    out: str
    runs: tuple[Any, ...]  # run folders, eval folders or multirun folders
    title: str | None  # a heading for report.md and the W&B run name
    allow_mixed: bool  # rows scored under different protocols: print the protocol per row
    wandb: WandbSettings


def wandb_settings(node: DictConfig) -> WandbSettings:
    return WandbSettings(
        enabled=bool(node.enabled),
        offline=node.offline,
        init_timeout=node.get("init_timeout", INIT_TIMEOUT_S),
        project=node.project,
        group=node.get("group"),
    )


def report_settings(cfg: DictConfig) -> ReportSettings:
    runs = cfg.runs
    runs = (
        [runs]
        if isinstance(runs, str)
        else OmegaConf.to_container(runs)
        if OmegaConf.is_config(runs)
        else runs
    )
    return ReportSettings(
        out=str(cfg.paths.output_dir),
        runs=tuple(runs or ()),
        title=cfg.title,
        allow_mixed=bool(cfg.allow_mixed),
        wandb=wandb_settings(cfg.wandb),
    )
