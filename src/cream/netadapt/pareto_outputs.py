"""What prune.py writes: each Pareto point, the pruned checkpoint (train.py's format) and
pareto.json/.md/.png."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from cream.figures.pareto import plot_pareto
from cream.io import atomic_write_bytes, atomic_write_json
from cream.models.pruning import Prunable
from cream.runtime.checkpoint import TrainedRun, write_trained


def pareto_point(step: int, net: Prunable, ms: dict | None, predicted: float, val: dict, extra: dict) -> dict:
    fps = None if ms is None else ms["mean"]
    return {
        "step": step,
        "widths": list(net.widths),
        "measured": ms,
        "predicted_ms": predicted,
        "fps": fps if fps is not None else 1000.0 / predicted,
        "val": val,
        **extra,
    }


def save_pruned(path: Path, net: Prunable, run: TrainedRun, record: dict[str, Any]) -> None:
    """A train.py-format checkpoint of the pruned student (weights and run config only)."""
    config = copy.deepcopy(run.config)
    config["arch"] = {**config["arch"], "widths": list(net.widths)}
    if isinstance(config.get("model"), dict):
        config["model"]["widths"] = list(net.widths)
    config["pruning"] = record
    write_trained(path, net, run.regime, config)


def to_markdown(report: dict[str, Any]) -> str:
    t = report["target"]
    lines = [
        f"# Pruning {report['checkpoint']}",
        "",
        f"latency on {report['latency_source']} at {report['resolution']}, batch 1; "
        f"target {t['fps']:.1f} fps ({t['ms']:.3f} ms); {report['status']}",
        "accuracy on the validation split (torch fp32); the final point also on test",
        "",
        "| step | pruned block | widths | fps (measured mean) | predicted ms | val delta1 | val abs_rel |",
        "|---:|---|---|---:|---:|---:|---:|",
    ]
    for p in report["points"]:
        c = p.get("choice")
        what = f"{c['block']}: {c['from']} -> {c['to']} (-{c['saved_ms']:.3f} ms)" if c else "-"
        fps = f"{p['measured']['mean']:.1f}" if p["measured"] else f"{p['fps']:.1f} (table)"
        lines.append(
            f"| {p['step']} | {what} | {p['widths']} | {fps} | {p['predicted_ms']:.3f} "
            f"| {p['val']['delta1']:.4f} | {p['val']['abs_rel']:.4f} |"
        )
    final, first = report["final"], report["points"][0]
    if "test" in final:
        lines += [
            "",
            f"final: {final['fps']:.1f} fps, widths {final['widths']}; "
            f"test delta1 {final['test']['delta1']:.4f} "
            f"(unpruned {first['test']['delta1']:.4f}), abs_rel {final['test']['abs_rel']:.4f} "
            f"(unpruned {first['test']['abs_rel']:.4f})",
            f"retrain this shape with transfer: python train.py regime=tr {report.get('model_arg', '')}"
            f"'model.widths={widths_arg(final)}'",
        ]
    return "\n".join(lines) + "\n"


def widths_arg(point: dict) -> str:
    """[64,56,...]: the widths as one shell word for model.widths= (no spaces)."""
    return "[" + ",".join(str(w) for w in point["widths"]) + "]"


def write_outputs(out: Path, report: dict[str, Any]) -> None:
    atomic_write_json(out / "pareto.json", report)
    atomic_write_bytes(out / "pareto.md", to_markdown(report).encode())
    plot_pareto(report["points"], out / "pareto.png", f"{report['resolution']}, {report['latency_source']}")
