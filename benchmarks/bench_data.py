"""Loader throughput of the real-dataset DataModules, and the peak memory of a labelled-.mat NYU epoch.

    python benchmarks/bench_data.py [--tmp /tmp/cream_bench_data] [--batches 10] [--workers 0 2] [--out FILE]

Builds tree fixtures at the datasets' native sizes in --tmp (not in the repo): NYU labelled .mat with
--nyu-frames frames at 640x480, KITTI raw at 1242x375 with 120k-point Velodyne scans, TUM at 640x480, and
the folder layout at 640x480. Each DataModule's training loader (augmentation on, the config's training
resolution, batch 12) is timed for --batches batches after one warm-up batch. The NYU epoch runs in a child
process that reports its peak RSS (VmHWM, reset after the imports) against the .mat's size. Prints one
line per figure and a JSON line (command, machine, figures).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

from cream.reporting.ledger import add_ledger_flag, to_ledger

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from helpers.data import (  # noqa: E402
    KITTI_SPLITS,
    datamodule,
    make_folder,
    make_kitti,
    make_nyu_labelled,
    make_tum,
    tum_sequences,
)

ARGS = {"nyu": [], "kitti": KITTI_SPLITS, "tum": tum_sequences(), "folder": []}


def build(tmp: Path, nyu_frames: int) -> None:
    if (tmp / "done").exists():
        return
    train = tuple(range(1, nyu_frames + 1))
    make_nyu_labelled(tmp / "nyu", n=nyu_frames, train=train, test=(1,))
    make_kitti(tmp / "kitti", frames=24, points=120_000)
    make_tum(tmp / "tum", frames=30)
    make_folder(tmp / "folder", per_split=24, size=(480, 640))
    (tmp / "done").write_text("ok\n")


def throughput(name: str, tmp: Path, workers: int, batches: int) -> float:
    dm = datamodule(name, tmp / name, *ARGS[name], f"dataset.num_workers={workers}", "dataset.batch_size=12")
    dm.setup()
    loader = dm.train_dataloader()
    n, size = 0, 12
    started = None
    while n < batches:
        for batch in loader:  # the tiny trees are looped until enough batches were timed
            if started is None:
                started = time.perf_counter()  # after the first batch: worker start-up is not throughput
                continue
            n, size = n + 1, len(batch["image"])
            if n >= batches:
                break
    elapsed = time.perf_counter() - started
    return batches * size / elapsed


def _status_mib(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def nyu_epoch_peak(tmp: Path) -> None:
    """Child process: one augmented training epoch over the labelled .mat; prints the peak RSS in MiB
    during the epoch (the high-water mark is reset after the imports) and the RSS before it."""
    dm = datamodule("nyu", tmp / "nyu", "dataset.batch_size=12")
    dm.setup()
    base = _status_mib("VmRSS")
    Path("/proc/self/clear_refs").write_text("5")  # reset VmHWM to the current RSS
    frames = 0
    for batch in dm.train_dataloader():
        frames += len(batch["image"])
    peak = _status_mib("VmHWM")
    print(json.dumps({"frames": frames, "peak_rss_mib": round(peak, 1), "rss_before_mib": round(base, 1)}))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--tmp", type=Path, default=Path("/tmp/cream_bench_data"))
    p.add_argument("--nyu-frames", type=int, default=60)
    p.add_argument("--batches", type=int, default=10)
    p.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    p.add_argument("--datasets", nargs="+", default=["nyu", "kitti", "tum", "folder"])
    p.add_argument("--out", type=Path)
    p.add_argument("--epoch-child", action="store_true", help=argparse.SUPPRESS)
    add_ledger_flag(p)
    args = p.parse_args()
    if args.epoch_child:
        return nyu_epoch_peak(args.tmp)
    build(args.tmp, args.nyu_frames)
    figures: dict = {"samples_per_s": {}}
    for name in args.datasets:
        for w in args.workers:
            sps = throughput(name, args.tmp, w, args.batches)
            figures["samples_per_s"][f"{name}/workers={w}"] = round(sps, 1)
            print(
                f"{name:7s} workers={w}: {sps:7.1f} samples/s (training resolution, augmentation on)",
                flush=True,
            )
    child = subprocess.run(
        [sys.executable, __file__, "--epoch-child", "--tmp", str(args.tmp)],
        capture_output=True,
        text=True,
        check=True,
    )
    epoch = json.loads(child.stdout.strip().splitlines()[-1])
    mat_mib = (args.tmp / "nyu" / "nyu_depth_v2_labeled.mat").stat().st_size / 2**20
    epoch["mat_mib"] = round(mat_mib, 1)
    figures["nyu_epoch"] = epoch
    print(
        f"NYU labelled epoch ({epoch['frames']} frames, .mat {mat_mib:.0f} MiB): "
        f"peak RSS {epoch['peak_rss_mib']:.0f} MiB "
        f"(process before loading: {epoch['rss_before_mib']:.0f} MiB)"
    )
    record = {
        "command": " ".join(sys.argv),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
        "figures": figures,
    }
    print(json.dumps(record))
    if args.out:
        with args.out.open("a") as fh:
            fh.write(json.dumps(record) + "\n")
    to_ledger(args.ledger, record)  # the ledger's machine line: cream.device.describe()


if __name__ == "__main__":
    main()
