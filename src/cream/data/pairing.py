"""Pairing two streams of timestamps: TUM's association rule, shared by TUM folders and bags."""

from __future__ import annotations

import numpy as np


def associate(a: np.ndarray, b: np.ndarray, max_dt: float) -> list[tuple[int, int]]:
    """Greedy one-to-one pairing by nearest timestamps (TUM's associate.py): all pairs closer than max_dt,
    closest first, each timestamp used once. Returned in the order of `a`."""
    cands = []
    for i, t in enumerate(a):
        lo, hi = np.searchsorted(b, t - max_dt), np.searchsorted(b, t + max_dt, side="right")
        cands += [(abs(t - b[j]), i, j) for j in range(lo, hi) if abs(t - b[j]) < max_dt]
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in sorted(cands):
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)
