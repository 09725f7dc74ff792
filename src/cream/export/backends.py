"""Inference backends for bench.py: each turns a (1,3,H,W) float32 RGB array into (1,1,H,W) metres.

A backend that cannot run here (OpenVINO not installed, no CUDA, no bf16 on this CPU) is returned as
unavailable with a note, never raised: the table shows it as skipped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from cream.export.fold import fold_batchnorm

Runner = Callable[[np.ndarray], np.ndarray]
BACKENDS = (
    "torch_fp32",
    "torch_cl_bf16",
    "ort_fp32",
    "openvino_fp32",
    "openvino_bf16",
    "openvino_int8",
    "cuda_fp16",
)
PRECISION = {
    "torch_fp32": "fp32",
    "torch_cl_bf16": "bf16",
    "ort_fp32": "fp32",
    "openvino_fp32": "fp32",
    "openvino_bf16": "bf16",
    "openvino_int8": "int8",
    "cuda_fp16": "fp16",
}


@dataclass
class Backend:
    name: str
    precision: str
    run: Runner | None  # None when unavailable
    note: str = ""


class Unavailable(Exception):
    """This backend cannot run on this machine (the message is the table's note)."""


def bf16_supported() -> bool:
    return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())


def _torch(net: nn.Module, channels_last: bool, bf16: bool) -> Runner:
    if bf16 and not bf16_supported():
        raise Unavailable("this CPU has no bf16 support in oneDNN")
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    net = fold_batchnorm(net).to(memory_format=fmt)

    @torch.inference_mode()
    def run(x: np.ndarray) -> np.ndarray:
        t = torch.from_numpy(x).contiguous(memory_format=fmt)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            return net(t).float().numpy()

    return run


def _cuda_fp16(net: nn.Module) -> Runner:
    if not torch.cuda.is_available():
        raise Unavailable("no CUDA GPU on this machine")
    net = fold_batchnorm(net).cuda().half().to(memory_format=torch.channels_last)

    @torch.inference_mode()
    def run(x: np.ndarray) -> np.ndarray:
        out = net(torch.from_numpy(x).cuda().half().contiguous(memory_format=torch.channels_last))
        return out.float().cpu().numpy()  # the copy back synchronises: the time includes the transfers

    return run


def _ort(onnx_path: Path, threads: int) -> Runner:
    from cream.export.onnx_checks import ort_session

    sess = ort_session(onnx_path.read_bytes(), threads=threads)
    name = sess.get_inputs()[0].name
    return lambda x: sess.run(None, {name: x})[0]


def _openvino_core():
    try:
        import openvino as ov
    except ImportError:
        raise Unavailable("OpenVINO not installed: pip install -e '.[openvino]'") from None
    return ov


def _ov_compile(model, precision: str, threads: int) -> Runner:
    ov = _openvino_core()
    config = {
        "PERFORMANCE_HINT": "LATENCY",  # one stream: batch-1 latency, all cores on one request
        "INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32",
    }
    if threads > 0:
        config["INFERENCE_NUM_THREADS"] = threads
    if precision == "int8":
        config["INFERENCE_PRECISION_HINT"] = "bf16" if bf16_supported() else "f32"  # for the non-int8 parts
    if precision == "bf16" and not bf16_supported():
        raise Unavailable("this CPU has no bf16 support")
    compiled = ov.Core().compile_model(model, "CPU", config)
    request = compiled.create_infer_request()

    def run(x: np.ndarray) -> np.ndarray:
        request.infer({0: x})
        return request.get_output_tensor(0).data.copy()

    return run


def _openvino(onnx_path: Path, precision: str, threads: int, calib: np.ndarray | None) -> Runner:
    ov = _openvino_core()
    if precision == "int8" and calib is None:
        raise Unavailable("no calibration images for int8 (calib_images=0)")
    model = ov.Core().read_model(str(onnx_path))
    if precision == "int8":
        try:
            import nncf
        except ImportError:
            raise Unavailable("nncf not installed: pip install -e '.[openvino]'") from None
        data = nncf.Dataset([calib[i : i + 1] for i in range(len(calib))])
        model = nncf.quantize(model, data, subset_size=len(calib), preset=nncf.QuantizationPreset.PERFORMANCE)
    return _ov_compile(model, precision, threads)


def make_backend(
    name: str, net: nn.Module, onnx_path: Path, threads: int = 0, calib: np.ndarray | None = None
) -> Backend:
    """Build one backend for the static shape of `onnx_path` (the folded fp32 export)."""
    builders: dict[str, Callable[[], Runner]] = {
        "torch_fp32": lambda: _torch(net, channels_last=False, bf16=False),
        "torch_cl_bf16": lambda: _torch(net, channels_last=True, bf16=True),
        "ort_fp32": lambda: _ort(onnx_path, threads),
        "openvino_fp32": lambda: _openvino(onnx_path, "fp32", threads, None),
        "openvino_bf16": lambda: _openvino(onnx_path, "bf16", threads, None),
        "openvino_int8": lambda: _openvino(onnx_path, "int8", threads, calib),
        "cuda_fp16": lambda: _cuda_fp16(net),
    }
    if name not in builders:
        raise ValueError(f"unknown backend '{name}' (valid: {', '.join(BACKENDS)})")
    try:
        return Backend(name, PRECISION[name], builders[name]())
    except Unavailable as why:
        return Backend(name, PRECISION[name], None, f"skipped: {why}")
