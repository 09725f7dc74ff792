"""One report row (a train.py or eval.py result), the paper's columns and row order, the protocol line."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cream.errors import CreamError
from cream.metrics import METRIC_KEYS

# The paper's columns: errors (lower is better), then inlier fractions printed as percentages.
COLUMNS = (
    ("abs_rel", "Rel"),
    ("rmse", "RMS"),
    ("rmse_log", "RMSlog"),
    ("delta1", "δ"),
    ("delta2", "δ²"),
    ("delta3", "δ³"),
)
REGIME_ORDER = ("teacher", "r", "t", "t_tr", "tr")  # the paper's row order
LABELS = {"teacher": "Teacher (baseline)", "r": "R", "t": "T", "t_tr": "T+TR", "tr": "TR"}
# Keys two rows must share to be compared; a key a row does not record matches anything.
PROTOCOL_KEYS = (
    "dataset", "split", "min_depth", "max_depth", "crop", "crop_fractional", "averaging", "median_scaling",
    "flip_tta", "gt_source", "images",
)  # fmt: skip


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
        return cls(
            name,
            str(result.get("regime", "?")),
            {k: float(metrics[k]) for k in METRIC_KEYS},
            proto,
            path,
            seed=int(seed) if isinstance(seed, int | float) else None,
            experiment=result.get("experiment"),
        )


def protocol_line(proto: dict[str, Any]) -> str:
    crop = proto.get("crop")
    crop_s = "none" if crop is None else f"{crop}{' (fractions)' if proto.get('crop_fractional') else ''}"
    images = f", {proto['images']} images" if proto.get("images") else ""
    return (
        f"{proto.get('dataset')} {proto.get('split')} split{images}; caps {proto.get('min_depth')}-"
        f"{proto.get('max_depth')} m; crop {crop_s}; "
        f"ground truth {proto.get('gt_source') or 'dataset default'}; "
        f"{proto.get('averaging')} averaging; flip TTA {'on' if proto.get('flip_tta') else 'off'}"
    )
