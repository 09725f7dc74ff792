"""Rows over seeds: mean ± std per regime, and each transfer regime's per-seed paired difference against R.

Used by report.py when every row records its training seed and some regime has more than one row.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.regimes.table import BASELINE, is_teacher, label, row_rank
from cream.reporting.rows import COLUMNS, Run, protocol_line, table_lines


@dataclass
class Group:
    """One regime's rows over seeds: mean and sample std per metric, and the paired difference against R."""

    regime: str
    name: str
    runs: list[Run]
    mean: dict[str, float]
    std: dict[str, float]
    diff: dict[str, tuple[float, float, int]] | None = None  # key -> (mean, std, seeds better than R)
    pairs: int = 0  # seeds shared with R

    @property
    def seeds(self) -> list[int]:
        return [r.seed for r in self.runs]


def seeded(runs: list[Run]) -> bool:
    """Aggregate over seeds: every row records its seed and some regime has more than one row."""
    regimes = [r.regime for r in runs]
    return all(r.seed is not None for r in runs) and len(set(regimes)) < len(regimes)


def group_by_seed(runs: list[Run]) -> list[Group]:
    """Rows grouped per regime (the paper's order); a (regime, seed) seen twice is refused."""
    by: dict[str, list[Run]] = {}
    for r in runs:
        by.setdefault(r.regime, []).append(r)
    for regime, rows in by.items():
        seen: dict[int, Path] = {}
        for r in rows:
            if r.seed in seen:
                raise CreamError(
                    f"runs: regime {regime} seed {r.seed} appears twice ({seen[r.seed]} and {r.path}); "
                    "pass each seed's run once"
                )
            seen[r.seed] = r.path
    groups = []
    for regime in sorted(by, key=row_rank):
        rows = sorted(by[regime], key=lambda r: r.seed)
        values = {k: np.array([r.metrics[k] for r in rows]) for k in METRIC_KEYS}
        groups.append(
            Group(
                regime,
                label(regime),
                rows,
                {k: float(v.mean()) for k, v in values.items()},
                {k: float(v.std(ddof=1)) if len(v) > 1 else 0.0 for k, v in values.items()},
            )
        )
    base = next((g for g in groups if g.regime == BASELINE), None)
    for g in groups:
        if base is None or g.regime == BASELINE or is_teacher(g.regime):
            continue
        ref = {r.seed: r for r in base.runs}
        pairs = [(r, ref[r.seed]) for r in g.runs if r.seed in ref]
        if not pairs:
            continue
        g.diff, g.pairs = {}, len(pairs)
        for k in METRIC_KEYS:
            d = np.array([a.metrics[k] - b.metrics[k] for a, b in pairs])
            better = int(np.sum(d > 0 if k.startswith("delta") else d < 0))
            g.diff[k] = (float(d.mean()), float(d.std(ddof=1)) if len(d) > 1 else 0.0, better)
    return groups


def _pm(key: str, mean: float, std: float, signed: bool = False) -> str:
    if key.startswith("delta"):
        return f"{100 * mean:{'+' if signed else ''}.1f} ± {100 * std:.1f}%"
    return f"{mean:{'+' if signed else ''}.3f} ± {std:.3f}"


def seed_table(groups: list[Group], proto: dict[str, Any]) -> str:
    """Table II over seeds: mean ± std per regime; bold where the regime beats R on every paired seed;
    then each transfer regime's per-seed paired difference against R."""
    head = ["Method", "seeds", *(name for _, name in COLUMNS)]
    rows = []
    for g in groups:
        cells = [g.name, str(len(g.runs))]
        for key, _ in COLUMNS:
            text = _pm(key, g.mean[key], g.std[key])
            wins = g.diff is not None and g.pairs == len(g.runs) and g.diff[key][2] == g.pairs
            cells.append(f"**{text}**" if wins else text)
        rows.append((g.regime, cells))
    lines = table_lines(head, rows)
    table = "\n".join(lines) + "\n"
    diffs = [g for g in groups if g.diff]
    if diffs:
        table += "\nPaired difference against R (regime − R on the same seed; mean ± std over seeds; "
        table += "better on k of n seeds):\n\n"
        table += "| Method | " + " | ".join(name for _, name in COLUMNS) + " |\n"
        table += "|" + "---|" * (len(COLUMNS) + 1) + "\n"
        for g in diffs:
            cells = [f"{_pm(k, *g.diff[k][:2], signed=True)} ({g.diff[k][2]}/{g.pairs})" for k, _ in COLUMNS]
            table += f"| {g.name} − R | " + " | ".join(cells) + " |\n"
    seeds = sorted({s for g in groups for s in g.seeds})
    table += f"\nProtocol: {protocol_line(proto)}. Seeds: {', '.join(map(str, seeds))}; std is the sample "
    table += "standard deviation over seeds. Bold: better than R on every seed.\n"
    table += "Rel, RMS (m), RMSlog: lower is better; δ^k: % of pixels with max(d/d*, d*/d) < 1.25^k.\n"
    return table


def aggregate_json(g: Group) -> dict[str, Any]:
    out: dict[str, Any] = {"regime": g.regime, "method": g.name, "seeds": g.seeds}
    out["mean"], out["std"] = g.mean, g.std
    if g.diff:
        out["paired_vs_r"] = {
            k: {"mean": m, "std": sd, "better_seeds": b, "pairs": g.pairs} for k, (m, sd, b) in g.diff.items()
        }
    return out
