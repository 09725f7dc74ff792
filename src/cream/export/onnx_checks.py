"""Checks of an exported ONNX graph: TensorRT-readable ops, no BatchNorm left, ONNX Runtime parity, and
external data that stays in the file's own folder."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import onnx

from cream.errors import CreamError
from cream.export.profiles import AXES_AS_INITIALIZER, TRT_OPS, TRT_REJECTED


def op_counts(model: onnx.ModelProto) -> dict[str, int]:
    return dict(sorted(Counter(n.op_type for n in model.graph.node).items()))


def check_trt_ops(model: onnx.ModelProto, tensorrt: str | None, where: str = "model") -> None:
    """Fail, naming the node, on an op (or op form) that TensorRT `tensorrt`'s ONNX parser rejects."""
    target = f"TensorRT {tensorrt}" if tensorrt else "TensorRT"
    consts = {i.name for i in model.graph.initializer}
    consts |= {o for n in model.graph.node if n.op_type == "Constant" for o in n.output}
    for node in model.graph.node:
        label = f"op {node.op_type} (node '{node.name or node.output[0]}') in {where}"
        if node.op_type in TRT_REJECTED or node.op_type not in TRT_OPS or node.domain not in ("", "ai.onnx"):
            raise CreamError(f"{label} is not supported by {target}; change the layer or the exporter")
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
        if node.op_type == "Resize" and attrs.get("antialias", 0):
            raise CreamError(f"{label}: {target} rejects antialiased Resize (use antialias=False)")
        if node.op_type == "MaxPool" and len([o for o in node.output if o]) > 1:
            raise CreamError(f"{label}: {target} rejects MaxPool with its indices output")
        idx = AXES_AS_INITIALIZER.get(node.op_type)
        if idx is not None and len(node.input) > idx and node.input[idx] and node.input[idx] not in consts:
            raise CreamError(f"{label}: {target} needs its axes/pads input as an initializer")


def check_no_batchnorm(model: onnx.ModelProto, where: str) -> None:
    if any(n.op_type == "BatchNormalization" for n in model.graph.node):
        raise CreamError(f"{where} still has a BatchNormalization node: BatchNorm folding failed")


def ort_session(model_bytes: bytes | str, threads: int = 0, optimize: bool = True):
    """An ONNX Runtime CPU session of a model's bytes, or its path (threads=0: ORT's default)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.log_severity_level = 3
    if not optimize:
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    return ort.InferenceSession(model_bytes, opts, providers=["CPUExecutionProvider"])


def ort_parity(model_bytes: bytes, image: np.ndarray, reference: np.ndarray) -> float:
    """Max absolute difference (metres) between ONNX Runtime on `image` and the PyTorch `reference`."""
    sess = ort_session(model_bytes)
    out = sess.run(None, {sess.get_inputs()[0].name: image.astype(np.float32)})[0]
    if out.shape != reference.shape:
        raise CreamError(f"ONNX output shape {out.shape} differs from PyTorch {reference.shape}")
    return float(np.abs(out - reference).max())


def _tensors(graph: onnx.GraphProto) -> Iterator[onnx.TensorProto]:
    """Every tensor a graph holds: initializers, sparse ones, Constant values, and those of subgraphs."""
    yield from graph.initializer
    for sparse in graph.sparse_initializer:
        yield from (sparse.values, sparse.indices)
    for node in graph.node:
        for attr in node.attribute:
            yield from ([attr.t] if attr.HasField("t") else [])
            yield from attr.tensors
            for sub in ([attr.g] if attr.HasField("g") else []) + list(attr.graphs):
                yield from _tensors(sub)


def check_external_data(model: bytes | onnx.ModelProto, path: str | Path) -> bool:
    """Whether the ONNX file `path` (its bytes or parsed model) keeps tensors in files beside it; a location
    outside its own folder (absolute, `..`, a link resolving outside, not a regular file) is one CreamError,
    raised before anything opens it. Only the proto is parsed here: no external file is read."""
    path = Path(path)
    if isinstance(model, bytes):
        try:
            model = onnx.load_from_string(model)
        except Exception as err:  # protobuf's DecodeError and friends: a truncated or foreign file
            raise CreamError(f"{path} is not an ONNX model ({type(err).__name__}); delete it") from None
    tensors = list(_tensors(model.graph))
    for function in model.functions:  # local functions' Constant nodes
        tensors += _tensors(onnx.GraphProto(node=function.node))
    folder = path.parent.resolve()
    external = False
    for tensor in tensors:
        entries = {e.key: e.value for e in tensor.external_data}
        if tensor.data_location != onnx.TensorProto.EXTERNAL and not entries:
            continue
        external = True
        where = entries.get("location", "")
        plain = where.replace("\\", "/")
        if (
            not where
            or "\0" in where
            or plain.startswith("/")
            or Path(where).is_absolute()
            or ".." in Path(plain).parts
            or not (folder / where).resolve().is_relative_to(folder)  # a link inside pointing out
        ):
            raise CreamError(
                f"ONNX file {path}: tensor {tensor.name!r} keeps its data at {where!r}, outside the file's "
                f"folder {path.parent}; cream opens no external data from elsewhere (delete the file to "
                "export again)"
            )
        if not (folder / where).is_file():  # a FIFO or a device would hang the reader
            raise CreamError(
                f"ONNX file {path}: tensor {tensor.name!r} keeps its data in {where!r}, which is not a "
                "regular file in its folder"
            )
    return external
