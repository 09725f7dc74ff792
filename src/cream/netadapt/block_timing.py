"""The latency tables prune.py searches with: what each prunable width of a network costs at each value.

Table I: a non-bottleneck block's cost depends on its channels, kernels, input size and inner width, so
blocks of one shape (the encoder's four 64-channel blocks and the decoder's first) share entries. FastDepth:
each of its 15 widths has its own entry (g<index>_c<channels>_<W>x<H>). On a local backend the entries are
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
from typing import Any

import numpy as np
import torch
from torch import nn

from cream.export.jetson import write_block_bundle
from cream.export.onnx_export import to_onnx_bytes
from cream.io import atomic_write_bytes, atomic_write_json
from cream.models.blocks import NetworkError, NonBottleneck, init_weights
from cream.models.pruning import Prunable, blocks, prune_block
from cream.models.stats import count_macs
from cream.models.student import Student
from cream.netadapt import latency_table
from cream.netadapt.latency_table import (
    GROUP,
    LatencyTable,
    group_key,
    parse_resolution,
    parse_shape,
    shape_key,
)

log = logging.getLogger(__name__)


def block_shapes(net: Prunable, height: int, width: int) -> list[str]:
    """The table key of each entry of `net.widths` for a height x width input (Table I: its block's shape;
    FastDepth: g<index>_c<the paper's width>_<W>x<H> of that tensor)."""
    # widths index -> key; the hooks return None (a value would replace the tensor)
    found: dict[int, str] = {}
    full = net.FULL_WIDTHS  # Table I's channels name a block's shape, a pruned trunk's block's too
    if isinstance(net, Student):
        hooks = [
            b.register_forward_pre_hook(
                lambda m, args, i=i: found.__setitem__(i, shape_key(full[i], m.kernels, *args[0].shape[-2:]))
            )
            for i, b in enumerate(blocks(net))
        ]
        grouped = {Student.INNER + t: net.decoder[2 * t] for t in range(2)}  # what the trunks' deconvs write
    else:
        grouped = {i: producers[0] for i, (producers, _) in enumerate(net.width_groups())}
        hooks = []
    hooks += [
        m.register_forward_hook(
            lambda m, args, y, i=i: found.__setitem__(i, group_key(i, full[i], *y.shape[-2:]))
        )
        for i, m in grouped.items()
    ]
    try:
        with torch.no_grad():
            net.eval()(torch.zeros(1, 3, height, width))
    finally:
        for h in hooks:
            h.remove()
    return [found[i] for i in range(len(net.widths))]


def candidate_widths(current: int, granularity: int) -> list[int]:
    """Widths a block may be pruned to: its current one and the multiples of granularity below it."""
    return sorted({current, *range(granularity, current, granularity)}, reverse=True)


def timed_widths(current: int, granularity: int, points: int) -> list[int]:
    """At most `points` of the widths below `current`, evenly spread from the widest to the narrowest (the
    fit through them is a line, so a 1024-channel tensor needs no 127 timings)."""
    below = candidate_widths(current, granularity)[1:]
    if len(below) <= points:
        return below
    return sorted({below[round(i * (len(below) - 1) / (points - 1))] for i in range(points)}, reverse=True)


def needed(net: Prunable, shapes: list[str], granularity: int) -> dict[str, set[int]]:
    """Every (shape, width) entry a search from `net` can ask of the table, full widths included."""
    out: dict[str, set[int]] = {}
    for shape, full, mid in zip(shapes, type(net).FULL_WIDTHS, net.widths, strict=True):
        out.setdefault(shape, set()).update({full, *candidate_widths(mid, granularity)})
    return out


def width_macs(net: Prunable, index: int, widths: list[int], height: int, width: int) -> dict[int, float]:
    """Multiply-adds of `net` with widths[index] at each of `widths`, less `net`'s own. One width enters a
    network's MACs as a polynomial of degree <= 2 (a block's inner convolutions read and write it), so three
    counted widths give every other exactly."""
    cur = net.widths[index]
    base = count_macs(net, height, width)

    def counted(w: int) -> float:
        return (
            0.0 if w == cur else float(count_macs(prune_block(net, index, cur - w)[0], height, width) - base)
        )

    probes = sorted({cur, max(1, cur // 2), 1})
    if len(probes) < 3 or len(widths) <= 3:
        return {w: counted(w) for w in widths}
    coef = np.polyfit(probes, [counted(w) for w in probes], 2)
    return {w: float(np.polyval(coef, w)) if w != cur else 0.0 for w in widths}


def block_stack(channels: int, kernels: tuple[int, int], mid: int, stack: int) -> nn.Module:
    torch.manual_seed(0)
    chain = nn.Sequential(
        *[NonBottleneck(channels, kernels=kernels, dropout=0.0, mid=mid) for _ in range(stack)]
    )
    init_weights(chain)
    return chain.eval()


def _onnx(chain: nn.Module, channels: int, h: int, w: int, opset: int) -> bytes:
    return to_onnx_bytes(chain, h, w, opset, channels=channels)


def measure_in_network(
    net: Prunable,
    shapes: list[str],
    granularity: int,
    timer: Callable[[Prunable], Callable[[], float]],
    repeats: int,
    resolution: tuple[int, int],
    backend: str,
    device: str = "",
    points: int = 7,
) -> LatencyTable:
    """The table of `net` timed in context: the entry (shape, w) is the whole network's ms with the first
    block of that shape pruned to w (every other block as it is), as `net`'s ms plus the median of `repeats`
    paired differences (candidate, then `net` again), so a slow drift of the machine cancels; the current
    widths' entries are `net`'s own ms. At most `points` widths of each shape are timed; the fitted line
    gives every width on the granularity's grid. timer(net) builds a network on the backend and times it."""
    time_base = timer(net)
    base_runs = [time_base()]
    first: dict[str, int] = {}
    for i, shape in enumerate(shapes):
        first.setdefault(shape, i)
    entries = {s: timed_widths(net.widths[i], granularity, points) for s, i in first.items()}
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
    h, w = resolution
    grid = {s: candidate_widths(net.widths[i], granularity) for s, i in first.items()}
    fitted = {s: fit_deltas(deltas[s], width_macs(net, i, grid[s], h, w)) for s, i in first.items()}
    blocks_ms = {s: {w: base + d for w, d in ds.items()} for s, ds in fitted.items()}
    table = LatencyTable(resolution, base, blocks_ms, device, f"{backend} (in-network, fitted)", 1)
    table.raw = {s: {w: base + d for w, d in ds.items()} for s, ds in deltas.items()}
    table.noise_ms = float(statistics.pstdev(base_runs))
    return table


def block_macs(shape: str, mid: int) -> int:
    """Multiply-adds of one Table I block of this shape at inner width `mid` (its four 1-D convolutions)."""
    c, (k1, k2), h, w = parse_shape(shape)
    return h * w * (k1 * c * mid + k1 * mid * mid + k2 * mid * mid + k2 * mid * c)


def fit_deltas(deltas: dict[int, float], macs: dict[int, float]) -> dict[int, float]:
    """The measured savings of one shape (`deltas`: width -> ms, the current width's 0) as a line through
    the current width in the multiply-adds each width removes (`macs`: width -> MACs less the current's, for
    every width wanted; least squares, slope >= 0): one block's saving is often below the timing noise, while
    its trend over 8-16 widths is not (all blocks at half width measured 28% faster on OpenVINO int8 here)."""
    den = sum(macs[w] ** 2 for w in deltas)
    slope = max(0.0, sum(deltas[w] * macs[w] for w in deltas) / den) if den else 0.0
    return {w: slope * m for w, m in macs.items()}


def check_block_files(net: nn.Module) -> None:
    """The block files are Table I's blocks: a NetworkError for any other network."""
    if not isinstance(net, Student):
        raise NetworkError(
            f"the Jetson block bundle times the Table I student's blocks, not {type(net).__name__}'s widths: "
            "export without latency_table=, and prune it on a local backend (prune.py backend=...)"
        )


def add_block_bundle(
    net: nn.Module, profile: Any, summary: dict[str, Any], granularity: int
) -> dict[str, Any]:
    """After export_all wrote a Jetson bundle: the block files, run_blocks.sh and latency_table.py beside it,
    and export.json again with their names (`blocks`, `block_bundle`)."""
    out = Path(summary["out_dir"])
    labels = [m["label"] for m in summary["models"]]  # W x H
    for label in labels:
        h, w = parse_resolution(label, f"{out / 'export.json'} model label")
        summary.setdefault("blocks", []).extend(
            write_block_files(out, net, h, w, granularity, summary["opset"])
        )
    summary["block_bundle"] = str(write_block_bundle(out, profile, labels, latency_table.__file__))
    atomic_write_json(out / "export.json", summary)
    return summary


def write_block_files(
    folder: Path, net: Student, height: int, width: int, granularity: int, opset: int
) -> list:
    """One ONNX file per table entry (a single block, for trtexec) in folder/blocks; returns their names."""
    check_block_files(net)
    shapes = block_shapes(net, height, width)
    names = []
    for shape, mids in needed(net, shapes, granularity).items():
        if GROUP.match(shape):  # a trunk spans three layers: the device table times the blocks only
            continue
        channels, kernels, h, w = parse_shape(shape)
        for mid in sorted(mids, reverse=True):
            name = f"blocks/{shape}_m{mid}.onnx"
            atomic_write_bytes(
                folder / name, _onnx(block_stack(channels, kernels, mid, 1), channels, h, w, opset)
            )
            names.append(name)
    return names
