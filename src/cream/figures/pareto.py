"""The pruning Pareto curve: fps against validation delta1 and abs_rel, one point per pruning step."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cream.figures.trajectories import _save, plt


def plot_pareto(points: list[dict[str, Any]], path: str | Path, title: str) -> Path:
    fps = [p["fps"] for p in points]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, label in (
        (axes[0], "delta1", "val delta1 (higher is better)"),
        (axes[1], "abs_rel", "val abs_rel (lower is better)"),
    ):
        ax.plot(fps, [p["val"][key] for p in points], "o-", color="tab:blue")
        for p in points:
            ax.annotate(
                str(p["step"]),
                (p["fps"], p["val"][key]),
                textcoords="offset points",
                xytext=(4, 4),
                fontsize=7,
            )
        ax.set_xlabel("fps (batch 1)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Pruning steps: {title}")
    return _save(fig, path)
