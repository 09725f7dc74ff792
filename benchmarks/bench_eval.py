"""Evaluation throughput of the student on an NYU-sized test set (654 images at 480x640) on this machine.

    python benchmarks/bench_eval.py [--images 654] [--frames 8] [--batch 4] [--ckpt PATH] [--out FILE]

A synthetic test split is rendered once at the NYU resolution (cached under --cache) and looped to
--images; each precision streams it through eval.py's own scoring loop (cream.tasks.evaluate.score:
the runtime's torch predictor + DepthMetrics under inference_mode, channels_last). The network alone is
also timed, and the metrics of every precision are compared with fp32's.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Subset

from cream.data.datamodule import collate
from cream.data.synthetic import SyntheticDepthDataset, WorldSpec, load_split
from cream.evaluation import score
from cream.metrics import METRIC_KEYS, DepthMetrics
from cream.models import Student
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.runtime.checkpoint import load_trained
from cream.runtime.predictor import torch_predictor

CAPS = {"min_depth": 1e-3, "max_depth": 10.0, "crop": (45, 471, 41, 601), "crop_fractional": False}  # NYU


def loader(args: argparse.Namespace) -> DataLoader:
    scenes = max(1, args.frames // 4)
    spec = WorldSpec(height=args.height, width=args.width, frames_per_scene=4, scenes=(("test", scenes),))
    started = time.perf_counter()
    ds = SyntheticDepthDataset(load_split(args.cache, spec, "test"), min_depth=1e-3, max_depth=10.0)
    print(f"test frames: {len(ds)} at {args.height}x{args.width} ({time.perf_counter() - started:.1f} s)")
    looped = Subset(ds, [i % len(ds) for i in range(args.images)])
    return DataLoader(looped, batch_size=args.batch, collate_fn=lambda s: to_input(collate(s), args.input))


def to_input(batch: dict, size: tuple[int, int] | None) -> dict:
    """Shrink the image to the network's input as a dataset loader would; the ground truth stays native."""
    if size is not None and tuple(batch["image"].shape[-2:]) != size:
        batch["image"] = F.interpolate(batch["image"], size=size, mode="area")
    return batch


def network(args: argparse.Namespace) -> torch.nn.Module:
    if args.ckpt:
        return load_trained(args.ckpt).net
    torch.manual_seed(0)
    net = Student()
    with torch.no_grad():
        net.solver.bias.fill_(3.0)  # a plausible indoor depth, so the metrics are not all clipped
    return net.eval()


def net_only(predict: Callable[[torch.Tensor], torch.Tensor], data: DataLoader) -> float:
    started = time.perf_counter()
    with torch.inference_mode():
        for batch in data:
            predict(batch["image"])
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=654)
    parser.add_argument("--frames", type=int, default=8, help="distinct frames rendered (then looped)")
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument(
        "--input", default=None, help="network input HxW, e.g. 240x320 (default: the GT size)"
    )
    parser.add_argument("--precisions", default="fp32,bf16")
    parser.add_argument("--ckpt", default=None, help="a train.py checkpoint (default: an untrained student)")
    parser.add_argument("--cache", default="/tmp/cream_bench_eval")
    parser.add_argument("--out", default=None, help="also write the results as JSON here")
    add_ledger_flag(parser)
    args = parser.parse_args()
    args.input = tuple(int(v) for v in args.input.split("x")) if args.input else None
    data, net = loader(args), network(args)
    rows, reference = [], None
    for precision in args.precisions.split(","):
        predict = torch_predictor(net, torch.device("cpu"), precision, channels_last=True).batch
        with torch.inference_mode():
            predict(next(iter(data))["image"])  # warm-up: oneDNN picks its kernels on the first call
        cpu = time.process_time()
        scored = score(predict, data, DepthMetrics(**CAPS))
        cpu = time.process_time() - cpu
        seconds_net = net_only(predict, data)
        reference = reference or scored["metrics"]
        diff = max(abs(scored["metrics"][k] - reference[k]) for k in METRIC_KEYS)
        rows.append(
            {
                "precision": precision,
                "images": scored["images"],
                "seconds": round(scored["seconds"], 2),
                "images_per_s": round(scored["images"] / scored["seconds"], 2),
                "network_only_s": round(seconds_net, 2),
                "cpu_s": round(cpu, 2),  # process CPU time: what an idle machine needs, times its cores
                "projected_654_idle_s": round(654 * cpu / scored["images"] / torch.get_num_threads(), 1),
                "projected_654_s": round(654 * scored["seconds"] / scored["images"], 1),
                "max_metric_diff_vs_first": diff,
                "metrics": scored["metrics"],
            }
        )
        r = rows[-1]
        print(
            f"{precision}: {r['images']} images in {r['seconds']} s = {r['images_per_s']} img/s "
            f"(network alone {r['network_only_s']} s); 654 images: {r['projected_654_s']} s; "
            f"max |metric - {rows[0]['precision']}| = {diff:.2e}; CPU time {r['cpu_s']} s "
            f"(idle {torch.get_num_threads()}-core projection for 654: {r['projected_654_idle_s']} s)",
            flush=True,
        )
    info = {
        "machine": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "gt_size": [args.height, args.width],
        "input_size": list(args.input or (args.height, args.width)),
        "load_average": os.getloadavg(),
        "batch": args.batch,
        "ckpt": args.ckpt,
        "rows": rows,
    }
    if args.out:
        Path(args.out).write_text(json.dumps(info, indent=2) + "\n")
    to_ledger(args.ledger, info)


if __name__ == "__main__":
    main()
