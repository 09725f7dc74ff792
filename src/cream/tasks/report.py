"""The report task: the paper's Table II / III comparison of a teacher and its students, from run folders.

`python report.py runs=<multirun folder>` (or `runs=[<run or eval folder>, ...]`) reads each folder's
metrics.json (written by train.py or eval.py), checks that every row was scored under one protocol, and
writes report.md, report.csv and report.png (a bar chart per metric) into its output folder.
"""

from __future__ import annotations

import csv
import io
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from omegaconf import DictConfig

from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json
from cream.metrics import METRIC_KEYS
from cream.viz import encode_png

log = logging.getLogger(__name__)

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
        return cls(
            name, str(result.get("regime", "?")), {k: float(metrics[k]) for k in METRIC_KEYS}, proto, path
        )


# ----- finding the rows ----------------------------------------------------------------------------------
def read_run(folder: Path) -> Run:
    path = folder / "metrics.json"
    try:
        result = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CreamError(f"{path} is not valid JSON (line {err.lineno}): rerun that job") from None
    return Run.from_result(folder.name, result, folder)


def find_runs(paths: list[str]) -> list[Run]:
    """Every run behind the given folders: a run/eval folder, or a multirun folder of job folders."""
    runs = []
    for p in paths:
        folder = Path(p)
        if not folder.is_dir():
            raise CreamError(f"runs: {folder} is not a folder (pass a multirun folder or run folders)")
        if (folder / "metrics.json").is_file():
            runs.append(read_run(folder))
            continue
        jobs = sorted((d for d in folder.iterdir() if (d / "metrics.json").is_file()), key=_job_order)
        if not jobs:
            raise CreamError(
                f"runs: {folder} holds no metrics.json, nor do its sub-folders (did the jobs finish?)"
            )
        runs.extend(read_run(d) for d in jobs)
    if not runs:
        raise CreamError("runs is empty: pass runs=<multirun folder> or runs=[<run folder>,...]")
    return runs


def _job_order(folder: Path) -> tuple[int, str]:
    head = folder.name.split("_", 1)[0]  # multirun job folders are <num>_<regime>
    return (int(head), folder.name) if head.isdigit() else (1 << 30, folder.name)


def order_and_label(runs: list[Run]) -> list[Run]:
    """Teacher first, then R, T, T+TR, TR; a regime seen twice is told apart by its folder name."""
    rank = {r: i for i, r in enumerate(REGIME_ORDER)}
    runs = sorted(runs, key=lambda r: rank.get(r.regime, len(rank)))
    counts = {r.regime: sum(x.regime == r.regime for x in runs) for r in runs}
    for r in runs:
        label = LABELS.get(r.regime, r.regime)
        r.name = f"{label} [{r.path.name}]" if counts[r.regime] > 1 else label
    return runs


def protocol_conflicts(runs: list[Run]) -> dict[str, list[tuple[str, Any]]]:
    """Protocol keys on which recorded values differ, with each row's value."""
    conflicts = {}
    for key in PROTOCOL_KEYS:
        seen = {json.dumps(r.protocol[key]) for r in runs if key in r.protocol}
        if len(seen) > 1:
            conflicts[key] = [(r.name, r.protocol.get(key)) for r in runs]
    return conflicts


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


# ----- outputs -------------------------------------------------------------------------------------------
def _cell(key: str, value: float) -> str:
    return f"{100 * value:.1f}%" if key.startswith("delta") else f"{value:.3f}"


def markdown_table(runs: list[Run], per_row_protocol: bool = False) -> str:
    """Table II layout; the best student per column in bold; the protocol under the table (or per row)."""
    students = [r for r in runs if r.regime != "teacher"]
    best = {}
    if len(students) > 1:
        for key, _ in COLUMNS:
            pick = max if key.startswith("delta") else min
            best[key] = pick(r.metrics[key] for r in students)
    head = ["Method", *(label for _, label in COLUMNS)] + (["Protocol"] if per_row_protocol else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, r in enumerate(runs):
        if r.regime != "teacher" and i > 0 and runs[i - 1].regime == "teacher":
            lines.append("| Real-time networks |" + " |" * (len(head) - 1))
        cells = []
        for key, _ in COLUMNS:
            text = _cell(key, r.metrics[key])
            cells.append(f"**{text}**" if best.get(key) == r.metrics[key] else text)
        lines.append(
            f"| {r.name} | "
            + " | ".join(cells)
            + (f" | {protocol_line(r.protocol)}" if per_row_protocol else "")
            + " |"
        )
    table = "\n".join(lines) + "\n"
    if not per_row_protocol:
        table += f"\nProtocol: {protocol_line(runs[0].protocol)}.\n"
    table += "Rel, RMS (m), RMSlog: lower is better; δ^k: % of pixels with max(d/d*, d*/d) < 1.25^k.\n"
    return table


def csv_table(runs: list[Run]) -> str:
    """Machine-readable rows: raw metrics (deltas as fractions) and the protocol of each row."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["method", "regime", *METRIC_KEYS, *PROTOCOL_KEYS, "run"])
    for r in runs:
        proto = [
            json.dumps(r.protocol.get(k)) if isinstance(r.protocol.get(k), list) else r.protocol.get(k)
            for k in PROTOCOL_KEYS
        ]
        writer.writerow(
            [r.name, r.regime, *(f"{r.metrics[k]:.6f}" for k in METRIC_KEYS), *proto, str(r.path)]
        )
    return buf.getvalue()


PALETTE = [(90, 90, 90), (214, 39, 40), (255, 127, 14), (44, 160, 44), (31, 119, 180), (148, 103, 189)]


def bar_chart(runs: list[Run], panel: tuple[int, int] = (260, 320)) -> np.ndarray:
    """One panel per table column, one bar per row (same colour per row everywhere), drawn with OpenCV."""
    ph, pw = panel
    font = cv2.FONT_HERSHEY_SIMPLEX
    tiles = []
    for key, label in COLUMNS:
        tile = np.full((ph, pw, 3), 255, np.uint8)
        values = [r.metrics[key] * (100 if key.startswith("delta") else 1) for r in runs]
        top = max(max(values), 1e-9) * 1.15
        name = key.replace("delta", "delta < 1.25^") if key.startswith("delta") else label  # Hershey: ASCII
        title = f"{name} ({'%, higher' if key.startswith('delta') else 'lower'} is better)"
        cv2.putText(tile, title, (8, 22), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        x0, y0, y1 = 12, 40, ph - 34  # plot area: bars stand on y1
        slot = (pw - 2 * x0) / len(runs)
        for i, (r, v) in enumerate(zip(runs, values, strict=True)):
            left, right = int(x0 + i * slot + slot * 0.15), int(x0 + (i + 1) * slot - slot * 0.15)
            height = int((y1 - y0) * v / top)
            cv2.rectangle(tile, (left, y1 - height), (right, y1), PALETTE[i % len(PALETTE)], -1)
            text = f"{v:.1f}" if key.startswith("delta") else f"{v:.3f}"
            cv2.putText(tile, text, (left, y1 - height - 5), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
            name = r.name.split(" [")[0].replace(" (baseline)", "")
            cv2.putText(tile, name[:9], (left, y1 + 16), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.line(tile, (x0, y1), (pw - x0, y1), (0, 0, 0), 1)
        tiles.append(tile)
    return np.concatenate([np.concatenate(tiles[:3], 1), np.concatenate(tiles[3:], 1)], 0)


def wandb_log(
    wcfg: DictConfig, out: Path, name: str, job_type: str, table: str | list[Run], images: dict, summary: dict
) -> None:
    """Log a table (Markdown text or report rows), images and a summary to W&B (offline: into `out`)."""
    import wandb

    run = wandb.init(
        project=wcfg.project,
        group=wcfg.get("group"),
        name=name,
        job_type=job_type,
        dir=str(out),
        mode="offline" if wcfg.offline else "online",
        reinit=True,
    )
    payload: dict[str, Any] = {k: v for k, v in summary.items() if isinstance(v, int | float)}
    if isinstance(table, list):
        payload["report/table"] = wandb.Table(
            columns=["method", "regime", *METRIC_KEYS],
            data=[[r.name, r.regime, *(r.metrics[k] for k in METRIC_KEYS)] for r in table],
        )
    else:
        payload["table_markdown"] = wandb.Html(f"<pre>{table}</pre>")
    payload.update({f"figures/{k}": wandb.Image(str(v)) for k, v in images.items()})
    run.log(payload)
    run.finish()


def report(cfg: DictConfig) -> dict[str, Any]:
    """Read the rows, check the protocol, write report.md, report.csv, report.png and report.json."""
    out = Path(cfg.paths.output_dir)
    paths = [cfg.runs] if isinstance(cfg.runs, str) else list(cfg.runs or [])
    runs = order_and_label(find_runs(paths))
    conflicts = protocol_conflicts(runs)
    if conflicts and not cfg.allow_mixed:
        key, values = next(iter(conflicts.items()))
        seen = ", ".join(f"{n}: {v}" for n, v in values)
        raise CreamError(
            f"the runs were scored under different protocols ({', '.join(conflicts)} differ; {key}: {seen}); "
            "re-score them with one eval.py protocol, or pass allow_mixed=true to print the protocol per row"
        )
    if not any(r.regime == "teacher" for r in runs):
        log.warning("no teacher run among the rows: the table has no baseline row")
    table = markdown_table(runs, per_row_protocol=bool(conflicts))
    title = f"# {cfg.title}\n\n" if cfg.title else ""
    atomic_write_bytes(out / "report.md", (title + table).encode())
    atomic_write_bytes(out / "report.csv", csv_table(runs).encode())
    chart = atomic_write_bytes(out / "report.png", encode_png(bar_chart(runs)))
    rows = [
        {"method": r.name, "regime": r.regime, **r.metrics, "protocol": r.protocol, "run": str(r.path)}
        for r in runs
    ]
    atomic_write_json(out / "report.json", {"rows": rows, "mixed_protocol": sorted(conflicts)})
    if cfg.wandb.enabled:
        wandb_log(cfg.wandb, out, cfg.title or "report", "report", runs, {"chart": chart}, {})
    print(f"\n{title}{table}\nwritten to {out} (report.md, report.csv, report.png)", flush=True)
    return {"rows": rows, "table": table, "out": str(out)}
