"""The report task: the paper's Table II / III comparison of a teacher and its students, from run folders.

`python report.py runs=<multirun folder>` (or `runs=[<run or eval folder>, ...]`) reads each folder's
metrics.json (written by train.py or eval.py), checks that every row was scored under one protocol, and
writes report.md, report.csv and report.png (a bar chart per metric) into its output folder. Runs at several
numbers of labelled frames (experiment=few_labels) also give the label-efficiency curve, curve.png.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from cream.colour import encode_png
from cream.errors import CreamError, one_line
from cream.io import atomic_write_bytes, atomic_write_json
from cream.regime_table import REGIMES, all_labels, is_teacher, label, row_rank
from cream.reporting.curve import curve_png, curve_table, labelled_counts, points, sentences
from cream.reporting.rows import PROTOCOL_KEYS, Run, md_text, plain_text, read_result
from cream.reporting.scaled import median_scaled_table
from cream.reporting.seeds import aggregate_json, group_by_seed, seed_table, seeded
from cream.reporting.tables import bar_chart, csv_table, markdown_table, wandb_log
from cream.reporting.wandb_online import check_online
from cream.runtime.teachers import teacher_info
from cream.settings.report_keys import report_settings

log = logging.getLogger(__name__)


# ----- finding the rows ----------------------------------------------------------------------------------
def read_run(folder: Path) -> Run:
    """One row from a folder's metrics.json; a file that is not a cream result is refused in one line naming
    it (read_result): a table silently missing a row (R, or one seed) would compare something else."""
    return Run.from_result(folder.name, read_result(folder / "metrics.json"), folder)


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


def shared_teacher(runs: list[Run]) -> list[Run]:
    """With no teacher among the rows, the run of the one teacher file every student read (teacher.pool:
    trained once for every seed), found through the run folder the file records."""
    files = {r.teacher for r in runs if r.teacher}
    if any(is_teacher(r.regime) for r in runs) or len(files) != 1:
        return runs
    path = Path(files.pop())
    if not path.is_file():
        log.warning("the students' teacher file %s is gone: the table has no teacher row", path)
        return runs
    folder = Path(str(teacher_info(path).get("run", "")))
    if not (folder / "metrics.json").is_file():
        log.warning("the run that trained %s (%s) has no metrics.json: no teacher row", path, folder)
        return runs
    return [read_run(folder), *runs]


def main_rows(runs: list[Run]) -> list[Run]:
    """At several labelled counts (a label-efficiency sweep), the table holds the most common one's students,
    with r_all, the teacher and the students without a single label (the video regimes'
    experiment=video_only rows); every count goes into the curve."""
    fixed = lambda r: is_teacher(r.regime) or all_labels(r.regime) or r.labelled == 0  # noqa: E731
    counts = Counter(r.labelled for r in runs if not fixed(r))
    if len(counts) < 2:
        return runs
    keep = min(counts, key=lambda n: (-counts[n], n or 0))
    return [r for r in runs if fixed(r) or r.labelled == keep]


def cost_lines(runs: list[Run]) -> str:
    """Compute matching of the students and the cost of the teacher, reported apart."""
    students = [r for r in runs if not is_teacher(r.regime)]
    steps = Counter(r.steps for r in students if r.steps is not None)
    lines = []
    if len(steps) == 1:
        lines.append(f"Compute-matched: every student took {next(iter(steps))} optimiser steps.")
    elif steps:
        per = sorted({(label(r.regime), r.steps) for r in students if r.steps is not None})
        lines.append("Not compute-matched: " + ", ".join(f"{n} {s} steps" for n, s in per) + ".")
    timed = [r.duration_s for r in students if r.duration_s is not None]
    if timed:
        lines.append(
            f"Students: {len(timed)} runs, {sum(timed) / 60:.1f} min in all "
            f"({sum(timed) / len(timed):.0f} s each)."
        )
    per_step: dict[str, list[float]] = {}
    for r in students:
        if r.duration_s is not None and r.steps:
            per_step.setdefault(label(r.regime), []).append(r.duration_s / r.steps)
    if len(per_step) > 1:  # a video step reads three frames and runs a pose network: what a step costs
        cells = ", ".join(f"{n} {1000 * float(np.median(v)):.0f} ms" for n, v in per_step.items())
        lines.append(f"Run time per optimiser step (median over seeds, start-up and scoring in): {cells}.")
    for t in (r for r in runs if is_teacher(r.regime) and r.duration_s is not None):
        name = md_text(t.path.name)
        lines.append(f"Teacher ({name}): {t.duration_s / 60:.1f} min, {t.steps} steps, trained once.")
    return ("\n" + " ".join(lines) + "\n") if lines else ""


def order_and_label(runs: list[Run]) -> list[Run]:
    """Teacher first, then R, T, T+TR, TR; a regime seen twice is told apart by its folder name."""
    runs = sorted(runs, key=lambda r: row_rank(r.regime))
    counts = {r.regime: sum(x.regime == r.regime for x in runs) for r in runs}
    for r in runs:
        name = label(r.regime)
        r.name = f"{name} [{md_text(r.path.name)}]" if counts[r.regime] > 1 else name
    return runs


def protocol_conflicts(runs: list[Run]) -> dict[str, list[tuple[str, Any]]]:
    """Protocol keys on which recorded values differ, with each row's value."""
    conflicts = {}
    for key in PROTOCOL_KEYS:
        seen = {json.dumps(r.protocol[key]) for r in runs if key in r.protocol}
        if len(seen) > 1:
            conflicts[key] = [(r.name, r.protocol.get(key)) for r in runs]
    return conflicts


def figure(path: Path, render: Callable[[], bytes]) -> Path | None:
    """A figure drawn and written atomically, or None with one warning: the tables never depend on a figure
    (an unwritable curve.png, a plotting failure), so they are written whatever happens to it."""
    try:
        return atomic_write_bytes(path, render())
    except Exception as err:  # drawing or writing: either way the figure alone is lost
        log.warning("%s not written (%s); the tables are written without it", path, one_line(err))
        return None


def report(cfg: DictConfig) -> dict[str, Any]:
    """Read the rows, check the protocol, write report.md, report.csv, report.png and report.json."""
    s = report_settings(cfg)
    out = Path(s.out)
    if s.wandb.enabled:  # an online run without a key: one line before anything is read or written
        check_online(s.wandb.offline, s.wandb.init_timeout, "wandb")
    found = shared_teacher(find_runs(list(s.runs)))
    curves = points(found) if len(labelled_counts(found)) > 1 else None
    runs = order_and_label(main_rows(found))
    conflicts = protocol_conflicts(runs)
    if conflicts and not s.allow_mixed:
        key, values = next(iter(conflicts.items()))
        seen = ", ".join(f"{n}: {plain_text(v)}" for n, v in values)
        raise CreamError(
            f"the runs were scored under different protocols ({', '.join(conflicts)} differ; {key}: {seen}); "
            "re-score them with one eval.py protocol, or pass allow_mixed=true to print the protocol per row"
        )
    if not any(r.regime in REGIMES and REGIMES[r.regime].is_teacher for r in runs):
        log.warning("no teacher run among the rows: the table has no baseline row")
    groups = group_by_seed(runs) if seeded(runs) else None
    if groups is not None and conflicts:
        raise CreamError(
            f"runs over seeds must share one protocol ({', '.join(conflicts)} differ); allow_mixed needs one "
            "run per regime"
        )
    table = seed_table(groups, runs[0].protocol) if groups else markdown_table(runs, bool(conflicts))
    table += cost_lines(runs)
    scaled, scaled_json = median_scaled_table(runs, groups is not None)
    table += scaled
    summary: dict[str, Any] = {"median_scaled": scaled_json} if scaled_json else {}
    written = ["report.md", "report.csv"]
    if curves:
        teacher = next((r.metrics["abs_rel"] for r in runs if is_teacher(r.regime)), None)
        curve = figure(out / "curve.png", lambda: curve_png(curves, teacher=teacher))
        said = sentences(curves)
        shown = ", curve.png" if curve else ""
        table += f"\nLabel efficiency (test abs_rel, mean ± std (seeds){shown}):\n\n" + curve_table(curves)
        table += "".join(f"\n- {line}" for line in said) + ("\n" if said else "")
        summary["curve"] = {
            f: [
                {"labelled": p.labelled, "abs_rel": p.values.tolist(), "mean": p.mean, "std": p.std}
                for p in pts
            ]
            for f, pts in curves.items()
        }
        summary["label_efficiency"] = said
        written += ["curve.png"] if curve else []
    title = f"# {s.title}\n\n" if s.title else ""
    atomic_write_bytes(out / "report.md", (title + table).encode())
    atomic_write_bytes(out / "report.csv", csv_table(runs).encode())
    if groups:
        bars = [
            Run(
                name=g.name, regime=g.regime, metrics=g.mean, protocol=g.runs[0].protocol, path=g.runs[0].path
            )
            for g in groups
        ]
        errors = [g.std for g in groups]
        chart = figure(out / "report.png", lambda: encode_png(bar_chart(bars, errors=errors)))
    else:
        chart = figure(out / "report.png", lambda: encode_png(bar_chart(runs)))
    written += ["report.png"] if chart else []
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
    summary.update({"rows": rows, "mixed_protocol": sorted(conflicts)})
    if groups:
        summary["seeds"] = [aggregate_json(g) for g in groups]
    atomic_write_json(out / "report.json", summary)
    written.append("report.json")
    if s.wandb.enabled:
        wandb = s.wandb
        if wandb.group is None:  # the W&B group of the runs' experiment, where they record one
            wandb = dataclasses.replace(wandb, group=next((r.experiment for r in runs if r.experiment), None))
        images = {"chart": chart} if chart else {}
        wandb_log(wandb, out, s.title or "report", "report", groups or runs, images, {}, table)
    print(f"\n{title}{table}\nwritten to {out} ({', '.join(written)})", flush=True)
    return {"rows": rows, "table": table, "out": str(out)}
