"""Wall-clock timing of batch-1 inference and the matmul roofline it is compared against."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch


def time_runs(run: Callable[[np.ndarray], np.ndarray], x: np.ndarray, warmup: int, runs: int) -> list[float]:
    """Milliseconds of each of `runs` calls after `warmup` untimed ones (one synchronous request each)."""
    for _ in range(warmup):
        run(x)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        run(x)
        times.append((time.perf_counter() - t0) * 1000.0)
    return times


def time_backend(backend, x: np.ndarray, warmup: int, runs: int) -> list[float]:
    """Milliseconds per frame of a cream.export.backends.Backend: its own timer (pipelined backends) or
    call-by-call time_runs; what bench.py reports and prune.py searches with."""
    if backend.timer is not None:
        return backend.timer(x, warmup, runs)
    return time_runs(backend.run, x, warmup, runs)


def fps_stats(ms: list[float]) -> dict[str, float]:
    """Table V's figures: mean fps = 1000 / mean ms; min fps from the slowest run, max from the fastest."""
    mean = float(np.mean(ms))
    return {
        "mean": 1000.0 / mean,
        "min": 1000.0 / max(ms),
        "max": 1000.0 / min(ms),
        "mean_ms": mean,
        "median_ms": float(np.median(ms)),
    }


def _best_rate(fn: Callable[[], object], flops: float, repeats: int) -> float:
    fn()  # warm-up: kernel selection, page faults
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return flops / best / 1e9


@torch.inference_mode()
def matmul_roofline(size: int = 2048, repeats: int = 5, device: str = "cpu") -> dict[str, dict]:
    """GFLOP/s of a size^3 matmul per precision (best of `repeats`), with what was measured.

    int8: torch._int_mm (int8 x int8 -> int32 through oneDNN, AMX-int8 where present); fp16 only on CUDA.
    """
    flops = 2.0 * size**3
    out: dict[str, dict] = {}
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)
    specs = {"fp32": torch.float32, "bf16": torch.bfloat16}
    if device == "cuda":
        specs["fp16"] = torch.float16
    for name, dtype in specs.items():
        a = torch.randn(size, size, device=device).to(dtype)
        b = torch.randn(size, size, device=device).to(dtype)
        rate = _best_rate(lambda a=a, b=b: (torch.mm(a, b), sync()), flops, repeats)
        out[name] = {"gflops": rate, "how": f"torch.mm {size}^3 {dtype} on {device}"}
    a8 = torch.randint(-128, 127, (size, size), dtype=torch.int8, device=device)
    b8 = torch.randint(-128, 127, (size, size), dtype=torch.int8, device=device)
    try:
        rate = _best_rate(lambda: (torch._int_mm(a8, b8), sync()), flops, repeats)
        out["int8"] = {"gflops": rate, "how": f"torch._int_mm {size}^3 int8->int32 on {device} (GOP/s)"}
    except RuntimeError as err:  # no int8 matmul kernel here: compare against bf16 instead
        out["int8"] = {**out["bf16"], "how": out["bf16"]["how"] + f" (no int8 matmul: {str(err)[:60]})"}
    return out


def machine() -> dict[str, Any]:
    """This machine as Table V reports it: CPU model, cores, vector/matrix ISA, GPU, torch threads."""
    cpu = platform.processor() or platform.machine()
    if os.path.exists("/proc/cpuinfo"):
        names = [ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")]
        cpu = names[0] if names else cpu
        flags = next((ln for ln in open("/proc/cpuinfo") if ln.startswith("flags")), "")
        isa = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_int8") if f" {f}" in flags]
    else:
        isa = []
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "isa": isa,
        "gpu": gpu,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }
