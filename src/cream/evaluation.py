"""Scoring helpers shared by the commands: the constant-depth baseline and metric tables."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from cream.metrics import METRIC_KEYS, DepthMetrics
from cream.regime_table import REGIMES

log = logging.getLogger(__name__)


def gt_pairs(batch: dict) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(depth, valid) as (B,1,h,w) tensors: the whole batch, or one per image when sizes vary (a list)."""
    gts, valids = batch["depth"], batch["valid"]
    if torch.is_tensor(gts):
        return [(gts, valids)]
    return [(g[None], v[None]) for g, v in zip(gts, valids, strict=True)]


def split_by_gt(pred: torch.Tensor, batch: dict) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """(pred, gt, valid) groups of one ground-truth size: the whole batch, or one per image."""
    pairs = gt_pairs(batch)
    preds = [pred] if torch.is_tensor(batch["depth"]) else pred.split(1)
    return [(p, g, v) for p, (g, v) in zip(preds, pairs, strict=True)]


@torch.no_grad()
def median_depth(loader: DataLoader, max_batches: int = 50) -> float:
    """Median valid ground-truth depth over (the first batches of) a loader."""
    values = []
    for i, batch in enumerate(loader):
        if i >= max_batches:
            break
        values += [gt[valid].float() for gt, valid in gt_pairs(batch)]
    return float(torch.cat(values).median()) if values else float("nan")


def starting_depth(dm: Any, max_depth: float) -> float:
    """Where the solver's bias starts and the constant baseline predicts: the labelled training frames' median
    depth, or without a single label (dataset.labelled_fraction=0) a quarter of the depth cap (near the
    median of indoor scenes under NYU's 10 m cap and of driving ones under KITTI's 80 m)."""
    if dm.frame_counts()["labelled"]:
        return median_depth(dm.labelled_train_dataloader())
    log.info("no labelled training frame: the solver's bias starts at %.2f m (depth cap / 4)", max_depth / 4)
    return max_depth / 4


@torch.no_grad()
def constant_baseline(
    loader: DataLoader, depth: float, metric_kwargs: dict[str, Any], averaging: str
) -> dict:
    """Metrics of predicting one constant depth everywhere: the floor any learnt model must beat.

    One process scores the whole loader, so nothing is synced: under DDP only rank 0 calls this, and a sync
    would wait for ranks that never join (trainer.devices=2 on the CPU crashed there).
    """
    metrics = DepthMetrics(**metric_kwargs, averaging=averaging, sync_on_compute=False)
    for batch in loader:
        for gt, valid in gt_pairs(batch):
            metrics.update(torch.full_like(gt, depth), gt, valid)
    return {k: float(v) for k, v in metrics.compute().items()}


def metrics_table(rows: dict[str, dict[str, float]]) -> str:
    """Markdown table in the paper's layout (errors, then inlier fractions as percentages)."""
    head = "| run | " + " | ".join(METRIC_KEYS) + " |\n|---|" + "---|" * len(METRIC_KEYS) + "\n"
    lines = []
    for name, m in rows.items():
        cells = [f"{100 * m[k]:.1f}%" if k.startswith("delta") else f"{m[k]:.3f}" for k in METRIC_KEYS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def median_scored(regime: str) -> bool:
    """Whether a regime's scores also come median-scaled per image (pred *= median(gt) / median(pred) on the
    scored pixels, cream.metrics' median_scaling): the video regimes', whose depth may lack a metric scale."""
    return regime in REGIMES and REGIMES[regime].self_supervised


def score(
    predict: Callable[[torch.Tensor], torch.Tensor],
    loader,
    metrics: DepthMetrics,
    keep: bool = False,
    also: DepthMetrics | None = None,
) -> dict[str, Any]:
    """Stream a loader through the network and the metrics; optionally keep the raw predictions. `also`:
    a second set of metrics of the same predictions (the median-scaled scores), returned under "also"."""
    preds, indices, n = [], [], 0
    started = time.perf_counter()
    with torch.inference_mode():
        for batch in loader:
            pred = predict(batch["image"])
            for p, g, v in split_by_gt(pred, batch):
                metrics.update(p, g.to(p.device), v.to(p.device))
                if also is not None:
                    also.update(p, g.to(p.device), v.to(p.device))
            if keep:
                preds.append(pred[:, 0].cpu().numpy())
                index = batch.get("index")
                indices.extend(index.tolist() if torch.is_tensor(index) else range(n, n + len(pred)))
            n += len(pred)
    seconds = time.perf_counter() - started
    out = {"metrics": {k: float(v) for k, v in metrics.compute().items()}, "images": n, "seconds": seconds}
    if also is not None:
        out["also"] = {k: float(v) for k, v in also.compute().items()}
    if keep:
        out["pred"], out["index"] = np.concatenate(preds), np.asarray(indices)
    return out
