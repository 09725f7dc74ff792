"""prune.py's settings: the latency target, the backend or latency table, the resolution and the `prune.*`
search keys, checked once (one line each, a CreamError) and frozen."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig

from cream.errors import CreamError
from cream.settings.nodes import frozen_map, to_dict

LOSSES = ("depth", "tensor")  # prune.loss: the checkpoint's depth loss, or the tensor loss to its teacher


@dataclass(frozen=True, kw_only=True)
class SearchSettings:
    """The `prune.*` keys: how each step is proposed, fine-tuned, scored and timed."""

    loss: str
    granularity: int
    step_fraction: float
    proposal_steps: int
    finetune_steps: int
    final_steps: int
    lr: float
    precision: str
    val_images: int | None
    max_steps: int
    table_points: int
    repeats: int
    seed: int


@dataclass(frozen=True, kw_only=True)
class PruneSettings:
    ckpt: str | None  # a checkpoint, latest
    log_dir: str
    output_dir: str
    backend: str
    latency_table: str | None  # a table file read instead of timing on `backend`
    resolution: tuple[int, int]  # (H, W) the latency is measured at
    goal_ms: float  # the target, in ms per frame
    threads: int
    warmup: int
    runs: int
    calib_images: int
    search: SearchSettings
    config: Mapping[str, Any]  # `prune.*` as given, for pareto.json

    @property
    def local(self) -> bool:
        """Timed on the backend here (no latency table given)."""
        return self.latency_table is None


def target_ms(cfg: Any) -> float:
    """The latency target in ms from exactly one of target_fps / target_ms."""
    fps, ms = cfg.target_fps, cfg.target_ms
    if (fps is None) == (ms is None):
        raise CreamError("give exactly one of target_fps=<frames/s> or target_ms=<milliseconds per frame>")
    key = "target_fps" if ms is None else "target_ms"
    try:
        value = float(fps if ms is None else ms)
    except (TypeError, ValueError):
        raise CreamError(
            f"{key} must be a positive number, got {fps if ms is None else ms!r} (e.g. {key}=30)"
        ) from None
    if not value > 0 or math.isinf(value):
        raise CreamError(f"{key} must be a positive number, got {value} (e.g. {key}=30)")
    return 1000.0 / value if ms is None else value


def check_resolution(value: Any) -> tuple[int, int]:
    """resolution=[H, W]: pixels, multiples of 8 (the encoder's stride)."""
    res = to_dict(value)
    if not (isinstance(res, list) and len(res) == 2 and all(isinstance(v, int) and v >= 8 for v in res)):
        raise CreamError(f"resolution must be [H, W] in pixels (e.g. [240, 320]), got {res}")
    if res[0] % 8 or res[1] % 8:
        raise CreamError(f"resolution {res}: H and W must be multiples of 8 (the encoder's stride)")
    return int(res[0]), int(res[1])


def search_settings(p: DictConfig) -> SearchSettings:
    if p.loss not in LOSSES:
        raise CreamError(f"unknown prune.loss '{p.loss}' (valid: {', '.join(LOSSES)})")
    if not 0 < float(p.step_fraction) < 1:
        raise CreamError(f"prune.step_fraction must be in (0, 1), got {p.step_fraction}")
    if int(p.granularity) < 1:
        raise CreamError(f"prune.granularity must be at least 1 channel, got {p.granularity}")
    if int(p.table_points) < 2:
        raise CreamError(f"prune.table_points must be at least 2 widths per shape, got {p.table_points}")
    return SearchSettings(
        loss=str(p.loss),
        granularity=int(p.granularity),
        step_fraction=float(p.step_fraction),
        proposal_steps=int(p.proposal_steps),
        finetune_steps=int(p.finetune_steps),
        final_steps=int(p.final_steps),
        lr=float(p.lr),
        precision=str(p.precision),
        val_images=None if p.val_images is None else int(p.val_images),
        max_steps=int(p.max_steps),
        table_points=int(p.table_points),
        repeats=int(p.repeats),
        seed=int(p.seed),
    )


def prune_settings(cfg: DictConfig, *, backends: Collection[str]) -> PruneSettings:
    """The whole of prune.py's config, checked; `backends` are the names bench.py times on."""
    goal = target_ms(cfg)
    if cfg.latency_table is None and cfg.backend not in backends:
        raise CreamError(f"unknown backend '{cfg.backend}' (valid: {', '.join(sorted(backends))})")
    resolution = check_resolution(cfg.resolution)
    search = search_settings(cfg.prune)
    return PruneSettings(
        ckpt=cfg.ckpt,
        log_dir=str(cfg.paths.log_dir),
        output_dir=str(cfg.paths.output_dir),
        backend=str(cfg.backend),
        latency_table=None if cfg.latency_table is None else str(cfg.latency_table),
        resolution=resolution,
        goal_ms=goal,
        threads=int(cfg.threads),
        warmup=int(cfg.warmup),
        runs=int(cfg.runs),
        calib_images=int(cfg.calib_images),
        search=search,
        config=frozen_map(cfg.prune),
    )
