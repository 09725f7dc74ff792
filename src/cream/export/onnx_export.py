"""Export a student to a static 1x3xHxW ONNX file for TensorRT: eval mode, BN folded, checked, metadata."""

from __future__ import annotations

import hashlib
import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import onnx
import torch
from torch import nn

from cream.errors import CreamError
from cream.export.cpu_graph import cpu_graph
from cream.export.fold import fold_batchnorm
from cream.export.onnx_checks import check_no_batchnorm, check_trt_ops, op_counts, ort_parity
from cream.export.profiles import GRAPHS, check_resolutions
from cream.io import atomic_write_bytes, atomic_write_json

INPUT_NAME, OUTPUT_NAME = "image", "depth"
# the hardware profiles' graphs, and avx2: the cpu rewrite, deconvs as phase convs (the *_avx2 backends)
EXPORT_GRAPHS = (*GRAPHS, "avx2")
EXPORT_KEY_FORMAT = 1  # raise when what export_student writes changes for the same key: old files re-export


@dataclass(kw_only=True)
class ExportInfo:
    """What the caller knows about the network: goes into the ONNX metadata and the sidecar JSON."""

    regime: str = "untrained"
    dataset: str | None = None
    checkpoint: str | None = None
    checkpoint_sha256: str | None = None  # first 16 hex digits (cream.io.file_hash)
    min_depth: float | None = None  # the caps the network was trained and evaluated with, metres
    max_depth: float | None = None
    hardware: str | None = None
    tensorrt: str | None = None
    check_tensorrt: bool = True  # False: a CPU-only graph (a bench.py peer), not checked for TensorRT's ops
    extra: dict[str, Any] = field(default_factory=dict)


def onnx_file(folder: str | Path, height: int, width: int, graph: str = "tensorrt") -> Path:
    """The one name of an exported network: student_<W>x<H>.onnx (Table I's TensorRT graph), or
    student_<W>x<H>_<graph>.onnx for another graph (the CPU rewrite: cpu). Caches and bundles use it."""
    suffix = "" if graph == "tensorrt" else f"_{graph}"
    return Path(folder) / f"student_{resolution_label(height, width)}{suffix}.onnx"


def weights_sha256(net: nn.Module) -> str:
    """sha256 of the network as exported: its class, its layers (repr) and every parameter and buffer (name,
    dtype, shape, bytes; non-persistent buffers too). The same for every copy of one checkpoint's weights."""
    h = hashlib.sha256(f"{type(net).__module__}.{type(net).__qualname__}\n{net!r}\n".encode())
    for name, tensor in [*net.named_parameters(), *net.named_buffers()]:
        t = tensor.detach().cpu().contiguous()
        h.update(f"{name} {t.dtype} {list(t.shape)}\n".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def export_key(
    net: nn.Module | str, height: int, width: int, opset: int, graph: str, dynamo: bool, info: ExportInfo
) -> dict[str, Any]:
    """What an exported file depends on: the weights (net, or its weights_sha256), the checkpoint file it
    came from, and every setting that changes the graph or its numbers. Recorded in the ONNX metadata and
    the sidecar; a reused file must record the same key (cream.export.onnx_cache)."""
    return {
        "format": EXPORT_KEY_FORMAT,
        "weights_sha256": net if isinstance(net, str) else weights_sha256(net),
        "checkpoint_sha256": info.checkpoint_sha256,
        "graph": graph,
        "opset": int(opset),
        "input_shape": [1, 3, int(height), int(width)],
        "exporter": "dynamo" if dynamo else "torchscript",
        "batchnorm_folded": True,
    }


def resolution_label(height: int, width: int) -> str:
    """Table V's W x H label (640x480), also used in file names."""
    return f"{width}x{height}"


def to_onnx_bytes(
    net: nn.Module, height: int, width: int, opset: int, dynamo: bool = False, channels: int = 3
) -> bytes:
    """torch.onnx.export of `net` (already in eval mode) at a static 1 x channels x H x W input."""
    x = torch.rand(1, channels, height, width)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer warnings about the input-size checks (static shapes here)
        try:
            onnx_program = torch.onnx.export(
                net,
                (x,),
                None if dynamo else buf,
                dynamo=dynamo,
                opset_version=opset,
                input_names=[INPUT_NAME],
                output_names=[OUTPUT_NAME],
                do_constant_folding=True,
                **({} if dynamo else {"training": torch.onnx.TrainingMode.EVAL}),
            )
        except ImportError as err:
            raise CreamError(
                f"dynamo=true needs onnxscript ({err}); pip install onnxscript or dynamo=false"
            ) from None
    if dynamo:
        return onnx_program.model_proto.SerializeToString()
    return buf.getvalue()


def _metadata(
    net: nn.Module, height: int, width: int, opset: int, dynamo: bool, info: ExportInfo, graph: str
) -> dict:
    norm = getattr(net, "normalize", None)
    mean = norm.mean.flatten().tolist() if norm is not None else None
    std = norm.std.flatten().tolist() if norm is not None else None
    import onnxruntime

    return {
        "input_name": INPUT_NAME,
        "input_shape": [1, 3, height, width],
        "input_format": "float32 NCHW, RGB in [0, 1]",
        "normalisation": f"inside the network: (x - mean) / std with mean={mean}, std={std}; feed plain RGB",
        "output_name": OUTPUT_NAME,
        "output_shape": [1, 1, height, width],
        "output_units": "metres",
        "caps_m": {"min_depth": info.min_depth, "max_depth": info.max_depth},
        "opset": opset,
        "exporter": "torch.onnx dynamo" if dynamo else "torch.onnx legacy TorchScript (dynamo=False)",
        "batchnorm_folded": True,
        "graph": graph,
        "torch_version": torch.__version__,
        "onnx_version": onnx.__version__,
        "onnxruntime_version": onnxruntime.__version__,
        "regime": info.regime,
        "dataset": info.dataset,
        "checkpoint": info.checkpoint,
        "checkpoint_sha256": info.checkpoint_sha256,
        "hardware": info.hardware,
        "tensorrt": info.tensorrt,
        "tensorrt_ops_checked": info.check_tensorrt,
        **info.extra,
    }


@torch.no_grad()
def export_student(
    net: nn.Module,
    height: int,
    width: int,
    out_path: str | Path,
    opset: int,
    info: ExportInfo,
    dynamo: bool = False,
    parity_tol: float | None = 1e-4,
    seed: int = 0,
    graph: str = "tensorrt",
    weights: str | None = None,
) -> dict[str, Any]:
    """Write `out_path` (.onnx) and `out_path`.json; returns the sidecar. parity_tol: ONNX Runtime's largest
    difference from PyTorch, metres per metre of the largest |depth| (at least 1 m); None skips the check.

    graph: one of EXPORT_GRAPHS; all are the same function (the fold/rewrite difference is recorded).
    weights: net's weights_sha256 where the caller has it. The export key goes into the metadata, and the
    file's own sha256 into the sidecar."""
    ((height, width),) = check_resolutions([[height, width]])
    if graph not in EXPORT_GRAPHS:
        raise CreamError(f"graph must be one of {', '.join(EXPORT_GRAPHS)}, got {graph!r}")
    key = export_key(weights or net, height, width, opset, graph, dynamo, info)  # before .float() changes it
    net = net.eval().cpu().float()
    folded = fold_batchnorm(net)
    if graph in ("cpu", "avx2"):
        folded = cpu_graph(folded, phase_upsample=graph == "avx2")
    image = torch.rand(1, 3, height, width, generator=torch.Generator().manual_seed(seed))
    reference = net(image)
    fold_diff = float((folded(image) - reference).abs().max())
    model = onnx.load_from_string(to_onnx_bytes(folded, height, width, opset, dynamo))
    where = Path(out_path).name
    check_no_batchnorm(model, where)
    if info.check_tensorrt:
        check_trt_ops(model, info.tensorrt, where)
    meta = _metadata(net, height, width, opset, dynamo, info, graph)
    meta["fold_max_abs_diff_m"] = fold_diff
    meta["export_key"] = key
    if parity_tol is not None:
        # relative where the depth is large: float32 rounding grows with the values (a trained network fed
        # the noise image can predict beyond +-100 m there)
        tol = float(parity_tol) * max(1.0, float(reference.abs().max()))
        diff = ort_parity(model.SerializeToString(), image.numpy(), reference.numpy())
        if diff > tol:
            raise CreamError(f"{where}: ONNX Runtime differs from PyTorch by {diff:.3g} m (> {tol:.3g} m)")
        meta["ort_parity_max_abs_diff_m"] = diff
        meta["ort_parity_tol_m"] = tol
    del model.metadata_props[:]
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value if isinstance(value, str) else json.dumps(value)
    model.producer_name, model.doc_string = "cream", "CReaM student: RGB in [0, 1] -> depth in metres"
    try:
        onnx.checker.check_model(model, full_check=True)
    except onnx.checker.ValidationError as err:
        raise CreamError(f"{where} fails onnx.checker: {str(err).splitlines()[0]}") from None
    out_path, data = Path(out_path), model.SerializeToString()
    atomic_write_bytes(out_path, data)
    sidecar = {
        **meta,
        "file": out_path.name,
        "ops": op_counts(model),
        "bytes": len(data),
        "onnx_sha256": hashlib.sha256(data).hexdigest(),
    }
    atomic_write_json(sidecar_file(out_path), sidecar)
    return sidecar


def sidecar_file(onnx_path: str | Path) -> Path:
    """The JSON beside an exported ONNX file: its metadata, export key and sha256."""
    return Path(onnx_path).with_suffix(".json")
