"""Hardware profiles (config group `hardware`) and what each TensorRT version can read from an ONNX file."""

from __future__ import annotations

from typing import Any

from cream.errors import CreamError
from cream.settings.hardware import MAX_PIXELS, check_resolutions, load_profile  # noqa: F401  (re-exported)
from cream.settings.schemas import HardwareConfig  # noqa: F401  (re-exported: the profile schema)

KINDS = ("jetson", "gpu", "cpu")
PRECISIONS = ("fp32", "fp16", "bf16", "int8")
# tensorrt: Table I's layers as the paper deployed them; cpu: cream.export.cpu_graph's rewrite (OpenVINO)
GRAPHS = ("tensorrt", "cpu")
PAPER_RESOLUTIONS = [[480, 640], [240, 320], [192, 640], [96, 320]]  # Table V, as [H, W]


# Highest opset each TensorRT major.minor's ONNX parser reads (onnx-tensorrt operator matrix).
TRT_MAX_OPSET: dict[tuple[int, int], int] = {
    (7, 1): 11,
    (8, 0): 13,
    (8, 2): 13,
    (8, 4): 17,
    (8, 5): 17,
    (8, 6): 17,
    (10, 0): 20,
}
TRT_MIN_OPSET = {8: 7, 10: 9}

# Ops the student (and similar CNNs) may use that every TensorRT >= 8.2 parses; Q/DQ for explicit int8.
TRT_OPS: frozenset[str] = frozenset(
    "Abs Add ArgMax ArgMin AveragePool BatchNormalization Cast Ceil Clip Concat Constant ConstantOfShape "
    "Conv ConvTranspose DepthToSpace DequantizeLinear Div Elu Equal Erf Exp Expand Flatten Floor Gather Gemm "
    "GlobalAveragePool GlobalMaxPool Greater HardSigmoid Identity InstanceNormalization LeakyRelu Less "
    "Log LRN MatMul Max MaxPool Min Mul Neg Not Pad PRelu Pow QuantizeLinear Reciprocal ReduceMax "
    "ReduceMean ReduceMin ReduceSum Relu Reshape Resize Selu Shape Sigmoid Sign Slice Softmax Softplus "
    "SpaceToDepth Split Sqrt Squeeze Sub Sum Tanh Tile TopK Transpose Unsqueeze Upsample Where".split()
)
TRT_REJECTED: frozenset[str] = frozenset(
    "Col2Im Unique ConcatFromSequence SplitToSequence Det MatMulInteger Bernoulli BitShift".split()
)
AXES_AS_INITIALIZER = {"Pad": 3, "Slice": 3, "Squeeze": 1, "ReduceMean": 1}  # op: index of its axes input


def parse_version(text: str | None) -> tuple[int, int] | None:
    if not text:
        return None
    try:
        parts = [int(p) for p in str(text).split(".")[:2]]
    except ValueError:
        raise CreamError(f"hardware.tensorrt must look like 8.2 or 10.3, got {text!r}") from None
    return (parts[0], parts[1] if len(parts) > 1 else 0)


def trt_opset_range(tensorrt: str) -> tuple[int, int]:
    """(min, max) opset that this TensorRT version's ONNX parser reads."""
    major, minor = parse_version(tensorrt)  # type: ignore[misc]
    known = [v for v in TRT_MAX_OPSET if v <= (major, minor)]
    if not known:
        raise CreamError(f"TensorRT {tensorrt} is older than any cream knows (oldest: 7.1)")
    return TRT_MIN_OPSET.get(major, 7), TRT_MAX_OPSET[max(known)]


def check_profile(profile: Any, opset: int | None = None) -> int:
    """Validate a hardware profile; returns the opset to export at (`opset` overrides the profile's)."""
    opset = int(opset if opset is not None else profile.opset)
    if profile.kind not in KINDS:
        raise CreamError(f"hardware.kind must be one of {', '.join(KINDS)}, got {profile.kind!r}")
    if profile.graph not in GRAPHS:
        raise CreamError(f"hardware.graph must be one of {', '.join(GRAPHS)}, got {profile.graph!r}")
    bad = [p for p in profile.precisions if p not in PRECISIONS]
    if bad:
        raise CreamError(f"hardware.precisions: unknown {bad} (valid: {', '.join(PRECISIONS)})")
    if profile.tensorrt:
        lo, hi = trt_opset_range(profile.tensorrt)
        if not lo <= opset <= hi:
            raise CreamError(
                f"opset {opset} cannot be read by TensorRT {profile.tensorrt} of hardware profile "
                f"'{profile.name}' (it reads opsets {lo}..{hi}); set hardware.opset={min(hi, 17)}"
            )
    check_resolutions(profile.resolutions, "hardware.resolutions")
    return opset
