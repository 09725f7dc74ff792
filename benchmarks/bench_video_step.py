"""What an optimiser step of each regime costs at experiment=few_labels' resolution (64x48, batch 12): a
video step reads three frames and runs the pose network, video_kd's also the teacher's cached depth.

    python benchmarks/bench_video_step.py [--regimes r video video_kd] [--steps 10 40] [--out step.json]

Each regime trains twice, through `python train.py experiment=few_labels regime=<r> seed=0` with
steps_per_epoch at the two --steps values (4 epochs each); the difference of the two runs' wall times over the
difference of their steps is the time of one step, with start-up, the world, the teacher, validation and
scoring cancelled out. Run it on an idle machine (it prints the CPU and the threads torch uses); the first
kd-like regime trains the few-labels teacher if its file is missing (outside the timing: a warm-up run).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cream import device
from cream.reporting.ledger import add_ledger_flag, to_ledger

ROOT = Path(__file__).resolve().parents[1]


def run(regime: str, steps: int, out: Path) -> float:
    """Wall seconds of one training run."""
    cmd = [sys.executable, "train.py", "experiment=few_labels", f"regime={regime}", "seed=0"]
    cmd += [f"steps_per_epoch={steps}", "logger=none", f"hydra.run.dir={out}"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    took = time.perf_counter() - start
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return took


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--regimes", nargs="+", default=["r", "video", "video_kd"])
    ap.add_argument("--steps", nargs=2, type=int, default=(10, 40), metavar=("FEW", "MANY"))
    ap.add_argument("--out", type=Path, default=None)
    add_ledger_flag(ap)
    args = ap.parse_args()
    few, many = args.steps
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for regime in args.regimes:
            run(regime, few, Path(tmp) / f"{regime}-warm")  # the world, the teacher and its cache, once
            a = run(regime, few, Path(tmp) / f"{regime}-{few}")
            b = run(regime, many, Path(tmp) / f"{regime}-{many}")
            ms = 1000 * (b - a) / (4 * (many - few))
            rows.append({"regime": regime, "ms_per_step": round(ms, 1), "wall_s": [round(a, 1), round(b, 1)]})
            runs = f"runs of {4 * few} and {4 * many} steps: {a:.1f} s, {b:.1f} s"
            print(f"{regime:10s} {ms:7.1f} ms per step  ({runs})")
    base = next((r["ms_per_step"] for r in rows if r["regime"] == "r"), None)
    for r in rows:
        r["x_r"] = round(r["ms_per_step"] / base, 2) if base else None
    result = {"machine": device.describe(), "steps": [few, many], "rows": rows}
    print(json.dumps(result["machine"]))
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))
    to_ledger(args.ledger, result)


if __name__ == "__main__":
    main()
