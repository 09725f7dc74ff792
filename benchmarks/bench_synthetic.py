"""Frames per second of the synthetic RGB-D renderer, and the time to render the default dataset.

    python benchmarks/bench_synthetic.py --frames 80 --sizes 160x120 320x240 [--full] [--out results.jsonl]

Prints a human-readable line per size and one JSON line (command, machine, figures) on stdout; --out also
appends the JSON line to a file.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace

from cream.data.synthetic import WorldSpec, render_scene
from cream.reporting.ledger import add_ledger_flag, to_ledger


def cpu_name() -> str:
    """platform.processor() is empty on many Linux systems; fall back to /proc/cpuinfo."""
    if platform.processor():
        return platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            return next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "")
    except OSError:
        return ""


def bench_size(width: int, height: int, frames: int, repeats: int) -> dict:
    """Best-of-`repeats` wall time for one `frames`-long scene (best, since the CPU is shared)."""
    spec = WorldSpec(width=width, height=height, frames_per_scene=frames)
    render_scene(replace(spec, frames_per_scene=2), "train", 0)  # warm-up: imports, allocator
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        render_scene(spec, "train", r)
        times.append(time.perf_counter() - start)
    best = min(times)
    return {"size": f"{width}x{height}", "frames": frames, "seconds": best, "fps": frames / best}


def bench_default_dataset() -> dict:
    """Render every scene of the default WorldSpec (what `python train.py` renders on first use)."""
    spec = WorldSpec()
    start = time.perf_counter()
    for split, n in spec.scenes:
        for i in range(n):
            render_scene(spec, split, i)
    seconds = time.perf_counter() - start
    frames = sum(n for _, n in spec.scenes) * spec.frames_per_scene
    return {"frames": frames, "seconds": seconds, "fps": frames / seconds}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=80, help="frames per timed scene")
    parser.add_argument("--repeats", type=int, default=3, help="timed scenes per size (best is kept)")
    parser.add_argument("--sizes", nargs="+", default=["160x120", "320x240"], help="WIDTHxHEIGHT")
    parser.add_argument("--full", action="store_true", help="also time the whole default dataset")
    parser.add_argument("--out", help="append the JSON line to this file")
    add_ledger_flag(parser)
    args = parser.parse_args(argv)
    results = []
    for size in args.sizes:
        w, h = (int(x) for x in size.split("x"))
        res = bench_size(w, h, args.frames, args.repeats)
        results.append(res)
        print(f"{res['size']}: {res['fps']:.1f} frames/s ({res['frames']} frames in {res['seconds']:.2f} s)")
    record = {
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "machine": {"processor": cpu_name(), "machine": platform.machine(), "cpus": os.cpu_count()},
        "results": results,
    }
    if args.full:
        full = bench_default_dataset()
        record["default_dataset"] = full
        print(f"default dataset: {full['frames']} frames at 160x120 in {full['seconds']:.1f} s")
    line = json.dumps(record)
    print(line)
    if args.out:
        with open(args.out, "a") as f:
            f.write(line + "\n")
    to_ledger(args.ledger, record)


if __name__ == "__main__":
    main()
