"""Timing the student's non-bottleneck blocks one shape at a time: the latency tables prune.py searches with.

A block's cost depends on its channels, kernels, input size and inner width only, so blocks of the same shape
(the encoder's four 64-channel blocks and the decoder's first share one) share table entries. Locally each
entry is a chain of `stack` identical blocks exported to ONNX, built on the backend and timed as bench.py
times the network (batch 1; ms per block = ms / stack, so a call's fixed overhead is spread); for a device
cream cannot reach, write_block_files puts one ONNX per entry in the export bundle for trtexec.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

from cream.export.backends import make_backend
from cream.export.latency_table import LatencyTable, parse_shape, shape_key
from cream.export.onnx_export import to_onnx_bytes
from cream.export.timing import time_backend
from cream.io import atomic_write_bytes
from cream.models.blocks import NonBottleneck, init_weights
from cream.models.pruning import blocks
from cream.models.student import Student

log = logging.getLogger(__name__)


def block_shapes(net: Student, height: int, width: int) -> list[str]:
    """The shape key of each of the 9 blocks (Student.widths order) for a height x width input."""
    found: list[str] = []
    hooks = [
        b.register_forward_pre_hook(
            lambda m, args: found.append(shape_key(m.bn2.num_features, m.kernels, *args[0].shape[-2:]))
        )
        for b in blocks(net)
    ]
    try:
        with torch.no_grad():
            net.eval()(torch.zeros(1, 3, height, width))
    finally:
        for h in hooks:
            h.remove()
    return found


def candidate_widths(current: int, granularity: int) -> list[int]:
    """Widths a block may be pruned to: its current one and the multiples of granularity below it."""
    return sorted({current, *range(granularity, current, granularity)}, reverse=True)


def needed(net: Student, shapes: list[str], granularity: int) -> dict[str, set[int]]:
    """Every (shape, width) entry a search from `net` can ask of the table, full widths included."""
    out: dict[str, set[int]] = {}
    for shape, block, mid in zip(shapes, blocks(net), net.widths, strict=True):
        out.setdefault(shape, set()).update({block.bn2.num_features, *candidate_widths(mid, granularity)})
    return out


def block_stack(channels: int, kernels: tuple[int, int], mid: int, stack: int) -> nn.Module:
    torch.manual_seed(0)
    chain = nn.Sequential(*[NonBottleneck(channels, kernels, 0.0, mid) for _ in range(stack)])
    init_weights(chain)
    return chain.eval()


def _onnx(chain: nn.Module, channels: int, h: int, w: int, opset: int) -> bytes:
    return to_onnx_bytes(chain, h, w, opset, channels=channels)


def time_block(backend: str, shape: str, mid: int, stack: int, threads: int, warmup: int, runs: int) -> float:
    """Median ms of one block of this shape and inner width on the backend (a chain of `stack`, divided)."""
    channels, kernels, h, w = parse_shape(shape)
    chain = block_stack(channels, kernels, mid, stack)
    x = np.random.default_rng(0).standard_normal((1, channels, h, w)).astype(np.float32)
    calib = np.maximum(np.random.default_rng(1).standard_normal((8, channels, h, w)), 0).astype(np.float32)
    with tempfile.TemporaryDirectory(prefix="cream_block_") as tmp:
        path = Path(tmp) / "block.onnx"
        path.write_bytes(_onnx(chain, channels, h, w, 17))
        be = make_backend(backend, chain, path, threads, calib)
        if be.run is None:
            raise RuntimeError(be.note)
        return float(np.median(time_backend(be, x, warmup, runs))) / stack


def measure_table(
    net: Student,
    backend: str,
    height: int,
    width: int,
    network_ms: float,
    granularity: int,
    stack: int = 4,
    threads: int = 0,
    warmup: int = 10,
    runs: int = 50,
    device: str = "",
) -> LatencyTable:
    """Time every entry a search from `net` at height x width may need, on `backend`."""
    shapes = block_shapes(net, height, width)
    table = LatencyTable((height, width), network_ms, device=device, backend=backend, stack=stack)
    todo = needed(net, shapes, granularity)
    log.info("timing %d block entries on %s", sum(len(v) for v in todo.values()), backend)
    for shape, mids in todo.items():
        table.blocks[shape] = {m: time_block(backend, shape, m, stack, threads, warmup, runs) for m in mids}
    return table


def write_block_files(
    folder: Path, net: Student, height: int, width: int, granularity: int, opset: int
) -> list:
    """One ONNX file per table entry (a single block, for trtexec) in folder/blocks; returns their names."""
    shapes = block_shapes(net, height, width)
    names = []
    for shape, mids in needed(net, shapes, granularity).items():
        channels, kernels, h, w = parse_shape(shape)
        for mid in sorted(mids, reverse=True):
            name = f"blocks/{shape}_m{mid}.onnx"
            atomic_write_bytes(
                folder / name, _onnx(block_stack(channels, kernels, mid, 1), channels, h, w, opset)
            )
            names.append(name)
    return names
