"""The precision a command runs in, chosen from what the hardware runs natively: one rule for training
(Lightning's precision strings, `trainer.precision`) and inference (`auto | bf16 | fp32`: eval, teachers).

`auto` takes bf16 only where it is native (oneDNN's check on the CPU, `torch.cuda.is_bf16_supported` on a
GPU), else fp32 (16-mixed on a GPU without bf16). An explicit bf16 on a CPU without it still runs, after
one warning line: oneDNN then emulates it, about 8x slower than fp32.
"""

from __future__ import annotations

import logging

import torch

from cream import cpu
from cream.errors import CreamError

log = logging.getLogger(__name__)
# Lightning 2.x's precision inputs (lightning.fabric.connector._PRECISION_INPUT) and cream's auto.
TRAINING_PRECISIONS = (
    "auto", "32-true", "bf16-mixed", "16-mixed", "bf16-true", "16-true", "64-true",
    "transformer-engine", "transformer-engine-float16", "32", "16", "bf16", "64",
)  # fmt: skip
INFERENCE_PRECISIONS = ("auto", "bf16", "fp32")
GPU_ACCELERATORS = ("gpu", "cuda")


def _machine() -> str:
    return f"{cpu.cpu_model()}: {', '.join(cpu.isa()) or 'no AVX2'}"


def warn_emulated(key: str, value: str) -> None:
    """One line where bf16 was asked for on a CPU that only emulates it."""
    log.warning(
        "%s=%s: this CPU (%s) has no native bf16, so oneDNN emulates it, %s; %s=auto runs fp32 here",
        key, value, _machine(), cpu.EMULATED_BF16_SLOWDOWN, key,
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
        if cpu.native_bf16():
            return "bf16-mixed", f"auto: this CPU ({_machine()}) has native bf16"
        return "32-true", f"auto: this CPU ({_machine()}) has no native bf16"
    if "bf16" in value and not gpu and not cpu.native_bf16():
        warn_emulated("trainer.precision", value)
        return value, "asked for; bf16 is emulated on this CPU"
    return value, "asked for"


def inference_precision(name: str, device: torch.device, key: str = "precision") -> str:
    """auto: bf16 where the hardware has it natively (AVX512-BF16/AMX CPUs, Ampere+ GPUs), else fp32."""
    if name not in INFERENCE_PRECISIONS:
        raise CreamError(f"unknown {key} '{name}' (valid: {', '.join(INFERENCE_PRECISIONS)})")
    native = torch.cuda.is_bf16_supported() if device.type == "cuda" else cpu.native_bf16()
    if name == "auto":
        return "bf16" if native else "fp32"
    if name == "bf16" and not native:
        warn_emulated(key, name)
    return name
