"""Hardware profiles (config group `hardware`) and what each TensorRT version can read from an ONNX file."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral
from typing import Any

from omegaconf import MISSING, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from cream import CONF_DIR
from cream.errors import CreamError
from cream.typed import typed

KINDS = ("jetson", "gpu", "cpu")
PRECISIONS = ("fp32", "fp16", "bf16", "int8")
# tensorrt: Table I's layers as the paper deployed them; cpu: cream.export.cpu_graph's rewrite (OpenVINO)
GRAPHS = ("tensorrt", "cpu")
PAPER_RESOLUTIONS = [[480, 640], [240, 320], [192, 640], [96, 320]]  # Table V, as [H, W]


@dataclass(kw_only=True)
class HardwareConfig:
    """Types only: conf/hardware/<name>.yaml holds every value (a profile of your own copies one)."""

    name: str = MISSING
    kind: str = MISSING  # one of KINDS
    description: str = MISSING
    jetpack: str | None = MISSING  # JetPack release the profile assumes (Jetsons)
    l4t: str | None = MISSING  # L4T release of that JetPack
    tensorrt: str | None = MISSING  # TensorRT version the ONNX must be readable by (None: no TensorRT)
    opset: int = MISSING  # ONNX opset of the export
    graph: str = MISSING  # one of GRAPHS: the form of the network the ONNX files hold
    precisions: list[str] = MISSING
    dla_cores: int = MISSING  # DLA engines on the module (0: none)
    nvpmodel_mode: int | None = MISSING  # `nvpmodel -m` id to time in (read ids off /etc/nvpmodel.conf)
    nvpmodel_name: str | None = MISSING  # the mode's name in /etc/nvpmodel.conf, checked by the bundle
    resolutions: list[list[int]] = MISSING  # [H, W] pairs; Table V's are PAPER_RESOLUTIONS
    warmup_ms: int = MISSING  # trtexec --warmUp
    timed_runs: int = MISSING  # trtexec --iterations / bench.py timed runs (the paper: 50)
    workspace_mib: int = MISSING  # trtexec --memPoolSize=workspace:<MiB>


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


def _is_seq(value: Any) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str | bytes)


# One frame's activations at batch 1 (and its ONNX export) stay within a few GB: 4096x4096 = 16.8 Mpixel.
MAX_PIXELS = 4096 * 4096


def check_resolutions(resolutions: Any, key: str = "resolutions") -> list[tuple[int, int]]:
    """[[H, W], ...] -> [(H, W), ...]; H and W must be positive multiples of 8 (three 2x downsamplings) and
    H*W at most MAX_PIXELS; `key` is the setting the one-line error names."""
    example = f"{key}=[[240,320]]"
    lists = not isinstance(resolutions, str | bytes) and isinstance(resolutions, Sequence)
    if not lists or not resolutions or not all(_is_seq(r) for r in resolutions):
        shown = [list(r) if _is_seq(r) else r for r in resolutions] if lists else resolutions
        raise CreamError(f"{key} must be a non-empty list of [H, W] pairs, got {shown!r} (e.g. {example})")
    out = []
    for res in resolutions:
        if len(res) != 2 or not all(isinstance(v, Integral) and not isinstance(v, bool) for v in res):
            raise CreamError(
                f"{key}: a resolution is a pair [H, W] of integers, got {list(res)!r} (e.g. {example})"
            )
        h, w = int(res[0]), int(res[1])
        if h <= 0 or w <= 0:
            raise CreamError(
                f"{key}: resolution {h}x{w} (HxW) must be positive multiples of 8 (e.g. {example})"
            )
        if h % 8 or w % 8:
            raise CreamError(
                f"{key}: resolution {h}x{w} (HxW) is not divisible by 8; use e.g. "
                f"{key}=[[{max(8, h // 8 * 8)},{max(8, w // 8 * 8)}]]"
            )
        if h * w > MAX_PIXELS:
            raise CreamError(
                f"{key}: resolution {h}x{w} (HxW) is {h * w / 1e6:.1f} Mpixel, above the 16.8 Mpixel "
                f"(4096x4096) one frame may have (memory); use a smaller one, e.g. {key}=[[480,640]]"
            )
        out.append((h, w))
    return out


def load_profile(node: Any) -> HardwareConfig:
    """A typed profile from a config node, a dict or a profile name in conf/hardware/."""
    if isinstance(node, str):
        path = CONF_DIR / "hardware" / f"{node}.yaml"
        if not path.is_file():
            valid = ", ".join(sorted(p.stem for p in path.parent.glob("*.yaml")))
            raise CreamError(f"unknown hardware profile '{node}' (valid: {valid})")
        node = OmegaConf.load(path)
        node.pop("defaults", None)  # the file's defaults list names its schema: HardwareConfig itself
    node = OmegaConf.create(node) if isinstance(node, dict) else node
    try:
        return OmegaConf.to_object(typed(node, HardwareConfig, "hardware"))
    except MissingMandatoryValue as err:
        raise CreamError(
            f"hardware profile '{node.get('name')}' sets no value for hardware.{err.key}: a conf/hardware "
            "file sets every key (copy a shipped one)"
        ) from None
