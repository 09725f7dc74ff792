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
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from omegaconf import DictConfig, OmegaConf

from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json
from cream.metrics import METRIC_KEYS
from cream.tasks.report_rows import COLUMNS, LABELS, PROTOCOL_KEYS, REGIME_ORDER, Run, protocol_line
from cream.tasks.report_seeds import Group, aggregate_json, group_by_seed, seed_table, seeded
from cream.viz import encode_png

log = logging.getLogger(__name__)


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
    writer.writerow(["method", "regime", "seed", *METRIC_KEYS, *PROTOCOL_KEYS, "run"])
    for r in runs:
        proto = [
            json.dumps(r.protocol.get(k)) if isinstance(r.protocol.get(k), list) else r.protocol.get(k)
            for k in PROTOCOL_KEYS
        ]
        writer.writerow(
            [r.name, r.regime, r.seed, *(f"{r.metrics[k]:.6f}" for k in METRIC_KEYS), *proto, str(r.path)]
        )
    return buf.getvalue()


PALETTE = [(90, 90, 90), (214, 39, 40), (255, 127, 14), (44, 160, 44), (31, 119, 180), (148, 103, 189)]


def bar_chart(
    runs: list[Run], panel: tuple[int, int] = (260, 320), errors: list[dict[str, float]] | None = None
) -> np.ndarray:
    """One panel per table column, one bar per row (same colour per row everywhere), drawn with OpenCV;
    `errors` (per row, per metric) draws a +-1 std whisker over each bar."""
    ph, pw = panel
    font = cv2.FONT_HERSHEY_SIMPLEX
    tiles = []
    for key, label in COLUMNS:
        tile = np.full((ph, pw, 3), 255, np.uint8)
        scale = 100 if key.startswith("delta") else 1
        values = [r.metrics[key] * scale for r in runs]
        errs = [e[key] * scale for e in errors] if errors else [0.0] * len(runs)
        top = max(max(v + e for v, e in zip(values, errs, strict=True)), 1e-9) * 1.15
        name = key.replace("delta", "delta < 1.25^") if key.startswith("delta") else label  # Hershey: ASCII
        title = f"{name} ({'%, higher' if key.startswith('delta') else 'lower'} is better)"
        cv2.putText(tile, title, (8, 22), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        x0, y0, y1 = 12, 40, ph - 34  # plot area: bars stand on y1
        slot = (pw - 2 * x0) / len(runs)
        for i, (r, v) in enumerate(zip(runs, values, strict=True)):
            left, right = int(x0 + i * slot + slot * 0.15), int(x0 + (i + 1) * slot - slot * 0.15)
            height = int((y1 - y0) * v / top)
            cv2.rectangle(tile, (left, y1 - height), (right, y1), PALETTE[i % len(PALETTE)], -1)
            if errs[i] > 0:
                mid, dy = (left + right) // 2, int((y1 - y0) * errs[i] / top)
                cv2.line(tile, (mid, y1 - height - dy), (mid, y1 - height + dy), (0, 0, 0), 1)
            text = f"{v:.1f}" if key.startswith("delta") else f"{v:.3f}"
            cv2.putText(tile, text, (left, y1 - height - 5), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
            name = r.name.split(" [")[0].replace(" (baseline)", "")
            cv2.putText(tile, name[:9], (left, y1 + 16), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.line(tile, (x0, y1), (pw - x0, y1), (0, 0, 0), 1)
        tiles.append(tile)
    return np.concatenate([np.concatenate(tiles[:3], 1), np.concatenate(tiles[3:], 1)], 0)


def wandb_log(
    wcfg: DictConfig,
    out: Path,
    name: str,
    job_type: str,
    table: str | list,
    images: dict,
    summary: dict,
    markdown: str | None = None,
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
    if isinstance(table, list) and table and isinstance(table[0], Group):
        payload["report/table"] = wandb.Table(
            columns=[
                "method",
                "regime",
                "seeds",
                *(f"{k}_{s}" for k in METRIC_KEYS for s in ("mean", "std")),
            ],
            data=[
                [g.name, g.regime, len(g.runs), *(x for k in METRIC_KEYS for x in (g.mean[k], g.std[k]))]
                for g in table
            ],
        )
        payload["report/per_seed"] = wandb.Table(
            columns=["method", "regime", "seed", *METRIC_KEYS],
            data=[
                [r.name, r.regime, r.seed, *(r.metrics[k] for k in METRIC_KEYS)]
                for g in table
                for r in g.runs
            ],
        )
        if markdown:
            payload["table_markdown"] = wandb.Html(f"<pre>{markdown}</pre>")
    elif isinstance(table, list):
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
    groups = group_by_seed(runs) if seeded(runs) else None
    if groups is not None and conflicts:
        raise CreamError(
            f"runs over seeds must share one protocol ({', '.join(conflicts)} differ); allow_mixed needs one "
            "run per regime"
        )
    table = seed_table(groups, runs[0].protocol) if groups else markdown_table(runs, bool(conflicts))
    title = f"# {cfg.title}\n\n" if cfg.title else ""
    atomic_write_bytes(out / "report.md", (title + table).encode())
    atomic_write_bytes(out / "report.csv", csv_table(runs).encode())
    if groups:
        bars = [Run(g.name, g.regime, g.mean, g.runs[0].protocol, g.runs[0].path) for g in groups]
        image = bar_chart(bars, errors=[g.std for g in groups])
    else:
        image = bar_chart(runs)
    chart = atomic_write_bytes(out / "report.png", encode_png(image))
    rows = [
        {
            "method": r.name,
            "regime": r.regime,
            "seed": r.seed,
            **r.metrics,
            "protocol": r.protocol,
            "run": str(r.path),
        }
        for r in runs
    ]
    summary: dict[str, Any] = {"rows": rows, "mixed_protocol": sorted(conflicts)}
    if groups:
        summary["seeds"] = [aggregate_json(g) for g in groups]
    atomic_write_json(out / "report.json", summary)
    if cfg.wandb.enabled:
        wcfg = cfg.wandb
        if wcfg.get("group") is None:  # the W&B group of the runs' experiment, where they record one
            wcfg = OmegaConf.merge(wcfg, {"group": next((r.experiment for r in runs if r.experiment), None)})
        wandb_log(wcfg, out, cfg.title or "report", "report", groups or runs, {"chart": chart}, {}, table)
    print(f"\n{title}{table}\nwritten to {out} (report.md, report.csv, report.png)", flush=True)
    return {"rows": rows, "table": table, "out": str(out)}
