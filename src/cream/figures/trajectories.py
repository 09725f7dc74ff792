"""Fig. 9 (trajectories from above, over the ground truth) and Fig. 10 (scale along the trajectory)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cream.io import atomic_write_bytes  # noqa: E402
from cream.pose.ate import AteResult, local_scale  # noqa: E402

AXES = "xyz"


def top_down_axes(positions: np.ndarray) -> tuple[int, int]:
    """The two world axes of largest extent: the view from above for a camera moving over the ground."""
    spread = np.ptp(positions, axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    return int(a), int(b)


def _save(fig, path: str | Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def plot_trajectories(results: dict[str, AteResult], path: str | Path, title: str = "") -> Path:
    """Every aligned estimate over the ground truth, seen from above."""
    ref = max(results.values(), key=lambda r: len(r.reference)).reference
    a, b = top_down_axes(ref.positions)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(ref.positions[:, a], ref.positions[:, b], "k--", lw=2, label="ground truth")
    for name, r in results.items():
        p = r.aligned.positions
        ax.plot(p[:, a], p[:, b], lw=1.5, label=f"{name} (ATE {r.rmse:.3f} m, {r.alignment})")
    ax.plot(*ref.positions[0, [a, b]], "ko", label="start")
    ax.set(xlabel=f"{AXES[a]} [m]", ylabel=f"{AXES[b]} [m]", title=title or "trajectories (top-down)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_scale(results: dict[str, AteResult], path: str | Path, window: int = 5, title: str = "") -> Path:
    """Estimated / true distance over a sliding window, against distance travelled: 1 means no scale drift."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, r in results.items():
        steps = np.linalg.norm(np.diff(r.reference.positions, axis=0), axis=1)
        travelled = np.concatenate([[0.0], np.cumsum(steps)])
        ax.plot(travelled, local_scale(r.aligned, r.reference, window), lw=1.5, label=name)
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set(
        xlabel="distance travelled [m]", ylabel=f"scale ({window}-frame window)", title=title or "scale drift"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)
