"""Rows over seeds: mean ± std per regime, and each transfer regime's paired difference against R (its 95 %
interval, seeds won, Wilcoxon p with Holm's correction: cream.reporting.paired).

Used by report.py when every row records its training seed and some regime has more than one row.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.regime_table import BASELINE, is_teacher, label, row_rank
from cream.reporting.paired import CONFIDENCE, Paired, holm, paired
from cream.reporting.rows import COLUMNS, Run, cell, protocol_md, table_lines


@dataclass(kw_only=True)
class Group:
    """One regime's rows over seeds: mean and sample std per metric, and the paired difference against R."""

    regime: str
    name: str
    runs: list[Run]
    mean: dict[str, float]
    std: dict[str, float | None]  # None for one run: one value has no spread
    diff: dict[str, Paired] | None = None  # metric -> the paired difference against R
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
                regime=regime,
                name=label(regime),
                runs=rows,
                mean={k: float(v.mean()) for k, v in values.items()},
                std={k: float(v.std(ddof=1)) if len(v) > 1 else None for k, v in values.items()},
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
            g.diff[k] = paired(d, higher_is_better=k.startswith("delta"))
    compared = [g for g in groups if g.diff]
    for k in METRIC_KEYS:  # Holm across the regimes compared with R, per metric
        for g, p in zip(compared, holm([g.diff[k].p for g in compared]), strict=True):
            g.diff[k] = replace(g.diff[k], p_holm=p)
    return groups


def wins(diff: Paired, key: str) -> bool:
    """The paired interval excludes zero on the better side."""
    return diff.excludes_zero and ((diff.lo > 0) == key.startswith("delta"))


def _pm(key: str, mean: float, std: float) -> str:
    if key.startswith("delta"):
        return f"{100 * mean:.1f} ± {100 * std:.1f}%"
    return f"{mean:.3f} ± {std:.3f}"


def seed_table(groups: list[Group], proto: dict[str, Any]) -> str:
    """Table II over seeds: mean ± std per regime, bold where the paired 95 % interval against R excludes zero
    in the regime's favour (a dagger where it does against it); then each regime's paired difference."""
    head = ["Method", "seeds", *(name for _, name in COLUMNS)]
    rows = []
    for g in groups:
        cells = [g.name, str(len(g.runs))]
        for key, _ in COLUMNS:
            # a row of one run (a teacher trained once for every seed): its value, no spread
            std = g.std[key]
            text = _pm(key, g.mean[key], std) if std is not None else cell(key, g.mean[key])
            d = g.diff[key] if g.diff else None
            if d is not None and d.excludes_zero:
                text = f"**{text}**" if wins(d, key) else f"{text} †"
            cells.append(text)
        rows.append((g.regime, cells))
    lines = table_lines(head, rows)
    table = "\n".join(lines) + "\n"
    diffs = [g for g in groups if g.diff]
    if diffs:
        pct = f"{100 * CONFIDENCE:.0f} %"
        table += f"\nPaired difference against R (regime − R on the same seed): mean [{pct} t interval], "
        table += "seeds better / pairs, Wilcoxon signed-rank p (Holm-adjusted across the regimes):\n\n"
        table += "| Method | " + " | ".join(name for _, name in COLUMNS) + " |\n"
        table += "|" + "---|" * (len(COLUMNS) + 1) + "\n"
        for g in diffs:
            cells = [_diff_cell(k, g.diff[k]) for k, _ in COLUMNS]
            table += f"| {g.name} − R | " + " | ".join(cells) + " |\n"
    seeds = sorted({s for g in groups for s in g.seeds})
    table += f"\nProtocol: {protocol_md(proto)}. Seeds: {', '.join(map(str, seeds))}; std is the sample "
    table += (
        "standard deviation over seeds. Bold: the paired interval against R excludes zero in the regime's "
    )
    table += "favour; †: against it. With n seeds the exact two-sided Wilcoxon p is at least 2/2^n.\n"
    table += "Rel, RMS (m), RMSlog: lower is better; δ^k: % of pixels with max(d/d*, d*/d) < 1.25^k.\n"
    return table


def _diff_cell(key: str, d: Paired) -> str:
    scale, fmt = (100, "+.1f") if key.startswith("delta") else (1, "+.3f")
    cell = f"{scale * d.mean:{fmt}} [{scale * d.lo:{fmt}}, {scale * d.hi:{fmt}}] {d.better}/{d.n}"
    cell += f", p {d.p:.3g} ({d.p_holm:.3g})"
    return f"**{cell}**" if wins(d, key) else cell


def aggregate_json(g: Group) -> dict[str, Any]:
    out: dict[str, Any] = {"regime": g.regime, "method": g.name, "seeds": g.seeds}
    out["mean"], out["std"] = g.mean, g.std
    if g.diff:
        out["paired_vs_r"] = {
            k: {
                "mean": d.mean,
                "std": d.std if d.n > 1 else None,  # one pair: no spread, no interval (null, not 0)
                "ci95": [d.lo, d.hi],
                "better_seeds": d.better,
                "pairs": d.n,
                "wilcoxon_p": d.p,
                "wilcoxon_p_holm": d.p_holm,
            }
            for k, d in g.diff.items()
        }
    return out
