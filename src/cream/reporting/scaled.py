"""The report's second table: the students' scores median-scaled per image (metrics.json
test_median_scaled, eval.py's median_scaled), the way self-supervised depth without a metric scale is
reported, beside the metric table."""

from __future__ import annotations

import dataclasses
from typing import Any

from cream.regime_table import is_teacher
from cream.reporting.rows import Run
from cream.reporting.seeds import aggregate_json, group_by_seed, seed_table
from cream.reporting.tables import markdown_table


def median_scaled_rows(runs: list[Run]) -> list[Run] | None:
    """The rows again with their per-image median-scaled scores (metrics.json test_median_scaled, eval.py's
    median_scaled), where every student records them; None otherwise."""
    students = [r for r in runs if not is_teacher(r.regime)]
    if not students or any(r.median_scaled is None for r in students):
        return None
    return [dataclasses.replace(r, metrics=r.median_scaled) for r in students]


def median_scaled_table(runs: list[Run], seeds: bool) -> tuple[str, dict[str, Any]]:
    """The students' table median-scaled per image (pred x median(gt) / median(pred)), as the
    self-supervised literature reports depth without a metric scale; the metric table's layout, intervals."""
    rows = median_scaled_rows(runs)
    if rows is None:
        return "", {}
    groups = group_by_seed(rows) if seeds else None
    proto = {**rows[0].protocol, "median_scaling": True}
    head = (
        "\nMedian-scaled per image (each prediction times median(gt) / median(pred) before scoring, as the "
    )
    head += "self-supervised literature reports; the metric table above is the deployed network's depth):\n\n"
    body = seed_table(groups, proto) if groups else markdown_table(rows, False)
    data = {"seeds": [aggregate_json(g) for g in groups]} if groups else {}
    data["rows"] = [{"method": r.name, "regime": r.regime, "seed": r.seed, **r.metrics} for r in rows]
    return head + body, data
