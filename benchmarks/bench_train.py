"""Training throughput of the student: cream's Lightning module against a bare PyTorch loop.

    python benchmarks/bench_train.py [--steps 30] [--out logs/bench_train.json]
    python benchmarks/bench_train.py --contention 1 --steps 8   # alone, then beside 1 busy process
    python benchmarks/bench_train.py --sizes 96x72 160x120 --precisions fp32   # a CPU without native bf16

Both loops use the same network, loss, optimiser, DataLoader, bf16 autocast and channels_last, and time the
same steps after a warm-up, so the difference is the framework's overhead.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from cream import device
from cream.losses import L2Loss
from cream.models import Student, Teacher
from cream.regimes import RandomRegime
from cream.reporting.ledger import add_ledger_flag, to_ledger

OPTIM = {"lr": 1e-4, "weight_decay": 0.0, "lr_step_epochs": 2, "lr_gamma": 0.5}


class RandomDepth(Dataset):
    def __init__(self, n: int, h: int, w: int) -> None:
        g = torch.Generator().manual_seed(0)
        self.image = torch.rand(n, 3, h, w, generator=g)
        self.depth = 0.5 + 4 * torch.rand(n, 1, h, w, generator=g)

    def __len__(self) -> int:
        return len(self.image)

    def __getitem__(self, i: int) -> dict:
        return {"image": self.image[i], "depth": self.depth[i], "valid": self.depth[i] > 0, "index": i}


def bare_loop(loader: DataLoader, bf16: bool, warmup: int, steps: int, make_net=Student) -> float:
    torch.manual_seed(0)
    net = make_net().to(memory_format=torch.channels_last).train()
    opt = torch.optim.Adam(net.parameters(), lr=OPTIM["lr"])
    loss_fn = L2Loss()
    done, start = 0, 0.0
    while True:
        for batch in loader:
            if done == warmup:
                start = time.perf_counter()
            image = batch["image"].contiguous(memory_format=torch.channels_last)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                pred = net(image)
            loss = loss_fn(pred.float(), batch["depth"], batch["valid"])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            done += 1
            if done == warmup + steps:
                return steps * loader.batch_size / (time.perf_counter() - start)


class StepTimer(L.Callback):
    def __init__(self, warmup: int) -> None:
        self.warmup, self.start, self.end, self.n = warmup, 0.0, 0.0, 0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.warmup and not self.start:
            self.start = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.end, self.n = time.perf_counter(), trainer.global_step - self.warmup


def lightning_loop(loader: DataLoader, bf16: bool, warmup: int, steps: int) -> float:
    torch.manual_seed(0)
    module = RandomRegime(net=Student(), depth_loss=L2Loss(), optim=OPTIM, metric_kwargs={}, epochs=100)
    timer = StepTimer(warmup)
    trainer = L.Trainer(
        accelerator="cpu",
        precision="bf16-mixed" if bf16 else "32-true",
        max_steps=warmup + steps,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
        callbacks=[timer],
    )
    trainer.fit(module, train_dataloaders=loader)
    return timer.n * loader.batch_size / (timer.end - timer.start)


def contention(args) -> None:
    """Student and the small teacher at 160x120 in bf16, alone and beside busy single-threaded processes."""
    import subprocess

    nets = {"student": Student, "teacher small": lambda: Teacher(layers=(1, 1, 1, 1), width=16)}
    loader = DataLoader(RandomDepth(args.batch * 8, 120, 160), batch_size=args.batch, drop_last=True)
    print("| network | busy processes beside it | img/s |\n|---|---|---|")
    for busy in (0, *args.contention):
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
        try:
            for name, make in nets.items():
                print(f"| {name} | {busy} | {bare_loop(loader, True, args.warmup, args.steps, make):.1f} |")
        finally:
            for h in hogs:
                h.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--batch", type=int, default=12)
    ap.add_argument("--out", default="logs/bench_train.json")
    ap.add_argument("--contention", type=int, nargs="*", default=None, help="busy processes beside, e.g. 1")
    ap.add_argument("--sizes", nargs="*", default=["160x120", "320x240"], help="WxH to time, e.g. 96x72")
    ap.add_argument("--precisions", nargs="*", default=["fp32", "bf16-mixed"], choices=["fp32", "bf16-mixed"])
    add_ledger_flag(ap)
    args = ap.parse_args()
    if args.contention is not None:
        return contention(args)
    rows = []
    sizes = [tuple(int(v) for v in size.split("x"))[::-1] for size in args.sizes]
    for h, w in sizes:
        for bf16 in (p == "bf16-mixed" for p in args.precisions):
            steps = args.steps if (bf16 or h <= 120) else max(4, args.steps // 5)  # fp32 at 320x240 is slow
            loader = DataLoader(
                RandomDepth(args.batch * 8, h, w), batch_size=args.batch, shuffle=True, drop_last=True
            )
            bare = bare_loop(loader, bf16, args.warmup, steps)
            lit = lightning_loop(loader, bf16, args.warmup, steps)
            row = {
                "resolution": f"{w}x{h}",
                "precision": "bf16-mixed" if bf16 else "fp32",
                "steps": steps,
                "bare_img_s": round(bare, 2),
                "lightning_img_s": round(lit, 2),
                "overhead_pct": round(100 * (1 - lit / bare), 1),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    meta = {
        "command": " ".join(sys.argv),
        "machine": platform.platform(),
        "cpu": device.describe(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "batch": args.batch,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    to_ledger(args.ledger, {"meta": meta, "rows": rows})
    print("| resolution | precision | bare PyTorch img/s | cream (Lightning) img/s | overhead |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['resolution']} | {r['precision']} | {r['bare_img_s']} | {r['lightning_img_s']} | "
            f"{r['overhead_pct']}% |"
        )


if __name__ == "__main__":
    main()
