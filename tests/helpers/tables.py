"""Latency tables written by hand for prune.py's tests: every block entry a search may need."""

from __future__ import annotations

from pathlib import Path

from cream.models.student import Student
from cream.netadapt.block_timing import block_shapes, needed
from cream.netadapt.latency_table import LatencyTable, write_table


def linear_table(path: Path, network_ms: float = 2.0, per_channel: float = 0.01, res=(48, 64)) -> Path:
    """Every block entry a search may need, each costing per_channel x its inner width."""
    net = Student()
    todo = needed(net, block_shapes(net, *res), 1)
    table = LatencyTable(res, network_ms, {s: {m: per_channel * m for m in mids} for s, mids in todo.items()})
    table.device, table.backend = "recorded", "test"
    write_table(str(path), table)
    return path
