"""CPU time of the view-synthesis warp (cream.video.geometry): kornia's geometry pieces against the folded
K R K^-1 path, at 320x240, batch 8, float32, forward alone and forward + backward through depth and pose;
and of the pose network (cream.video.pose_net) on as many pairs.

    python benchmarks/bench_video_warp.py [--threads 2] [--repeats 20]

Prints the CPU model (lscpu) and the median time of each; the two paths' grids are checked to agree first.
On a machine shared with other jobs, --threads 1 gives steadier figures.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time

import torch

from cream.video.geometry import pose_vec_to_matrix, warp_fast, warp_kornia
from cream.video.pose_net import PoseNet


def cpu_model() -> str:
    out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if "Model name" in line), "?")


def inputs(batch: int, height: int, width: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    source = torch.rand(batch, 3, height, width, generator=g)
    depth = (1 + 4 * torch.rand(batch, 1, height, width, generator=g)).requires_grad_()
    pose = (0.02 * torch.randn(batch, 6, generator=g)).requires_grad_()
    f = width / 2 / 0.577
    K = torch.tensor([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]]).repeat(batch, 1, 1)
    return source, depth, pose, K


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    width, height = args.size
    source, depth, pose, K = inputs(args.batch, height, width)

    def run(warp, backward: bool):
        def once():
            T = pose_vec_to_matrix(pose[:, :3], pose[:, 3:])
            if not backward:
                with torch.no_grad():
                    return warp(source, depth, T, K)
            out, mask = warp(source, depth, T, K)
            (out * mask).mean().backward()

        return once

    with torch.no_grad():
        T = pose_vec_to_matrix(pose[:, :3], pose[:, 3:])
        a, ma = warp_kornia(source, depth, T, K)
        b, mb = warp_fast(source, depth, T, K)
    print(f"cpu: {cpu_model()}, torch {torch.__version__}, {args.threads} threads")
    diff, differ = float((a - b).abs().max()), int((ma != mb).sum())
    print(f"agreement: max |image diff| {diff:.2e}, masks differ at {differ} pixels")
    print(f"warp of batch {args.batch} at {width}x{height}, median of {args.repeats}:")
    for name, fn in (("kornia", warp_kornia), ("warp_fast", warp_fast)):
        fwd = median_ms(run(fn, False), args.repeats)
        both = median_ms(run(fn, True), args.repeats)
        print(f"  {name:10s} forward {fwd:7.2f} ms   forward+backward {both:7.2f} ms")
    net = PoseNet()
    target = torch.rand_like(source)

    def pose_fwd():
        with torch.no_grad():
            net(target, source)

    def pose_both():
        net.zero_grad()
        net(target, source)["T_target_to_source"].sum().backward()

    fwd, both = median_ms(pose_fwd, args.repeats), median_ms(pose_both, args.repeats)
    params = sum(p.numel() for p in net.parameters())
    print(
        f"  {'pose net':10s} forward {fwd:7.2f} ms   forward+backward {both:7.2f} ms   ({params} parameters)"
    )


if __name__ == "__main__":
    main()
