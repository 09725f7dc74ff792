"""Statistics over paired seeds: the mean paired difference with its 95 % t interval, seeds won, a Wilcoxon
signed-rank p and Holm's correction across the comparisons of one metric.

With n seeds the exact two-sided Wilcoxon p is never below 2 / 2**n (0.0625 for 5 seeds), so at 5 seeds the
interval, not the test, is what can carry a claim; both are reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


@dataclass(frozen=True, kw_only=True)
class Paired:
    """A regime minus the baseline on the same seeds, for one metric."""

    mean: float
    std: float
    lo: float  # the 95 % t interval of the mean difference
    hi: float
    better: int  # seeds on which the regime beats the baseline
    n: int
    p: float  # Wilcoxon signed-rank, two-sided, exact (1.0 when every difference is zero)
    p_holm: float = float("nan")  # Holm-adjusted across the regimes compared on this metric

    @property
    def excludes_zero(self) -> bool:
        return self.n > 1 and (self.lo > 0 or self.hi < 0)


def paired(diffs: np.ndarray, higher_is_better: bool) -> Paired:
    d = np.asarray(diffs, dtype=float)
    n = len(d)
    mean = float(d.mean())
    std = float(d.std(ddof=1)) if n > 1 else 0.0
    if n > 1:
        half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * std / np.sqrt(n)
    else:
        half = float("inf")
    better = int(np.sum(d > 0 if higher_is_better else d < 0))
    return Paired(
        mean=mean, std=std, lo=float(mean - half), hi=float(mean + half), better=better, n=n, p=wilcoxon_p(d)
    )


def wilcoxon_p(d: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p; zero differences dropped (Wilcoxon's rule); 1.0 if none is left."""
    d = np.asarray(d, dtype=float)
    d = d[d != 0]
    if len(d) == 0:
        return 1.0
    method = "exact" if len(d) <= 25 else "auto"
    return float(stats.wilcoxon(d, alternative="two-sided", method=method).pvalue)


def holm(pvalues: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p values, in the input's order (monotone, capped at 1)."""
    m = len(pvalues)
    order = np.argsort(pvalues, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted.tolist()
