"""Inference backends for bench.py: each turns a (1,3,H,W) float32 RGB array into (1,1,H,W) metres.

A backend that cannot run here (OpenVINO not installed, no CUDA, no bf16 on this CPU) is returned as
unavailable with a note, never raised: the table shows it as skipped. openvino_int8_avx2(_stream): the int8
model of the avx2 graph (cream.export.cpu_graph: deconvs as phase convs, so every layer runs in int8 where
OpenVINO's deconvolution has no int8 kernel, as on AVX2); it runs on every CPU.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from cream import device
from cream.errors import CreamError
from cream.export.fold import fold_batchnorm
from cream.io import read_regular
from cream.registry import Registry

Runner = Callable[[np.ndarray], np.ndarray]
Timer = Callable[[np.ndarray, int, int], list[float]]  # (x, warmup, runs) -> ms per frame


class Pending:
    """A frame in the network: done() without waiting, result() waits and gives (1,1,H,W) metres."""

    def __init__(self, result: Callable[[], np.ndarray], done: Callable[[], bool] = lambda: True) -> None:
        self.result, self.done = result, done


Starter = Callable[[np.ndarray], Pending]  # starts one frame without waiting for it


@dataclass(kw_only=True)
class Backend:
    name: str
    precision: str
    run: Runner | None  # None when unavailable
    note: str = ""
    timer: Timer | None = None  # its own frame timing (pipelined backends); None: time `run` call by call
    start: Starter | None = None  # several frames in flight (the _stream backends); None: `run` only
    in_flight: int = 1  # how many frames `start` may have in the network at once; collected in order


class Unavailable(Exception):
    """This backend cannot run on this machine (the message is the table's note)."""


def features_of(net: nn.Module, x: torch.Tensor, bf16: bool) -> torch.Tensor:
    """The penultimate tensor as float32; under bf16 the body runs in bf16 (autocast on x's device)."""
    with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=bf16):
        return net.features(x).float()


def depth_of(net: nn.Module, x: torch.Tensor, bf16: bool) -> torch.Tensor:
    """Depth in metres, float32: the one bf16 rule of every PyTorch path (eval's, predict's, bench's): only
    the body runs in bf16; the 64->1 solver runs in fp32 on the fp32-cast features, so the linear depth
    output keeps its full precision (bf16 would round 5 m to steps of 2 cm). A network without that split (a
    peer such as Depth Anything) runs whole under the same autocast."""
    if not hasattr(net, "solver"):
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=bf16):
            return net(x).float()
    return net.solver(features_of(net, x, bf16))


def flip_mean(run: Callable[[torch.Tensor], torch.Tensor], image: torch.Tensor) -> torch.Tensor:
    """Flip TTA, the one rule: the mean of the image's depth and the un-mirrored depth of its mirror, both
    predicted in one call of `run` on the batch with its mirrors appended."""
    direct, mirrored = run(torch.cat([image, image.flip(-1)])).chunk(2)
    return (direct + mirrored.flip(-1)) / 2


def _torch(net: nn.Module, channels_last: bool, bf16: bool) -> Runner:
    if bf16 and not device.bf16_supported():
        raise Unavailable("this CPU has no bf16 support in oneDNN")
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    net = fold_batchnorm(net).to(memory_format=fmt)

    @torch.inference_mode()
    def run(x: np.ndarray) -> np.ndarray:
        return depth_of(net, torch.from_numpy(x).contiguous(memory_format=fmt), bf16).numpy()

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


def _model(onnx_path: str | Path, data: bytes | None) -> tuple[bytes | str, str]:
    """(what ONNX Runtime and OpenVINO open, its sha256): the ONNX file's bytes (`data`: already read and
    checked by the caller, cream.export.onnx_cache), or its path where tensors keep their data in files
    beside it (each checked first to lie in the file's own folder, which a path resolves them from)."""
    from cream.export.onnx_checks import check_external_data

    path = Path(onnx_path)
    if data is None:
        try:
            data = read_regular(path, "ONNX file ")  # a FIFO or a device would hang the read
        except OSError as err:
            raise CreamError(f"cannot read the ONNX file {path}: {err.strerror or err}") from None
    digest = hashlib.sha256(data).hexdigest()
    return (str(path), f"{digest} {path.resolve()}") if check_external_data(data, path) else (data, digest)


def _ort(onnx_path: Path, threads: int, data: bytes | None) -> Runner:
    from cream.export.onnx_checks import ort_session

    sess = ort_session(_model(onnx_path, data)[0], threads=threads)
    name = sess.get_inputs()[0].name
    return lambda x: sess.run(None, {name: x})[0]


def openvino_core():
    try:
        import openvino as ov
    except ImportError:
        raise Unavailable("OpenVINO not installed: pip install -e '.[openvino]'") from None
    return ov


def openvino_config(precision: str) -> dict:
    if precision == "bf16" and not device.bf16_supported():
        raise Unavailable("this CPU has no bf16 support")
    if precision == "int8":  # the precision of the parts that stay in floating point
        return {"INFERENCE_PRECISION_HINT": "bf16" if device.bf16_supported() else "f32"}
    return {"INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32"}


def _ov_runner(compiled) -> Runner:
    request = compiled.create_infer_request()

    def run(x: np.ndarray) -> np.ndarray:
        request.infer({0: x}, share_inputs=True)  # synchronous: x is read before infer returns
        return request.get_output_tensor(0).data.copy()

    return run


def openvino_compile(model, precision: str, threads: int) -> Runner:
    # One stream: batch-1 latency, all cores on one request.
    config = {"PERFORMANCE_HINT": "LATENCY", **openvino_config(precision)}
    if threads > 0:
        config["INFERENCE_NUM_THREADS"] = threads
    return _ov_runner(openvino_core().Core().compile_model(model, "CPU", config))


def openvino_stream(model, precision: str, threads: int) -> tuple[Runner, Timer, int, int]:
    """(run, timer, streams, in_flight) of openvino_stream_parts."""
    run, timer, _, streams, in_flight = openvino_stream_parts(model, precision, threads)
    return run, timer, streams, in_flight


def openvino_stream_parts(model, precision: str, threads: int) -> tuple[Runner, Timer, Starter, int, int]:
    """A video pipeline: one stream per core (1 thread each) and one frame more in flight than streams, so a
    stream never waits for Python to hand it the next frame; each frame is still batch 1 and its latency is
    about in_flight / fps. Frames go to the requests in turn and complete in order; the timer gives, for each
    of `runs` frames, the time since the frame `in_flight` completions earlier divided by in_flight (the first
    frames count from the start), so mean fps = runs / wall time and min/max show the steadiness."""
    ov = openvino_core()
    streams = threads if threads > 0 else (os.cpu_count() or 1)
    config = {"PERFORMANCE_HINT": "THROUGHPUT", "NUM_STREAMS": streams, **openvino_config(precision)}
    compiled = ov.Core().compile_model(model, "CPU", config)
    streams = int(compiled.get_property("NUM_STREAMS"))
    in_flight = streams + 1
    requests = [compiled.create_infer_request() for _ in range(in_flight)]

    def stream(x: np.ndarray, frames: int) -> list[float]:
        done = []
        for i in range(frames + in_flight):
            request = requests[i % in_flight]
            if i >= in_flight:
                request.wait()
                done.append(time.perf_counter())
            if i < frames:
                request.start_async({0: x}, share_inputs=True)  # x is not changed while frames are in flight
        return done

    def timer(x: np.ndarray, warmup: int, runs: int) -> list[float]:
        stream(x, warmup)
        start = time.perf_counter()
        stamps = [start] * in_flight + stream(x, runs)
        return [(stamps[i + in_flight] - stamps[i]) * 1000.0 / in_flight for i in range(runs)]

    turn = itertools.count()

    def submit(x: np.ndarray) -> Pending:
        request = requests[next(turn) % in_flight]
        request.start_async({0: x}, share_inputs=True)  # x is kept by the Pending until it is collected

        def result(x: np.ndarray = x) -> np.ndarray:
            request.wait()
            return request.get_output_tensor(0).data.copy()

        return Pending(result, lambda: request.wait_for(0))

    return _ov_runner(compiled), timer, submit, streams, in_flight


_QUANTIZED: dict[tuple, object] = {}  # (the ONNX bytes' sha256, calibration digest) -> NNCF's int8 model


def openvino_model(onnx_path: Path, precision: str, calib: np.ndarray | None, data: bytes | None = None):
    """The OpenVINO model of the ONNX file (`data`: its checked bytes); int8: after NNCF post-training
    quantization on `calib` (once per ONNX content and calibration batch, in memory: a backend and its
    _stream variant share it)."""
    ov = openvino_core()
    openvino_config(precision)  # bf16 without native bf16: skipped before reading anything
    if precision == "int8" and calib is None:
        raise Unavailable("no calibration images for int8 (calib_images=0)")
    source, onnx_digest = _model(onnx_path, data)
    key = None
    if precision == "int8":
        key = (onnx_digest, hashlib.sha1(np.ascontiguousarray(calib).tobytes()).hexdigest())
        if key in _QUANTIZED:
            return _QUANTIZED[key]
    model = ov.Core().read_model(source)
    if precision == "int8":
        try:
            import nncf
        except ImportError:
            raise Unavailable("nncf not installed: pip install -e '.[openvino]'") from None
        data = nncf.Dataset([calib[i : i + 1] for i in range(len(calib))])
        model = nncf.quantize(model, data, subset_size=len(calib), preset=nncf.QuantizationPreset.PERFORMANCE)
        _QUANTIZED.clear()  # keep one: the next size or network rarely reuses it
        _QUANTIZED[key] = model
    return model


def _stream_backend(
    name: str, onnx_path: Path, threads: int, calib: np.ndarray | None, data: bytes | None
) -> Backend:
    model = openvino_model(onnx_path, "int8", calib, data)
    run, timer, start, streams, in_flight = openvino_stream_parts(model, "int8", threads)
    note = f"{streams} streams, {in_flight} frames in flight; latency about {in_flight} frame times"
    return Backend(
        name=name, precision="int8", run=run, note=note, timer=timer, start=start, in_flight=in_flight
    )


@dataclass(frozen=True, kw_only=True)
class BuildInputs:
    """What a backend is built from: the network, its fp32 ONNX export (and the bytes the caller checked),
    the CPU threads (0: the library's default) and the int8 calibration batch."""

    name: str
    net: nn.Module
    onnx_path: Path
    threads: int = 0
    calib: np.ndarray | None = None
    onnx_bytes: bytes | None = None

    def openvino(self, precision: str):
        """OpenVINO's model of the ONNX file in `precision` (int8: quantised on the calibration batch)."""
        calib = self.calib if precision == "int8" else None
        return openvino_model(self.onnx_path, precision, calib, self.onnx_bytes)


@dataclass(frozen=True)
class BackendKind:
    """One inference backend: its precision, the ONNX graph it reads (cream.export.profiles.GRAPHS: OpenVINO
    runs a CPU rewrite, ONNX Runtime the paper's graph as exported for TensorRT), and its builder (a Runner,
    or a whole Backend where it brings its own timer and note; Unavailable where it cannot run here)."""

    precision: str
    graph: str
    build: Callable[[BuildInputs], Runner | Backend]


def _openvino(precision: str) -> Callable[[BuildInputs], Runner]:
    return lambda i: openvino_compile(i.openvino(precision), precision, i.threads)


def _stream(i: BuildInputs) -> Backend:
    return _stream_backend(i.name, i.onnx_path, i.threads, i.calib, i.onnx_bytes)


BACKENDS: Registry[BackendKind] = Registry(
    "backend",
    {
        "torch_fp32": BackendKind(
            "fp32", "tensorrt", lambda i: _torch(i.net, channels_last=False, bf16=False)
        ),
        "torch_cl_bf16": BackendKind(
            "bf16", "tensorrt", lambda i: _torch(i.net, channels_last=True, bf16=True)
        ),
        "ort_fp32": BackendKind("fp32", "tensorrt", lambda i: _ort(i.onnx_path, i.threads, i.onnx_bytes)),
        "openvino_fp32": BackendKind("fp32", "cpu", _openvino("fp32")),
        "openvino_bf16": BackendKind("bf16", "cpu", _openvino("bf16")),
        "openvino_int8": BackendKind("int8", "cpu", _openvino("int8")),
        "openvino_int8_stream": BackendKind("int8", "cpu", _stream),
        "openvino_int8_avx2": BackendKind("int8", "avx2", _openvino("int8")),
        "openvino_int8_avx2_stream": BackendKind("int8", "avx2", _stream),
        "cuda_fp16": BackendKind("fp16", "tensorrt", lambda i: _cuda_fp16(i.net)),
    },
)
# One frame at a time (eval.py, slam.py); a _stream backend pipelines frames (bench.py, predict.py).
FRAME_BACKENDS: Registry[BackendKind] = Registry(
    "backend", {n: k for n, k in BACKENDS.items() if not n.endswith("_stream")}
)
PRECISION = {name: kind.precision for name, kind in BACKENDS.items()}
GRAPH = {name: kind.graph for name, kind in BACKENDS.items()}  # the ONNX graph each backend reads
ONNX_BACKENDS = tuple(b for b in BACKENDS if b.startswith(("ort_", "openvino_")))  # the rest run the module


def make_backend(
    name: str,
    net: nn.Module,
    onnx_path: Path,
    threads: int = 0,
    calib: np.ndarray | None = None,
    onnx_bytes: bytes | None = None,
) -> Backend:
    """Build one backend for the static shape of `onnx_path` (the fp32 export of the backend's GRAPH);
    onnx_bytes: the file's bytes as the caller checked them (cream.export.onnx_cache), opened instead of the
    file. Any ONNX is checked for external data outside its folder before it is opened."""
    kind = BACKENDS.lookup(name)
    inputs = BuildInputs(
        name=name, net=net, onnx_path=onnx_path, threads=threads, calib=calib, onnx_bytes=onnx_bytes
    )
    try:
        built = kind.build(inputs)
        return (
            built if isinstance(built, Backend) else Backend(name=name, precision=kind.precision, run=built)
        )
    except Unavailable as why:
        return Backend(name=name, precision=kind.precision, run=None, note=f"skipped: {why}")
