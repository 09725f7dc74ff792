"""Where the main job's time goes: `python train.py` with one part of the loop switched off at a time.

    python benchmarks/bench_main_job.py [--frames 240] [--epochs 1] [--out logs/bench_main_job.json]

Each variant is a fresh train.py process (the synthetic world already cached) on the first `--frames` training
frames; it reports the wall time, the training images/s that cream.callbacks.ThroughputLog logs (training
batches only) and the rate over the whole fit (validation and checkpoint writes included). The difference
between variants is what W&B, the progress bar, the callbacks and the torch thread count cost on this
machine; a bare training step is benchmarks/bench_train.py.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from cream import device
from cream.reporting.ledger import add_ledger_flag, to_ledger

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {
    "default": [],
    "logger=none": ["logger=none"],
    "no progress bar": ["trainer.enable_progress_bar=false"],
    "callbacks=minimal": ["callbacks=minimal"],
    "logger=none callbacks=minimal": ["logger=none", "callbacks=minimal"],
}
RATE = re.compile(r"([\d.]+) images/s training \(([\d.]+) counting validation")


def run(args: list[str], env: dict) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"train.py {' '.join(args)} failed: {proc.stderr.strip().splitlines()[-1:]}")
    rates = RATE.findall(proc.stdout + proc.stderr)
    train_rate, fit_rate = (float(r) for r in rates[-1]) if rates else (None, None)
    return {"wall_s": round(wall, 1), "train_images_s": train_rate, "fit_images_s": fit_rate}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--epochs", type=int, default=1)
    ap.add_argument("--threads", type=int, nargs="*", default=[0], help="torch threads (0: torch's default)")
    ap.add_argument("--out", default="logs/bench_main_job.json")
    add_ledger_flag(ap)
    a = ap.parse_args()
    base = [f"dataset.limit={{train: {a.frames}}}", f"regime.epochs={a.epochs}", "test_after_fit=false"]
    rows = []
    for threads in a.threads:
        env = {**os.environ, "WANDB_SILENT": "true"}
        if threads:
            env["OMP_NUM_THREADS"] = str(threads)
        for name, extra in VARIANTS.items():
            row = {"variant": name, "threads": threads or os.cpu_count(), **run(base + extra, env)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = {"command": " ".join(sys.argv), "machine": device.describe(), "base": base, "rows": rows}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    to_ledger(a.ledger, out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
