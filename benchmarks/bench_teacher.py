"""Cost of a pretrained teacher in the tensor stage: a Depth Anything V2 Small-sized model (random weights),
with and without teacher.cache, at the synthetic (160x120) and NYU (320x240) resolutions.

    python benchmarks/bench_teacher.py [--steps 4] [--batch 12] [--out logs/bench_teacher.json]

Per resolution and teacher precision: the teacher alone (images/s of teacher.features, which is also the rate
at which the cache is built), one T-stage training step of the Table I student reading the teacher every step,
the same step reading the 64-channel targets from a float16 memory-mapped cache, and the student's step alone
(a fixed target: the floor); plus the cache's size per 1,000 frames. Needs transformers (the hf extra).
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from cream.losses import TensorLoss
from cream.models import Student
from cream.models.pretrained import hf_teacher
from cream.reporting.ledger import add_ledger_flag, to_ledger


def save_da_v2_small(folder: Path) -> Path:
    """Depth Anything V2 Small's architecture (ViT-S/14 DINOv2, neck 48-384, fusion 64), random weights."""
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config

    backbone = Dinov2Config(
        hidden_size=384, num_hidden_layers=12, num_attention_heads=6, intermediate_size=1536, patch_size=14,
        image_size=518, out_indices=[3, 6, 9, 12], reshape_hidden_states=False,
    )  # fmt: skip
    cfg = DepthAnythingConfig(
        backbone_config=backbone, reassemble_hidden_size=384, neck_hidden_sizes=[48, 96, 192, 384],
        fusion_hidden_size=64, head_hidden_size=32, depth_estimation_type="relative",
    )  # fmt: skip
    torch.manual_seed(0)
    DepthAnythingForDepthEstimation(cfg).save_pretrained(folder)
    return folder


def rate(fn, batch: int, warmup: int, steps: int) -> float:
    for _ in range(warmup):
        fn()
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    return batch * steps / (time.perf_counter() - start)


def t_step(student: Student, opt: torch.optim.Optimizer, x: torch.Tensor, target) -> None:
    """One tensor-loss step as DepthModule runs it: bf16 autocast, channels_last, Adam."""
    with torch.autocast("cpu", dtype=torch.bfloat16):
        feats = student.features(x).float()
    loss = TensorLoss()(feats, target())
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def measure(folder: Path, precision: str, x: torch.Tensor, cache: np.ndarray, args) -> dict:
    h, w = x.shape[-2:]
    teacher = hf_teacher(str(folder), precision=precision).eval()
    student = Student().to(memory_format=torch.channels_last).train()
    opt = torch.optim.Adam(student.parameters(), lr=1e-4)
    picks = np.random.default_rng(1)

    def live() -> torch.Tensor:
        return teacher.features(x).float()

    def cached() -> torch.Tensor:
        idx = np.sort(picks.choice(len(cache), args.batch, replace=False))
        return torch.from_numpy(np.stack([cache[i] for i in idx])).float()

    with torch.no_grad():
        alone = rate(live, args.batch, args.warmup, args.steps)
    with_teacher = rate(lambda: t_step(student, opt, x, live), args.batch, args.warmup, args.steps)
    with_cache = rate(lambda: t_step(student, opt, x, cached), args.batch, args.warmup, args.steps)
    fixed = cached()
    floor = rate(lambda: t_step(student, opt, x, lambda: fixed), args.batch, args.warmup, args.steps)
    return {
        "resolution": f"{w}x{h}",
        "teacher_input": "x".join(str(v) for v in reversed(teacher.source_size(h, w))),
        "teacher_precision": precision,
        "teacher_params_m": round(sum(p.numel() for p in teacher.source.parameters()) / 1e6, 1),
        "teacher_images_per_s": round(alone, 2),
        "t_step_images_per_s_live_teacher": round(with_teacher, 2),
        "t_step_images_per_s_cached": round(with_cache, 2),
        "t_step_images_per_s_student_alone": round(floor, 2),  # a fixed target: no teacher, no cache read
        "cache_gib_per_1000_frames": round(1000 * 64 * h * w * 2 / 2**30, 2),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=4)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--batch", type=int, default=12)
    p.add_argument("--out", default="logs/bench_teacher.json")
    add_ledger_flag(p)
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = save_da_v2_small(Path(tmp) / "da-v2-small")
        for h, w in ((120, 160), (240, 320)):
            x = torch.rand(args.batch, 3, h, w).contiguous(memory_format=torch.channels_last)
            shape = (10 * args.batch, 64, h, w)
            cache = np.lib.format.open_memmap(Path(tmp) / "c.npy", mode="w+", dtype=np.float16, shape=shape)
            cache[:] = np.random.default_rng(0).random(shape, dtype=np.float32)
            cache.flush()
            for precision in ("fp32", "bf16"):
                rows.append(measure(folder, precision, x, cache, args))
                print(json.dumps(rows[-1]), flush=True)
    result = {
        "machine": {"cpu": platform.processor() or platform.machine(), "threads": torch.get_num_threads()},
        "torch": torch.__version__,
        "teacher": "Depth Anything V2 Small architecture (ViT-S/14), random weights",
        "batch": args.batch,
        "steps": args.steps,
        "rows": rows,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    to_ledger(args.ledger, result)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
