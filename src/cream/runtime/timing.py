"""Wall-clock timing of batch-1 inference and the per-precision roofline it is compared against; the
end-to-end figures of a stream of frames (StageTally: fps, latency, drops, the run's one summary line)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from cream import device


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
    """Milliseconds per frame of a cream.runtime.backends.Backend: its own timer (pipelined backends) or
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


LATENCY = ("p50", "p99", "max")  # a StageTally report's latency_ms keys


@dataclass(kw_only=True)
class StageTally:
    """What cream.runtime.stream's stages measure of a run (each field written by one stage only), and the
    report predict.py writes: frames, dropped, end-to-end fps, the network's fps inside the run (frames / the
    time with at least one frame in it), latency p50 / p99 / max from arrival to written, ms per frame per
    stage."""

    start: float = 0.0
    read: int = 0
    dropped: int = 0
    written: int = 0
    last: float = 0.0
    decode_s: float = 0.0
    network_s: float = 0.0  # time with at least one frame in the network
    write_s: float = 0.0
    in_flight: int = 1
    latencies: list[float] = field(default_factory=list)

    def report(self, *, pipeline: bool, realtime: bool) -> dict[str, Any]:
        n, wall = self.written, self.last - self.start
        ms = np.percentile(np.asarray(self.latencies) * 1000.0, [50, 99, 100]) if n else [None] * 3
        per = {
            "decode": (self.decode_s, self.read),
            "network": (self.network_s, n),
            "write": (self.write_s, n),
        }
        return {
            "pipeline": pipeline,
            "realtime": realtime,
            "frames": n,
            "dropped": self.dropped,
            "end_to_end_fps": round(n / wall, 2) if n and wall > 0 else None,
            "network_fps": round(n / self.network_s, 2) if n and self.network_s > 0 else None,
            "latency_ms": {
                k: None if v is None else round(float(v), 2) for k, v in zip(LATENCY, ms, strict=True)
            },
            "ms_per_frame": {k: round(1000.0 * t / c, 3) if c else None for k, (t, c) in per.items()},
            "in_flight": self.in_flight,
        }


def summary(report: dict[str, Any]) -> str:
    """The run's one printed line: camera-to-depth fps and latency beside the network's fps, and drops."""
    lat = report["latency_ms"]
    how = "pipelined" if report["pipeline"] else "synchronous"
    flight = f", {report['in_flight']} in flight" if report["in_flight"] > 1 else ""
    return (
        f"{report['frames']} frames, {how}: {report['end_to_end_fps']} fps end to end "
        f"(network {report['network_fps']} fps{flight}), latency p50 {lat['p50']} ms, p99 {lat['p99']} ms, "
        f"{report['dropped']} dropped"
    )


def _best_rate(fn: Callable[[], object], flops: float, repeats: int) -> float:
    fn()  # warm-up: kernel selection, page faults
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return flops / best / 1e9


def _ov_conv(size: int, int8: bool, bf16: bool = False) -> tuple[Callable[[], object], float]:
    """A 3x3 conv, 256 -> 256 channels at (size/16)^2 pixels, compiled by OpenVINO on all cores; int8: its
    input through a FakeQuantize (u8) and int8 weights, so oneDNN runs its u8s8 kernel (AMX, VNNI, or AVX2's
    vpmaddubsw: whatever this CPU has)."""
    import openvino as ov
    from openvino import opset13 as ops

    c, hw = 256, max(4, size // 16)
    rng = np.random.default_rng(0)
    x = ops.parameter([1, c, hw, hw], np.float32)
    if int8:
        lo, hi = ops.constant(np.float32(0.0)), ops.constant(np.float32(4.0))
        inp = ops.fake_quantize(x, lo, hi, lo, hi, 256)
        w8 = ops.constant(rng.integers(-127, 128, (c, c, 3, 3)).astype(np.int8))
        weight = ops.multiply(ops.convert(w8, np.float32), ops.constant(np.float32(0.01)))
    else:
        inp, weight = x, ops.constant(rng.standard_normal((c, c, 3, 3)).astype(np.float32))
    y = ops.convolution(inp, weight, [1, 1], [1, 1], [1, 1], [1, 1])
    config = {
        "PERFORMANCE_HINT": "LATENCY",
        "INFERENCE_NUM_THREADS": os.cpu_count() or 1,
        "INFERENCE_PRECISION_HINT": "bf16" if bf16 else "f32",
    }
    compiled = ov.Core().compile_model(ov.Model([y], [x]), "CPU", config)
    kinds = {(op.get_rt_info()["layerType"].astype(str), op.get_rt_info()["runtimePrecision"].astype(str))
             for op in compiled.get_runtime_model().get_ops()}  # fmt: skip
    if int8 and ("Convolution", "u8") not in kinds:
        raise RuntimeError("OpenVINO did not compile the conv to int8")
    request = compiled.create_infer_request()
    data = rng.random((1, c, hw, hw), dtype=np.float32) * 4
    return (lambda: request.infer({0: data})), 2.0 * c * c * 9 * hw * hw


def _ort_matmul_integer(size: int) -> Callable[[], object]:
    """ONNX Runtime's MatMulInteger (u8 x s8 -> s32, MLAS: VNNI where present, else AVX2) on all cores."""
    import onnxruntime as ort
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    b = rng.integers(-64, 64, (size, size)).astype(np.int8)
    graph = helper.make_graph(
        [helper.make_node("MatMulInteger", ["a", "b"], ["y"])],
        "roofline",
        [helper.make_tensor_value_info("a", TensorProto.UINT8, [size, size])],
        [helper.make_tensor_value_info("y", TensorProto.INT32, [size, size])],
        [numpy_helper.from_array(b, "b")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = os.cpu_count() or 1
    sess = ort.InferenceSession(model.SerializeToString(), opts, providers=["CPUExecutionProvider"])
    a = rng.integers(0, 256, (size, size)).astype(np.uint8)
    return lambda: sess.run(None, {"a": a})


def _best_of(paths: dict[str, Callable[[], tuple[Callable[[], object], float]]], repeats: int) -> dict:
    """The fastest of several kernels for one precision; those that cannot run here are listed, not raised."""
    rates, failed = {}, []
    for how, build in paths.items():
        try:
            fn, flops = build()
            rates[how] = _best_rate(fn, flops, repeats)
        except Exception as err:  # an optional library missing, or no kernel for this precision here
            failed.append(f"{how}: {type(err).__name__}")
    if not rates:
        return {"gflops": None, "how": "not measured (" + "; ".join(failed) + ")"}
    how = max(rates, key=rates.get)
    return {"gflops": rates[how], "how": how, "all": rates}


@torch.inference_mode()
def matmul_roofline(size: int = 2048, repeats: int = 5, on: str = "cpu") -> dict[str, dict]:
    """Peak GFLOP/s (int8: GOP/s) per precision, best of `repeats`, each by kernels on this CPU's own
    instructions and all its cores: fp32 torch.mm (size^3) and an OpenVINO 3x3 conv; int8 that conv
    quantized (oneDNN u8s8) and ONNX Runtime's MatMulInteger (size^3); bf16 torch.mm and the conv in bf16
    only where cream.device.bf16_supported(), otherwise `emulated` and not measured (an emulated figure is no
    roofline). On CUDA: torch.mm per dtype and torch._int_mm."""
    if on == "cuda":
        return _cuda_roofline(size, repeats)
    threads = torch.get_num_threads()
    torch.set_num_threads(os.cpu_count() or threads)  # the roofline of the machine, not of cfg.threads
    try:
        mm = 2.0 * size**3

        def torch_mm(dtype: torch.dtype) -> tuple[Callable[[], object], float]:
            a, b = torch.randn(size, size).to(dtype), torch.randn(size, size).to(dtype)
            return (lambda: torch.mm(a, b)), mm

        out = {
            "fp32": _best_of(
                {
                    f"torch.mm {size}^3 fp32": lambda: torch_mm(torch.float32),
                    f"OpenVINO conv 3x3 256ch {size // 16}^2 f32": lambda: _ov_conv(size, int8=False),
                },
                repeats,
            ),
            "int8": _best_of(
                {
                    f"OpenVINO conv 3x3 256ch {size // 16}^2 u8s8": lambda: _ov_conv(size, int8=True),
                    f"ONNX Runtime MatMulInteger {size}^3 u8s8": lambda: (_ort_matmul_integer(size), mm),
                },
                repeats,
            ),
        }
        if device.bf16_supported():
            out["bf16"] = _best_of(
                {
                    f"torch.mm {size}^3 bf16": lambda: torch_mm(torch.bfloat16),
                    f"OpenVINO conv 3x3 256ch {size // 16}^2 bf16": lambda: _ov_conv(size, False, bf16=True),
                },
                repeats,
            )
        else:
            out["bf16"] = {
                "gflops": None,
                "emulated": True,
                "how": "not measured: no native bf16 on this CPU (AVX512-BF16/AMX), it would be emulated",
            }
    finally:
        torch.set_num_threads(threads)
    return out


def _cuda_roofline(size: int, repeats: int) -> dict[str, dict]:
    flops, sync = 2.0 * size**3, torch.cuda.synchronize
    out: dict[str, dict] = {}
    for name, dtype in {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}.items():
        a, b = (torch.randn(size, size, device="cuda").to(dtype) for _ in range(2))
        rate = _best_rate(lambda a=a, b=b: (torch.mm(a, b), sync()), flops, repeats)
        out[name] = {"gflops": rate, "how": f"torch.mm {size}^3 {dtype} on cuda"}
    a8, b8 = (torch.randint(-128, 127, (size, size), dtype=torch.int8, device="cuda") for _ in range(2))
    rate = _best_rate(lambda: (torch._int_mm(a8, b8), sync()), flops, repeats)
    out["int8"] = {"gflops": rate, "how": f"torch._int_mm {size}^3 int8->int32 on cuda (GOP/s)"}
    return out


def machine() -> dict[str, Any]:
    """This machine as Table V reports it: cream.device.describe() (CPU model, cores, ISA flags, native
    bf16 and int8 dot products), GPU, torch threads."""
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        **device.describe(),
        "native_int8_dot": device.native_int8_dot(),
        "gpu": gpu,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }
