"""What this machine runs natively, and the precision and device each command runs on: the ground floor.

The CPU's model and ISA flags, whether bf16 is native (oneDNN's own check, `bf16_supported`) and whether it
has int8 dot products; then the one rule for precision, for training (Lightning's precision strings,
`trainer.precision`) and inference (`auto | bf16 | fp32`: eval, predict, teachers): `auto` takes bf16 only
where it is native (oneDNN's check on the CPU, `torch.cuda.is_bf16_supported` on a GPU), else fp32 (16-mixed
on a GPU without bf16). An explicit bf16 on a CPU without it still runs, after one warning line: oneDNN then
emulates it, about 8x slower than fp32. Imports torch, the standard library and cream.errors only; tests mock
`bf16_supported` and `cpu_flags` both ways.
"""

from __future__ import annotations

import functools
import logging
import os
import platform
import time

import torch

from cream.errors import CreamError

log = logging.getLogger(__name__)

# The flags a figure names: vector width, int8 dot products, bf16 and the AMX tile units.
ISA_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_bf16", "amx_int8")
# Training at bf16-mixed without native bf16 ran 8x slower than fp32 on a Zen 3 (docs/measured.md).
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


def bf16_supported() -> bool:
    """bf16 runs on the CPU's own instructions (AVX512-BF16 or AMX): oneDNN's check, not a flag guess."""
    return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())


def native_int8_dot() -> bool:
    """int8 dot-product instructions (VNNI or AMX); without them int8 runs through AVX2's pmaddubsw."""
    return bool({"avx512_vnni", "avx_vnni", "amx_int8"} & cpu_flags())


def describe() -> dict:
    """The machine line of every figure: CPU model, cores, ISA flags, native bf16."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "isa": isa(), "native_bf16": bf16_supported()}


# Lightning 2.x's precision inputs (lightning.fabric.connector._PRECISION_INPUT) and cream's auto.
TRAINING_PRECISIONS = (
    "auto", "32-true", "bf16-mixed", "16-mixed", "bf16-true", "16-true", "64-true",
    "transformer-engine", "transformer-engine-float16", "32", "16", "bf16", "64",
)  # fmt: skip
INFERENCE_PRECISIONS = ("auto", "bf16", "fp32")
GPU_ACCELERATORS = ("gpu", "cuda")


def _machine() -> str:
    return f"{cpu_model()}: {', '.join(isa()) or 'no AVX2'}"


def warn_emulated(key: str, value: str) -> None:
    """One line where bf16 was asked for on a CPU that only emulates it."""
    log.warning(
        "%s=%s: this CPU (%s) has no native bf16, so oneDNN emulates it, %s; %s=auto runs fp32 here",
        key, value, _machine(), EMULATED_BF16_SLOWDOWN, key,
    )  # fmt: skip


def on_gpu(accelerator: str) -> bool:
    accelerator = str(accelerator).lower()
    return accelerator in GPU_ACCELERATORS or (accelerator == "auto" and torch.cuda.is_available())


def training_precision(requested: object, accelerator: str = "cpu") -> tuple[str, str]:
    """(Lightning precision, why) for `trainer.precision=requested` on `accelerator`."""
    value = str(requested)
    if value not in TRAINING_PRECISIONS:
        raise CreamError(
            f"trainer.precision={value!r} is not a precision Lightning knows "
            f"(valid: {', '.join(TRAINING_PRECISIONS)}; auto: bf16-mixed where the hardware has bf16, "
            "else fp32)"
        )
    gpu = on_gpu(accelerator)
    if value == "auto":
        if gpu:
            native = torch.cuda.is_bf16_supported()
            why = f"auto: this GPU {'has' if native else 'lacks'} bf16"
            return ("bf16-mixed" if native else "16-mixed"), why
        if bf16_supported():
            return "bf16-mixed", f"auto: this CPU ({_machine()}) has native bf16"
        return "32-true", f"auto: this CPU ({_machine()}) has no native bf16"
    if "bf16" in value and not gpu and not bf16_supported():
        warn_emulated("trainer.precision", value)
        return value, "asked for; bf16 is emulated on this CPU"
    return value, "asked for"


def inference_precision(name: str, device: torch.device, key: str = "precision") -> str:
    """auto: bf16 where the hardware has it natively (AVX512-BF16/AMX CPUs, Ampere+ GPUs), else fp32."""
    if name not in INFERENCE_PRECISIONS:
        raise CreamError(f"unknown {key} '{name}' (valid: {', '.join(INFERENCE_PRECISIONS)})")
    native = torch.cuda.is_bf16_supported() if device.type == "cuda" else bf16_supported()
    if name == "auto":
        return "bf16" if native else "fp32"
    if name == "bf16" and not native:
        warn_emulated(key, name)
    return name


DEVICES = "auto, cpu, cuda or cuda:<index>"


def resolve_device(name: object, key: str = "device") -> torch.device:
    """`auto`: CUDA where there is one, else the CPU; cpu, cuda, cuda:N (or mps) where this machine has it,
    else one line naming `key` (instead of torch's traceback at the first tensor moved there)."""
    text = str(name).strip()
    if text == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(text)
    except (RuntimeError, ValueError):
        raise CreamError(f"{key}={text} is not a device: use {DEVICES}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise CreamError(
                f"{key}={text}: this machine has no CUDA GPU (torch.cuda.is_available() is False); "
                f"use {key}=cpu"
            )
        count = torch.cuda.device_count()
        if device.index is not None and device.index >= count:
            raise CreamError(
                f"{key}={text}: this machine has {count} CUDA GPU{'s' if count != 1 else ''} "
                f"(cuda:0..cuda:{count - 1}); use {key}=cuda:0 or {key}=auto"
            )
    elif device.type == "mps":
        if not torch.backends.mps.is_available():
            raise CreamError(f"{key}={text}: this machine lacks Apple's MPS backend; use {key}=cpu")
    elif device.type != "cpu":
        raise CreamError(f"{key}={text}: cream runs on {DEVICES} (or mps), not {device.type}")
    return device


def busy_elsewhere(seconds: float = 0.3) -> float:
    """Cores kept busy by other processes over a short window (Linux /proc/stat); 0 where unknown."""

    def jiffies() -> tuple[int, int]:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
        return sum(fields) - fields[3] - fields[4], sum(fields)  # busy (all but idle, iowait), all

    try:
        (busy0, all0), own0 = jiffies(), time.process_time()
        time.sleep(seconds)
        (busy1, all1), own1 = jiffies(), time.process_time()
    except (OSError, ValueError, IndexError):
        return 0.0
    cores = (busy1 - busy0) / max(all1 - all0, 1) * (os.cpu_count() or 1)
    return max(0.0, cores - (own1 - own0) / seconds)


def warn_if_shared_cpu() -> None:
    """torch's threads wait for one another at every layer: on a CPU another process keeps busy, training runs
    several times slower than its share of the cores (docs/measured.md), so say so at the start."""
    others = busy_elsewhere()
    if others > 0.5:
        log.warning(
            "other processes keep %.1f of %d CPU cores busy: training shares them and runs several times "
            "slower than alone; run one job per machine",
            others,
            os.cpu_count() or 1,
        )
