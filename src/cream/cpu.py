"""What this CPU runs natively: its model, ISA flags and whether bf16 is native (oneDNN's own check).

The ground floor (imports torch and the standard library only): precision defaults, bench.py's roofline and
every figure's machine line read these facts, so no default depends on a CPU without saying so. Tests mock
`native_bf16` and `cpu_flags` both ways.
"""

from __future__ import annotations

import functools
import os
import platform

import torch

# The flags a figure names: vector width, int8 dot products, bf16 and the AMX tile units.
ISA_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_bf16", "amx_int8")
# Training at bf16-mixed without native bf16 ran 8x slower than fp32 on a Zen 3 (README, Measured).
EMULATED_BF16_SLOWDOWN = "about 8x slower than fp32 (measured: AMD EPYC Zen 3, 0.7 against 5.8 images/s)"


@functools.cache
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            line = next((ln for ln in f if ln.startswith("flags")), "")
    except OSError:
        return frozenset()
    return frozenset(line.split(":", 1)[1].split()) if ":" in line else frozenset()


@functools.cache
def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
    except OSError:
        names = []
    return names[0] if names else (platform.processor() or platform.machine())


def isa() -> list[str]:
    """The ISA flags of ISA_FLAGS this CPU has, in that order."""
    flags = cpu_flags()
    return [f for f in ISA_FLAGS if f in flags]


def native_bf16() -> bool:
    """bf16 runs on the CPU's own instructions (AVX512-BF16 or AMX): oneDNN's check, not a flag guess."""
    return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())


def native_int8_dot() -> bool:
    """int8 dot-product instructions (VNNI or AMX); without them int8 runs through AVX2's pmaddubsw."""
    return bool({"avx512_vnni", "avx_vnni", "amx_int8"} & cpu_flags())


def describe() -> dict:
    """The machine line of every figure: CPU model, cores, ISA flags, native bf16."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "isa": isa(), "native_bf16": native_bf16()}
