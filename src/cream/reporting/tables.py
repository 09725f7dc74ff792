"""Report outputs: Table II in markdown (one run per row), the CSV rows, the bar chart, the W&B table."""

from __future__ import annotations

import csv
import html
import io
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cream.metrics import METRIC_KEYS
from cream.regime_table import is_teacher
from cream.reporting.rows import COLUMNS, PROTOCOL_KEYS, Run, cell, protocol_md, table_lines
from cream.reporting.seeds import Group
from cream.reporting.wandb_online import init_run
from cream.settings.report_keys import WandbSettings


def markdown_table(runs: list[Run], per_row_protocol: bool = False) -> str:
    """Table II layout; the best student per column in bold; the protocol under the table (or per row)."""
    students = [r for r in runs if not is_teacher(r.regime)]
    best = {}
    if len(students) > 1:
        for key, _ in COLUMNS:
            pick = max if key.startswith("delta") else min
            best[key] = pick(r.metrics[key] for r in students)
    head = ["Method", *(name for _, name in COLUMNS)] + (["Protocol"] if per_row_protocol else [])
    rows = []
    for r in runs:
        cells = [r.name]
        for key, _ in COLUMNS:
            text = cell(key, r.metrics[key])
            cells.append(f"**{text}**" if best.get(key) == r.metrics[key] else text)
        rows.append((r.regime, cells + ([protocol_md(r.protocol)] if per_row_protocol else [])))
    lines = table_lines(head, rows)
    table = "\n".join(lines) + "\n"
    if not per_row_protocol:
        table += f"\nProtocol: {protocol_md(runs[0].protocol)}.\n"
    table += "Rel, RMS (m), RMSlog: lower is better; δ^k: % of pixels with max(d/d*, d*/d) < 1.25^k.\n"
    return table


FORMULA_START = ("=", "+", "-", "@", "\t", "\r")  # a spreadsheet runs a cell starting so as a formula


def csv_cell(value: Any) -> Any:
    """A text cell copied from a run's files (a folder or dataset name) as plain text: one starting like a
    formula gets a leading apostrophe (OWASP's CSV-injection rule): a spreadsheet shows it, never runs it."""
    return f"'{value}" if isinstance(value, str) and value.startswith(FORMULA_START) else value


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
        text = [csv_cell(c) for c in (r.name, r.regime)]
        metrics = [f"{r.metrics[k]:.6f}" for k in METRIC_KEYS]  # numbers stay numbers
        writer.writerow([*text, r.seed, *metrics, *map(csv_cell, proto), csv_cell(str(r.path))])
    return buf.getvalue()


PALETTE = [(90, 90, 90), (214, 39, 40), (255, 127, 14), (44, 160, 44), (31, 119, 180), (148, 103, 189)]


def bar_chart(
    runs: list[Run], panel: tuple[int, int] = (260, 320), errors: list[dict[str, float | None]] | None = None
) -> np.ndarray:
    """One panel per table column, one bar per row (same colour per row everywhere), drawn with OpenCV;
    `errors` (per row, per metric; None for a row of one run) draws a +-1 std whisker over each bar."""
    ph, pw = panel
    font = cv2.FONT_HERSHEY_SIMPLEX
    tiles = []
    for key, label in COLUMNS:
        tile = np.full((ph, pw, 3), 255, np.uint8)
        scale = 100 if key.startswith("delta") else 1
        values = [r.metrics[key] * scale for r in runs]
        errs = [(e[key] or 0.0) * scale for e in errors] if errors else [0.0] * len(runs)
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
    wcfg: WandbSettings | Any,
    out: Path,
    name: str,
    job_type: str,
    table: str | list,
    images: dict,
    summary: dict,
    markdown: str | None = None,
) -> None:
    """Log a table (Markdown text or report rows), images and a summary to W&B (offline: into `out`);
    `wcfg`: the command's wandb settings (eval.py still hands its `wandb` node, read the same way)."""
    import wandb

    run = init_run(
        wcfg,
        "wandb",
        project=wcfg.project,
        group=getattr(wcfg, "group", None),
        name=name,
        job_type=job_type,
        dir=str(out),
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
            payload["table_markdown"] = wandb.Html(f"<pre>{html.escape(markdown)}</pre>")
    elif isinstance(table, list):
        payload["report/table"] = wandb.Table(
            columns=["method", "regime", *METRIC_KEYS],
            data=[[r.name, r.regime, *(r.metrics[k] for k in METRIC_KEYS)] for r in table],
        )
    else:
        payload["table_markdown"] = wandb.Html(f"<pre>{html.escape(table)}</pre>")
    payload.update({f"figures/{k}": wandb.Image(str(v)) for k, v in images.items()})
    run.log(payload)
    run.finish()
