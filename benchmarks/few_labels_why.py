"""Why transfer does or does not pay in a few-labels sweep: train against test error and learning curves.

    python benchmarks/few_labels_why.py logs/train/multiruns/<few_labels sweep> [--out why.json]

For each student (best checkpoint) it scores, with the run's own protocol, the labelled training frames (what
its depth loss saw), the training frames whose depth was hidden (same rooms' distribution, never seen with
labels) and the test split; and it prints each regime's mean validation abs_rel per epoch (metrics.json). A
student whose labelled-frame error is far below its test error overfits its labels (more labels, or a teacher
on unlabelled frames, should help); one whose errors are alike is limited by its training steps, not labels.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from torch.utils.data import DataLoader, Subset

from cream.data import build_datamodule
from cream.data.datamodule import collate
from cream.data.unlabelled import labelled_count
from cream.evaluation import score
from cream.metrics import DepthMetrics
from cream.regime_table import all_labels
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.runtime.checkpoint import load_trained


def errors(run: Path) -> dict[str, float]:
    """abs_rel of the best checkpoint on the labelled, the hidden-label training frames and the test split."""
    m = json.loads((run / "metrics.json").read_text())
    trained = load_trained(m["best_checkpoint"])
    cfg = OmegaConf.create(trained.config["dataset"])
    dm = build_datamodule(cfg)
    dm.setup()
    split = dm.datasets["train"]
    split = getattr(split, "split", split)  # TrainingFrames hides depth: score the split itself
    n_lab = labelled_part(cfg, len(split)) if all_labels(m["regime"]) else m["frames"]["labelled"]
    kwargs = dm.protocol().metric_kwargs
    out = {}
    parts = {"labelled": range(n_lab), "hidden": range(n_lab, len(split))}
    net = trained.net
    for name, idx in parts.items():
        if len(idx):
            loader = DataLoader(Subset(split, list(idx)), batch_size=64, collate_fn=collate)
            out[name] = score(net, loader, DepthMetrics(**kwargs))["metrics"]["abs_rel"]
    loader = DataLoader(dm.datasets["test"], batch_size=64, collate_fn=collate)
    out["test"] = score(net, loader, DepthMetrics(**kwargs))["metrics"]["abs_rel"]
    return out


def labelled_part(cfg, n: int) -> int:
    """r_all saw every frame with its label; its 'labelled' part, for comparison, is the others'."""
    return labelled_count(n, float(cfg.labelled_fraction), int(cfg.get("frames_per_scene", 1)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sweep", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    add_ledger_flag(ap)
    args = ap.parse_args()
    torch.set_grad_enabled(False)
    by: dict[str, list] = defaultdict(list)
    curves: dict[str, list] = defaultdict(list)
    for path in sorted(args.sweep.glob("*/metrics.json")):
        m = json.loads(path.read_text())
        if m["regime"] == "teacher":
            continue
        by[m["regime"]].append(errors(path.parent))
        curves[m["regime"]].append([h["val/abs_rel"] for h in m["val_history"]])
    print(
        "| regime | runs | labelled train frames | hidden-label train frames | test | val abs_rel per epoch |"
    )
    print("|---|---|---|---|---|---|")
    summary = {}
    for regime, rows in by.items():
        mean = {k: float(np.mean([r[k] for r in rows if k in r])) for k in ("labelled", "hidden", "test")}
        curve = np.mean(np.array(curves[regime]), axis=0).round(3).tolist()
        summary[regime] = {**mean, "val_curve": curve, "runs": len(rows)}
        print(
            f"| {regime} | {len(rows)} | {mean['labelled']:.3f} | {mean['hidden']:.3f} "
            f"| {mean['test']:.3f} | " + " ".join(f"{v:.3f}" for v in curve) + " |"
        )
    if args.out:
        args.out.write_text(json.dumps(summary, indent=2))
    to_ledger(args.ledger, summary)


if __name__ == "__main__":
    main()
