"""Parameters and GMACs of the student and teachers at the paper's resolutions; optional CPU step timing.

python benchmarks/model_stats.py                    # Markdown table on stdout + logs/model_stats.json
python benchmarks/model_stats.py --time --threads 2 # also time forward+backward, batch 12 at 160x120
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from cream.models import DepthNet, FastDepth, Student, Teacher
from cream.models.peers import build_peer
from cream.models.stats import count_macs, count_parameters
from cream.reporting.ledger import add_ledger_flag, to_ledger

PRUNED_STUDENT = [64, 24, 24, 24, 16, 16, 8, 24, 8, 8, 8]
PRUNED_FASTDEPTH = [32, 64, 128, 128, 184, 256, 48, 160, 208, 512, 32, 512, 136, 1024, 512]
RESOLUTIONS = [(640, 480), (320, 240), (640, 192), (320, 96)]  # W x H, as in the paper
NETWORKS = {
    "student": lambda: Student(),
    "fastdepth": lambda: FastDepth(),
    "fastdepth + adapter (T, TR; folded at export)": lambda: FastDepth(adapter=True),
    # the shapes prune.py found on the EPYC (docs/pruning.md): Table I's at 2.8x its fps, FastDepth's at 1.4x
    "student pruned [64,24,24,24,16,16,8,24,8,8,8]": lambda: Student(widths=PRUNED_STUDENT),
    "fastdepth pruned (prune.py)": lambda: FastDepth(widths=PRUNED_FASTDEPTH),
    "depth_anything_v2_small (convs and linears; attention matmuls not counted)": lambda: build_peer(
        "depth_anything_v2_small"
    ),
    "teacher-small (1,1,1,1) w16": lambda: Teacher(layers=(1, 1, 1, 1), width=16),
    "teacher (ResNet-50)": lambda: Teacher(),
}


def step_seconds(net: DepthNet, batch: int, h: int, w: int, bf16: bool, repeats: int) -> float:
    """Median seconds of one training forward+backward (L2 loss) after one warm-up step."""
    net.train()
    x = torch.rand(batch, 3, h, w)
    target = torch.rand(batch, 1, h, w)
    if bf16:
        net = net.to(memory_format=torch.channels_last)
        x = x.contiguous(memory_format=torch.channels_last)
    times = []
    for _ in range(repeats + 1):
        net.zero_grad(set_to_none=True)
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = ((net(x).float() - target) ** 2).mean()
        loss.backward()
        times.append(time.perf_counter() - start)
    return sorted(times[1:])[len(times[1:]) // 2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("logs/model_stats.json"))
    parser.add_argument("--time", action="store_true", help="time forward+backward at batch 12, 160x120")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch default)")
    add_ledger_flag(parser)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    results: dict[str, dict] = {}
    header = "| network | params (M) | " + " | ".join(f"GMACs {w}x{h}" for w, h in RESOLUTIONS) + " |"
    lines = [header, "|" + "---|" * (len(RESOLUTIONS) + 2)]
    for name, make in NETWORKS.items():
        torch.manual_seed(0)
        net = make()
        params = count_parameters(net)
        macs = {f"{w}x{h}": count_macs(net, h, w) for w, h in RESOLUTIONS}
        results[name] = {"params": params, "macs": macs}
        cells = " | ".join(f"{m / 1e9:.2f}" for m in macs.values())
        lines.append(f"| {name} | {params / 1e6:.3f} | {cells} |")
        if args.time:
            results[name]["train_step_s_b12_160x120"] = {
                "fp32": step_seconds(net, 12, 120, 160, bf16=False, repeats=args.repeats),
                "bf16_channels_last": step_seconds(make(), 12, 120, 160, bf16=True, repeats=args.repeats),
            }
    print("\n".join(lines))
    if args.time:
        print(f"\nforward+backward, batch 12, 160x120, CPU, {torch.get_num_threads()} threads (median s)\n")
        print("| network | fp32 | bf16 autocast + channels_last |\n|---|---|---|")
        for name, r in results.items():
            t = r["train_step_s_b12_160x120"]
            print(f"| {name} | {t['fp32']:.2f} | {t['bf16_channels_last']:.2f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"torch": torch.__version__, "threads": torch.get_num_threads(), "resolutions_wxh": RESOLUTIONS}
    args.out.write_text(json.dumps({"meta": meta, "networks": results}, indent=2) + "\n")
    to_ledger(args.ledger, {"meta": meta, "networks": results})
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
