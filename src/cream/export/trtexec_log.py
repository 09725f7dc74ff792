#!/usr/bin/env python3
"""Turn trtexec timing logs into Table V (mean, min, max fps) as Markdown and JSON.

Standard library only: the Jetson bundle carries this file and runs it on the device.
Logs are named time_<W>x<H>_<precision>.log (with optional time_<W>x<H>_<precision>.times.json written by
trtexec --exportTimes). fps per run comes from the per-inference times of the --exportTimes JSON when present,
otherwise from trtexec's latency summary (min/max/mean only); the table says which. mean fps = 1000 / mean
latency, min fps = 1000 / max latency, max fps = 1000 / min latency.

Usage: python3 parse_trtexec.py LOG_DIR [--out PREFIX]   (writes PREFIX.md and PREFIX.json)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile

NAME = re.compile(r"time_(\d+)x(\d+)_([A-Za-z0-9\-]+)\.log$")
NUM = r"([0-9.eE+\-]+)"
SUMMARY = re.compile(
    rf"(?<!H2D )(?<!D2H )\b(Latency|GPU Compute Time): min = {NUM} ms, max = {NUM} ms, mean = {NUM} ms"
)
THROUGHPUT = re.compile(rf"Throughput: {NUM} qps")
TRT_VERSION = re.compile(r"TensorRT version: ([0-9.]+)")
TRT_CODE = re.compile(r"\[TensorRT v(\d+)\]")  # 8201 = 8.2.1, 100300 = 10.3.0
UNCALIBRATED = "int8-uncalibrated"  # precision label of --int8 runs without a calibration: speed only


class LogError(ValueError):
    """A log that holds no trtexec performance summary (the run failed or was cut short)."""


def _fps(ms: list[float]) -> dict[str, float]:
    mean = sum(ms) / len(ms)
    return {"mean": 1000.0 / mean, "min": 1000.0 / max(ms), "max": 1000.0 / min(ms)}


def _times(path: str) -> tuple[list[float], list[float]] | None:
    """(latency ms, compute ms) per inference from an --exportTimes JSON, or None when absent/unreadable."""
    if not os.path.isfile(path):
        return None
    try:
        with open(path) as f:
            runs = json.load(f)
        lat = [float(r.get("latencyMs", r.get("computeMs"))) for r in runs]
        comp = [float(r.get("computeMs", r.get("latencyMs"))) for r in runs]
    except (ValueError, TypeError, AttributeError):
        return None
    return (lat, comp) if lat else None


def parse_log(path: str) -> dict:
    """One Table V entry from a trtexec log (and its .times.json beside it)."""
    m = NAME.search(os.path.basename(path))
    if m is None:
        raise LogError(f"{path}: name must be time_<W>x<H>_<precision>.log")
    width, height, precision = int(m.group(1)), int(m.group(2)), m.group(3)
    with open(path, errors="replace") as f:
        text = f.read()
    summary = {s.group(1): [float(s.group(i)) for i in (2, 3, 4)] for s in SUMMARY.finditer(text)}
    if "Latency" not in summary:
        raise LogError(f"{path}: no 'Latency: min = ... ms' line (did trtexec fail? see the log's end)")
    version = TRT_VERSION.search(text) or TRT_CODE.search(text)
    tp = THROUGHPUT.search(text)
    entry = {
        "resolution": f"{width}x{height}",
        "height": height,
        "width": width,
        "precision": precision,
        "calibrated": precision != UNCALIBRATED,
        "tensorrt": version.group(1) if version else None,
        "throughput_qps": float(tp.group(1)) if tp else None,
        "latency_ms": dict(zip(("min", "max", "mean"), summary["Latency"], strict=True)),
        "log": os.path.basename(path),
    }
    if "GPU Compute Time" in summary:
        entry["gpu_compute_ms"] = dict(zip(("min", "max", "mean"), summary["GPU Compute Time"], strict=True))
    times = _times(path[: -len(".log")] + ".times.json")
    if times is not None:
        entry.update(fps=_fps(times[0]), runs=len(times[0]), source="exportTimes per-inference latency")
        entry["compute_fps"] = _fps(times[1])
    else:
        lo, hi, mean = summary["Latency"]
        entry["fps"] = {"mean": 1000.0 / mean, "min": 1000.0 / hi, "max": 1000.0 / lo}
        entry.update(runs=None, source="latency summary (min/max/mean)")
    return entry


def parse_dir(log_dir: str) -> dict:
    entries, errors = [], []
    for name in sorted(os.listdir(log_dir)):
        if NAME.search(name):
            try:
                entries.append(parse_log(os.path.join(log_dir, name)))
            except LogError as err:
                errors.append(str(err))
    device = {}
    device_file = os.path.join(log_dir, "device.json")
    if os.path.isfile(device_file):
        with open(device_file) as f:
            device = json.load(f)
    entries.sort(key=lambda e: (-e["height"] * e["width"], e["precision"]))
    return {"device": device, "entries": entries, "errors": errors}


def to_markdown(table: dict) -> str:
    dev = table["device"]
    head = ", ".join(f"{k}: {v}" for k, v in dev.items() if v) or "device not recorded"
    lines = [
        "# Table V: student fps, mean (min, max)",
        "",
        head,
        "",
        "| resolution | precision | fps mean (min, max) | latency ms mean | GPU compute ms mean | runs "
        "| source |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in table["entries"]:
        f = e["fps"]
        label = e["precision"] + ("" if e["calibrated"] else " (timing only: random scales, no calibration)")
        comp = e.get("gpu_compute_ms", {}).get("mean")
        lines.append(
            f"| {e['resolution']} | {label} | {f['mean']:.2f} ({f['min']:.2f}, {f['max']:.2f}) "
            f"| {e['latency_ms']['mean']:.3f} | {'-' if comp is None else f'{comp:.3f}'} "
            f"| {e['runs'] or '-'} | {e['source']} |"
        )
    lines += [f"- failed: {err}" for err in table["errors"]]
    return "\n".join(lines) + "\n"


def _write(path: str, text: str) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-")
    mask = os.umask(0o022)  # mkstemp's 0600 would survive the rename: give the mode a plain write gives
    os.umask(mask)
    os.fchmod(fd, 0o666 & ~mask)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log_dir")
    ap.add_argument("--out", default=None, help="output prefix (default: LOG_DIR/table_v)")
    args = ap.parse_args(argv)
    if not os.path.isdir(args.log_dir):
        print(f"error: log folder not found: {args.log_dir}", file=sys.stderr)
        return 2
    table = parse_dir(args.log_dir)
    if not table["entries"]:
        print(f"error: no readable time_<W>x<H>_<precision>.log in {args.log_dir}", file=sys.stderr)
        return 2
    prefix = args.out or os.path.join(args.log_dir, "table_v")
    _write(prefix + ".json", json.dumps(table, indent=2) + "\n")
    md = to_markdown(table)
    _write(prefix + ".md", md)
    print(md, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
