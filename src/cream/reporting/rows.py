"""One report row (a train.py or eval.py result), the paper's columns, the table layout."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.protocol import COMPARED as PROTOCOL_KEYS
from cream.protocol import protocol_line
from cream.regime_table import is_teacher

# The paper's columns: errors (lower is better), then inlier fractions printed as percentages.
COLUMNS = (
    ("abs_rel", "Rel"),
    ("rmse", "RMS"),
    ("rmse_log", "RMSlog"),
    ("delta1", "δ"),
    ("delta2", "δ²"),
    ("delta3", "δ³"),
)


@dataclass
class Run:
    """One row: a train.py or eval.py result."""

    name: str
    regime: str
    metrics: dict[str, float]
    protocol: dict[str, Any]
    path: Path
    extra: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None  # the training seed (train.py results; eval.py results of its checkpoint)
    experiment: str | None = None
    labelled: int | None = None  # training frames with depth (train.py results)
    steps: int | None = None  # optimiser steps taken
    duration_s: float | None = None
    teacher: str | None = None  # the teacher file a student read

    @classmethod
    def from_result(cls, name: str, result: dict[str, Any], path: Path) -> Run:
        """From a metrics.json: eval.py's (metrics at the top) or train.py's (metrics under "test")."""
        metrics = result.get("test") if "test" in result else result
        if not all(isinstance(metrics.get(k), int | float) for k in METRIC_KEYS):
            raise CreamError(
                f"{path}/metrics.json has no test metrics (train with test_after_fit=true, or score the "
                "checkpoint with python eval.py ckpt=...)"
            )
        # train.py never flips nor median-scales; what a file does not record is left out (matches any)
        proto = {
            "dataset": result.get("dataset"),
            "split": "test",
            "median_scaling": False,
            "flip_tta": False,
        }
        proto.update(result.get("protocol") or {})
        if proto.get("crop") is not None:
            proto["crop"] = [float(c) for c in proto["crop"]]
        seed = result.get("seed")
        frames = result.get("frames") or {}
        teacher = result.get("teacher") or {}
        return cls(
            name,
            str(result.get("regime", "?")),
            {k: float(metrics[k]) for k in METRIC_KEYS},
            proto,
            path,
            seed=int(seed) if isinstance(seed, int | float) else None,
            experiment=result.get("experiment"),
            labelled=_int(frames.get("labelled")),
            steps=_int(result.get("global_step")),
            duration_s=result.get("duration_s")
            if isinstance(result.get("duration_s"), int | float)
            else None,
            teacher=teacher.get("path") if isinstance(teacher.get("path"), str) else None,
        )


def _int(value: Any) -> int | None:
    return int(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def cell(key: str, value: float) -> str:
    """One metric as the tables print it: deltas as percentages, errors to 3 decimals."""
    return f"{100 * value:.1f}%" if key.startswith("delta") else f"{value:.3f}"


def table_lines(head: list[str], rows: list[tuple[str, list[str]]]) -> list[str]:
    """Markdown lines of Table II: the head, then (regime, cells) rows in order, with the paper's
    "Real-time networks" divider between the teacher rows and the students."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, (regime, cells) in enumerate(rows):
        if i > 0 and is_teacher(rows[i - 1][0]) and not is_teacher(regime):
            lines.append("| Real-time networks |" + " |" * (len(head) - 1))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


__all__ = ["COLUMNS", "PROTOCOL_KEYS", "Run", "cell", "protocol_line", "table_lines"]
