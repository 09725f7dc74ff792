"""The latency tables prune.py searches with: what each non-bottleneck block shape costs at each inner width.

A block's cost depends on its channels, kernels, input size and inner width, so blocks of one shape (the
encoder's four 64-channel blocks and the decoder's first) share entries. On a local backend the entries are
timed in the network (measure_in_network: the whole network with one block pruned, as bench.py times it):
blocks timed alone on OpenVINO int8 were dominated by each call's overhead and by kernel-shape effects
(a 64-channel 160x120 block alone took 5.0 ms, the whole network 6.2 ms), so their sum predicted nothing.
For a device cream cannot reach, write_block_files puts one ONNX per entry (one block) in the export bundle,
which trtexec times on the device (run_blocks.sh; GPU compute time of a lone block).
"""

from __future__ import annotations

import logging
import statistics
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from cream.export.latency_table import LatencyTable, parse_shape, shape_key
from cream.export.onnx_export import to_onnx_bytes
from cream.io import atomic_write_bytes
from cream.models.blocks import NonBottleneck, init_weights
from cream.models.pruning import blocks, prune_block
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


def measure_in_network(
    net: Student,
    shapes: list[str],
    granularity: int,
    timer: Callable[[Student], Callable[[], float]],
    repeats: int,
    resolution: tuple[int, int],
    backend: str,
    device: str = "",
) -> LatencyTable:
    """The table of `net` timed in context: the entry (shape, w) is the whole network's ms with the first
    block of that shape pruned to w (every other block as it is), as `net`'s ms plus the median of `repeats`
    paired differences (candidate, then `net` again), so a slow drift of the machine cancels; the current
    widths' entries are `net`'s own ms. timer(net) builds a network on the backend and returns its timing."""
    time_base = timer(net)
    base_runs = [time_base()]
    first: dict[str, int] = {}
    for i, shape in enumerate(shapes):
        first.setdefault(shape, i)
    entries = {s: candidate_widths(net.widths[i], granularity)[1:] for s, i in first.items()}
    log.info(
        "timing %d pruned networks on %s for the latency table", sum(map(len, entries.values())), backend
    )
    deltas: dict[str, dict[int, float]] = {}
    for shape, widths in entries.items():
        i, mid = first[shape], net.widths[first[shape]]
        deltas[shape] = {mid: 0.0}
        for w in widths:
            time_candidate = timer(prune_block(net, i, mid - w)[0])
            pairs = []
            for _ in range(repeats):
                pairs.append(time_candidate())
                base_runs.append(time_base())
                pairs[-1] -= base_runs[-1]
            deltas[shape][w] = float(statistics.median(pairs))
    base = float(statistics.median(base_runs))
    fitted = {s: fit_deltas(s, ds, net.widths[first[s]]) for s, ds in deltas.items()}
    blocks_ms = {s: {w: base + d for w, d in ds.items()} for s, ds in fitted.items()}
    table = LatencyTable(resolution, base, blocks_ms, device, f"{backend} (in-network, fitted)", 1)
    table.raw = {s: {w: base + d for w, d in ds.items()} for s, ds in deltas.items()}
    table.noise_ms = float(statistics.pstdev(base_runs))
    return table


def block_macs(shape: str, mid: int) -> int:
    """Multiply-adds of one block of this shape at inner width `mid` (its four 1-D convolutions)."""
    c, (k1, k2), h, w = parse_shape(shape)
    return h * w * (k1 * c * mid + k1 * mid * mid + k2 * mid * mid + k2 * mid * c)


def fit_deltas(shape: str, deltas: dict[int, float], mid: int) -> dict[int, float]:
    """The measured savings of one shape as a line in the block's multiply-adds through its current width
    (least squares, slope >= 0): one block's saving is often below the timing noise, while its trend over
    8-16 widths is not (all blocks at half width measured 28% faster on OpenVINO int8 here)."""
    dm = {w: block_macs(shape, w) - block_macs(shape, mid) for w in deltas}
    den = sum(m * m for m in dm.values())
    slope = max(0.0, sum(deltas[w] * m for w, m in dm.items()) / den) if den else 0.0
    return {w: slope * m for w, m in dm.items()}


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
