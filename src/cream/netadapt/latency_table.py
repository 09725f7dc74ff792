#!/usr/bin/env python3
"""Latency tables for prune.py: the milliseconds of each non-bottleneck block shape at each inner width.

Standard library only: the Jetson bundle carries this file (with parse_trtexec.py) and runs it on the device,
where `python3 latency_table.py logs/blocks --resolution 320x240 --out latency_table.csv` turns the trtexec
logs of the bundle's block files into the table prune.py reads with latency_table=<file>. prune.py writes
the same format when it times the blocks on a local backend.

Format (CSV after `# key: value` header lines):

    # cream latency table 1
    # resolution: 320x240          (network input, W x H)
    # device: ...                  (free text)
    # backend: openvino_int8_stream
    # stack: 1                     (blocks chained in each timed file; ms is per block)
    kind,shape,mid,ms
    network,student,0,4.2130       (the network as a whole, at the widths the search starts from)
    block,c64_k3x3_80x60,64,0.2104 (block shape c<channels>_k<k1>x<k2>_<W>x<H> of its input, inner width)
    block,g3_c128_80x60,96,1.9001  (FastDepth: widths[3], paper width 128, a 80x60 tensor; its width)

A block row's ms is the block timed alone (trtexec on the device) or, for a table prune.py times locally,
the whole network with that block pruned to that width: either way a network's latency is predicted as
network_ms + the sum over its blocks of ms(shape, width) - ms(shape, starting width).
Each row's key (the network; a block's shape and width) has one ms: a repeat with the same ms is accepted, one
with another ms is refused, naming both lines.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field

MAGIC = "# cream latency table 1"
HEADER = ["kind", "shape", "mid", "ms"]
SHAPE = re.compile(r"c(\d+)_k(\d+)x(\d+)_(\d+)x(\d+)$")
GROUP = re.compile(r"g(\d+)_c(\d+)_(\d+)x(\d+)$")  # a FastDepth width: g<index>_c<channels>_<W>x<H>
BLOCK_LOG = re.compile(r"time_(c\d+_k\d+x\d+_\d+x\d+)_m(\d+)\.log$")  # the bundle's block timing logs


class TableError(ValueError):
    """A latency table that cannot be used (the message names the file, line and what is wrong)."""


def shape_key(channels: int, kernels: tuple[int, int], height: int, width: int) -> str:
    """c64_k3x3_80x60: a block's channels, kernel pair and input W x H."""
    return f"c{channels}_k{kernels[0]}x{kernels[1]}_{width}x{height}"


def group_key(index: int, channels: int, height: int, width: int) -> str:
    """g3_c128_80x60: entry `index` of a FastDepth's widths, its paper width and the tensor's W x H."""
    return f"g{index}_c{channels}_{width}x{height}"


def parse_shape(key: str) -> tuple[int, tuple[int, int], int, int]:
    """(channels, kernels, height, width) of a shape key."""
    m = SHAPE.match(key)
    if m is None:
        raise TableError(f"block shape {key!r} is not c<channels>_k<k1>x<k2>_<W>x<H>")
    c, k1, k2, w, h = (int(g) for g in m.groups())
    return c, (k1, k2), h, w


@dataclass
class LatencyTable:
    resolution: tuple[int, int]  # network input (H, W)
    network_ms: float
    blocks: dict[str, dict[int, float]] = field(default_factory=dict)  # shape -> {inner width: ms}
    device: str = ""
    backend: str = ""
    stack: int = 1
    source: str = ""  # the file it was read from
    raw: dict[str, dict[int, float]] = field(default_factory=dict)  # measured entries a fit replaced
    noise_ms: float | None = None  # spread (std) of the repeated timings of the whole network

    def ms(self, shape: str, mid: int) -> float:
        try:
            return self.blocks[shape][mid]
        except KeyError:
            have = sorted(self.blocks.get(shape, {}))
            where = f"widths {have}" if have else f"shapes {sorted(self.blocks)}"
            raise TableError(
                f"latency table {self.source or '(measured)'} has no entry for block {shape} at {mid} "
                f"channels (it has {where}): time that shape, or match prune.granularity to the table"
            ) from None

    def predict(self, shapes: list[str], ref: list[int], widths: list[int]) -> float:
        """Predicted ms of the network (its block shapes; network_ms at widths `ref`) at these widths."""
        delta = sum(
            self.ms(s, w) - self.ms(s, r) for s, r, w in zip(shapes, ref, widths, strict=True) if w != r
        )  # a width the search never changed needs no entry (a device table may time the blocks only)
        return self.network_ms + delta

    def to_text(self) -> str:
        buf = io.StringIO()
        h, w = self.resolution
        for line in (
            MAGIC,
            f"# resolution: {w}x{h}",
            f"# device: {self.device}",
            f"# backend: {self.backend}",
            f"# stack: {self.stack}",
        ):
            buf.write(line.replace("\n", " ") + "\n")
        out = csv.writer(buf, lineterminator="\n")
        out.writerow(HEADER)
        out.writerow(["network", "student", 0, f"{self.network_ms:.5f}"])
        for shape in sorted(self.blocks):
            for mid in sorted(self.blocks[shape], reverse=True):
                out.writerow(["block", shape, mid, f"{self.blocks[shape][mid]:.5f}"])
        return buf.getvalue()


def parse_resolution(text: str, where: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)x(\d+)\s*", text)
    if m is None:
        raise TableError(f"{where}: resolution {text.strip()!r} is not <W>x<H> (e.g. 320x240)")
    return int(m.group(2)), int(m.group(1))


def read_table(path: str) -> LatencyTable:
    """The table in `path`; a TableError naming the file and line for anything it cannot use."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise TableError(f"latency table {path}: cannot read it ({err})") from None
    if not lines or lines[0].strip() != MAGIC:
        raise TableError(f"latency table {path}: line 1 must be '{MAGIC}' (write it with latency_table.py)")
    meta: dict[str, str] = {}
    rows_at = 1
    while rows_at < len(lines) and lines[rows_at].startswith("#"):
        key, _, value = lines[rows_at][1:].partition(":")
        meta[key.strip()] = value.strip()
        rows_at += 1
    if "resolution" not in meta:
        raise TableError(f"latency table {path}: no '# resolution: <W>x<H>' header line")
    reader = csv.reader(lines[rows_at:])
    header = next(reader, None)
    if header != HEADER:
        raise TableError(f"latency table {path}: line {rows_at + 1} must be {','.join(HEADER)}, got {header}")
    network_ms, blocks = None, {}
    seen: dict[tuple, tuple[int, float]] = {}  # row key -> (line, ms): a key twice must agree
    for n, row in enumerate(reader, start=rows_at + 2):
        where = f"latency table {path} line {n}"
        if not row:
            continue
        if len(row) != 4:
            raise TableError(f"{where}: expected 4 fields ({','.join(HEADER)}), got {len(row)}")
        kind, shape, mid, ms = row
        try:
            mid_i, ms_f = int(mid), float(ms)
        except ValueError:
            raise TableError(
                f"{where}: mid must be an integer and ms a number, got {mid!r}, {ms!r}"
            ) from None
        if not 0 < ms_f < 1e9:  # NaN, inf and 1e308 would reach pareto.json as NaN / Infinity
            raise TableError(f"{where}: ms must be a positive, finite number of milliseconds, got {ms}")
        key = ("network",) if kind == "network" else (kind, shape, mid_i)
        if key in seen and seen[key][1] != ms_f:  # the same row twice (a file appended twice) is harmless
            first, what = seen[key][0], "network" if kind == "network" else f"{shape} at {mid_i} channels"
            raise TableError(
                f"latency table {path} lines {first} and {n}: {what} is timed twice with different ms "
                f"({seen[key][1]:g} and {ms_f:g}); keep one of the two rows"
            )
        seen.setdefault(key, (n, ms_f))
        if kind == "network":
            network_ms = ms_f
        elif kind == "block":
            if not (SHAPE.match(shape) or GROUP.match(shape)):
                raise TableError(
                    f"{where}: block shape {shape!r} is not c<channels>_k<k1>x<k2>_<W>x<H> (a Table I block) "
                    "or g<index>_c<channels>_<W>x<H> (a FastDepth width)"
                )
            blocks.setdefault(shape, {})[mid_i] = ms_f
        else:
            raise TableError(f"{where}: kind must be network or block, got {kind!r}")
    if network_ms is None:
        raise TableError(f"latency table {path}: no 'network' row (the unpruned network's ms)")
    try:
        stack = int(meta.get("stack", "1"))
    except ValueError:
        raise TableError(f"latency table {path}: '# stack:' must be an integer") from None
    return LatencyTable(
        parse_resolution(meta["resolution"], f"latency table {path}"),
        network_ms,
        blocks,
        meta.get("device", ""),
        meta.get("backend", ""),
        stack,
        str(path),
    )


def write_table(path: str, table: LatencyTable) -> None:
    """Write atomically: a temporary file beside `path`, renamed over it."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".latency_table.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(table.to_text())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _compute_ms(log_path: str) -> float:
    """Mean GPU compute ms (else mean latency) of one trtexec timing log, read as parse_trtexec.py does."""
    try:
        from parse_trtexec import SUMMARY  # on the device, beside this file
    except ImportError:
        from cream.export.trtexec_log import SUMMARY
    with open(log_path, errors="replace") as f:
        found = {m.group(1): float(m.group(4)) for m in SUMMARY.finditer(f.read())}
    if not found:
        raise TableError(f"{log_path}: no 'GPU Compute Time: min = ...' line (did trtexec fail? see its end)")
    return found.get("GPU Compute Time", found.get("Latency"))


def from_trtexec_logs(log_dir: str, resolution: str, device: str, network_log: str | None) -> LatencyTable:
    """The table of the bundle's block timing logs (time_<shape>_m<mid>.log, one block per file)."""
    table = LatencyTable(parse_resolution(resolution, "--resolution"), 0.0, device=device, backend="trtexec")
    for name in sorted(os.listdir(log_dir)):
        m = BLOCK_LOG.search(name)
        if m:
            table.blocks.setdefault(m.group(1), {})[int(m.group(2))] = _compute_ms(
                os.path.join(log_dir, name)
            )
    if not table.blocks:
        raise TableError(f"{log_dir}: no block timing logs (time_<shape>_m<mid>.log); did run_blocks.sh run?")
    if network_log is None:
        raise TableError("--network <time_<W>x<H>_<precision>.log of the whole student> is required")
    table.network_ms = _compute_ms(network_log)
    return table


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="trtexec block logs -> a prune.py latency table")
    p.add_argument("log_dir")
    p.add_argument("--resolution", required=True, help="network input W x H, e.g. 320x240")
    p.add_argument("--network", help="the whole student's trtexec timing log at that resolution")
    p.add_argument("--device", default="")
    p.add_argument("--out", default="latency_table.csv")
    args = p.parse_args(argv)
    try:
        table = from_trtexec_logs(args.log_dir, args.resolution, args.device, args.network)
    except (TableError, ValueError, KeyError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    write_table(args.out, table)
    print(
        f"{args.out}: {sum(len(v) for v in table.blocks.values())} block entries, network "
        f"{table.network_ms:.3f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
