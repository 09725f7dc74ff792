"""Any depth network as the teacher: a frozen pretrained source under a fitted CReaM head.

The source is a transformers depth-estimation folder (`teacher=hf`) or any PyTorch module (`teacher=module`).
It runs frozen, in eval mode, under torch.inference_mode (bf16 where the device has it); a forward hook takes
its tensor at `features` (as torchdistill does) and stops the forward there. The CReaM head turns that tensor
into the one T matches and the solver TR transplants: a 1x1 bottleneck to 64 channels, a resize to the
student's resolution, a 3x3 64 -> 64 refinement and the 3x3 64 -> 1 solver (regime=teacher_head fits it with
the depth loss). Only the head is a child module: the source never enters a state_dict or a checkpoint; it is
read again from its folder or file, and its hash is recorded with the head.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cream.device import inference_precision
from cream.errors import CreamError, one_line
from cream.io import check_regular, hash_files
from cream.models.blocks import (
    FEATURE_CHANNELS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    DepthNet,
    NetworkError,
    Normalize,
    check_input_size,
    make_solver,
)
from cream.models.hf_sources import (
    HF_FEATURES,
    SourceShape,
    config_problem,
    depth_kind,
    folder_files,
    read_preprocessor,
    source_shape,
)
from cream.settings.checks import check_import_path as check_teacher_target

HF_EXTRA = "pip install -e '.[hf]' (transformers)"


class _Captured(Exception):  # noqa: N818 (control flow, not an error): the hooked tensor, ending the forward
    def __init__(self, tensor: Any) -> None:
        self.tensor = tensor


def _capture(module: nn.Module, inputs: Any, output: Any) -> None:
    raise _Captured(output)


def check_import_path(target: Any, key: str) -> None:
    """cream.settings.checks.check_import_path, raising a NetworkError (the teacher's)."""
    try:
        check_teacher_target(target, key)
    except CreamError as err:
        raise NetworkError(str(err)) from None


def teacher_class(target: str) -> type[nn.Module]:
    """The nn.Module subclass `teacher.target` names (`package.module.Class`), imported like `import`; a
    function or anything else is refused, so a config or a head file can only construct a network."""
    module_name, _, attr = str(target).rpartition(".")
    parts = str(target).split(".")
    if not module_name or not all(p.isidentifier() and not p.startswith("__") for p in parts):
        raise NetworkError(f"teacher.target '{target}' is not an import path like mypackage.nets.MyDepthNet")
    check_import_path(target, "teacher.target")  # nothing imported before this refusal
    try:
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        raise NetworkError(
            f"teacher.target '{target}' does not import ({type(err).__name__}: {err})"
        ) from None
    if not (inspect.isclass(obj) and issubclass(obj, nn.Module)):
        raise NetworkError(
            f"teacher.target '{target}' is not a torch.nn.Module subclass: cream only builds networks"
        )
    return obj


def source_hash(path: str | Path) -> str:
    """sha256 (16 hex digits) of a weights file, or of a folder's weight and config files."""
    path = Path(path)
    return hash_files(folder_files(path) if path.is_dir() else [path])


def source_of(teacher: Mapping[str, Any]) -> str | None:
    """The pretrained source a teacher config (or arch) names, as its head file records it: the resolved
    folder (hf), the resolved weights file or else the class (module); None for cream's own teachers."""
    if teacher.get("arch") == "hf":
        return str(Path(str(teacher["path"])).expanduser().resolve())
    if teacher.get("arch") != "module":
        return None
    weights = teacher.get("weights")
    return str(Path(str(weights)).resolve()) if weights else str(teacher["target"])


def source_facts(net: nn.Module | None) -> dict[str, Any] | None:
    """What a metrics.json states about a pretrained source (None for other networks): which it is, and
    whether its own output is metric or relative depth; the fitted head predicts metres either way."""
    record = getattr(net, "record", None)
    if not record:
        return None
    kind = record.get("source_depth", "unknown")
    return {
        "source": record.get("source"),
        "model_type": record.get("model_type"),
        "source_depth": kind,
        "head": "metric depth, fitted with the depth loss on labelled frames",
    }


class PretrainedTeacher(DepthNet):
    """features(x) = refine(resize(reduce(source tensor))) at x's resolution; forward = solver(features).

    Args:
        source: the frozen network (not registered: never trained, never saved).
        run: source, normalised input -> its output (the hook ends it early).
        features: module path of the tensor the head reads.
        mean, std: the source's own input normalisation.
        shape: the inputs the source takes (patch size or total stride, square-only, fixed size).
        input_size: [H, W] the source runs at (one `shape` accepts); None: `shape.size_for` the input.
        precision: fp32 or bf16 (autocast) for the source; the head always trains in fp32.
        record: what the head file records about the source (path, hash).
    """

    def __init__(
        self,
        *,
        source: nn.Module,
        run: Callable[[nn.Module, Tensor], Any],
        features: str,
        mean: Sequence[float],
        std: Sequence[float],
        shape: SourceShape,
        input_size: Sequence[int] | None,
        precision: str,
        record: dict[str, Any],
    ) -> None:
        super().__init__()
        self.shape, self.precision, self.record = shape, precision, record
        self.input_size = tuple(int(v) for v in input_size) if input_size else None
        if self.input_size and (len(self.input_size) != 2 or not shape.accepts(*self.input_size)):
            h, w = (list(self.input_size) * 2)[:2]  # [H] alone: a square
            fix = list(shape.size_for(max(1, h), max(1, w)))
            raise NetworkError(
                f"teacher.input_size={list(self.input_size)} is not an [H, W] the teacher takes "
                f"({shape.rule()}: its patch size or stride): use teacher.input_size={fix}"
            )
        self.normalize = Normalize(mean, std)
        source.eval()
        for p in source.parameters():
            p.requires_grad_(False)
        self.__dict__["source"] = source  # outside the module tree on purpose
        self._run, self.features_path = run, features
        try:
            source.get_submodule(features).register_forward_hook(_capture)
        except AttributeError:
            raise NetworkError(
                f"teacher.features '{features}' names no module of the teacher ({type(source).__name__}); "
                f"name one of its modules, e.g. {_examples(source)}"
            ) from None
        m = 2 * self.multiple
        probe = torch.rand(1, 3, *(self.input_size or shape.size_for(m, m)))
        channels = self._source_tensor(probe).shape[1]
        c = FEATURE_CHANNELS
        self.reduce = nn.Sequential(
            nn.Conv2d(channels, c, 1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)
        )
        self.refine = nn.Sequential(
            nn.Conv2d(c, c, 3, padding=1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)
        )
        self.solver = make_solver()
        self.init_solver()

    @property
    def multiple(self) -> int:
        """The source's input size multiple (patch size or total stride)."""
        return self.shape.multiple

    def _apply(self, fn: Callable, recurse: bool = True) -> PretrainedTeacher:
        self.source._apply(fn, recurse)  # .to(device), .to(memory_format=...) move the source too
        return super()._apply(fn, recurse)

    def train(self, mode: bool = True) -> PretrainedTeacher:
        super().train(mode)
        self.source.eval()  # always: its BatchNorm and dropout stay as pretrained
        return self

    def source_size(self, h: int, w: int) -> tuple[int, int]:
        return self.input_size or self.shape.size_for(h, w)

    def _forward_source(self, x: Tensor) -> Any:
        """The hooked tensor (None if the hook never ran); a failure inside the source is one line naming
        it, the input size and the nearest size it takes."""
        try:
            self._run(self.source, x)
        except _Captured as hit:
            return hit.tensor
        except Exception as err:  # noqa: BLE001 (any failure inside foreign code becomes one line)
            h, w = x.shape[-2:]
            near = self._nearest_size(h, w)
            fix = (
                f"the nearest it takes is {near[0]}x{near[1]}: teacher.input_size={list(near)}"
                if near
                else f"no size near it worked either ({self.shape.rule()} expected); set teacher.input_size"
            )
            raise NetworkError(
                f"teacher {self.record.get('source')} fails on a {h}x{w} input "
                f"({type(err).__name__}: {one_line(err)[:160]}); {fix}"
            ) from None
        return None

    def _nearest_size(self, h: int, w: int, tries: int = 12) -> tuple[int, int] | None:
        """The accepted size closest in area to (h, w) that the source really runs, found by trying."""
        m = self.multiple
        sides = [max(m, (math.ceil(v / m) + k) * m) for v in (h, w) for k in (-1, 0, 1, 2)]
        sizes = sorted(
            {(a, b) for a in sides for b in sides} - {(h, w)}, key=lambda s: abs(s[0] * s[1] - h * w)
        )
        for size in sizes[:tries]:
            try:
                self._run(self.source, torch.rand(1, 3, *size, device=self.solver.weight.device))
            except _Captured:
                pass  # the hooked layer ran: the source takes this size
            except Exception:  # noqa: BLE001, S112 (this size fails too: try the next)
                continue
            return size
        return None

    def _source_tensor(self, x: Tensor) -> Tensor:
        """The hooked tensor for a normalised input at the source's size, float32, outside inference mode."""
        autocast = torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16")
        with torch.inference_mode(), autocast:
            out = self._forward_source(x)
        if not (torch.is_tensor(out) and out.dim() == 4):
            what = f"a {tuple(out.shape)} tensor" if torch.is_tensor(out) else f"a {type(out).__name__}"
            raise NetworkError(
                f"teacher.features '{self.features_path}' gives {what}, not a (B, C, H, W) tensor: name a "
                "convolutional layer's module (a feature map)"
            )
        return out.float().clone()  # a normal tensor: the head's backward may save it

    def features(self, x: Tensor) -> Tensor:
        """RGB in [0, 1] (B,3,H,W) -> the head's (B,64,H,W) at the input's resolution."""
        check_input_size(x)
        h, w = x.shape[-2:]
        size = self.source_size(h, w)
        z = self.normalize(x)
        if size != (h, w):
            z = F.interpolate(z, size=size, mode="bilinear", align_corners=False)
        z = self.reduce(self._source_tensor(z))
        z = F.interpolate(z, size=(h, w), mode="bilinear", align_corners=False)
        return self.refine(z)


def _examples(model: nn.Module, n: int = 3) -> str:
    convs = [name for name, m in model.named_modules() if isinstance(m, nn.Conv2d | nn.ConvTranspose2d)]
    return ", ".join(convs[-n:]) or "a layer from print(model)"


# ----- builders (build_network archs "hf" and "module") ----------------------------------------------------
def _precision(precision: str) -> str:
    return inference_precision(precision, torch.device("cpu"), key="teacher.precision")


def _refuse_custom_code(folder: Path, path: str, registered: set[str]) -> None:
    """A folder whose config.json asks for its own code (auto_map) or names an architecture transformers does
    not register for depth estimation is refused before transformers reads it: it never offers to run code."""
    try:
        spec = json.loads((folder / "config.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise NetworkError(
            f"teacher.path {path}: config.json is not readable JSON ({one_line(err)[:120]})"
        ) from None
    if not isinstance(spec, dict):
        raise NetworkError(f"teacher.path {path}: config.json holds no JSON object")
    if "auto_map" in spec:
        raise NetworkError(
            f"teacher.path {path}: config.json has an auto_map (the folder's own Python code); cream never "
            "runs code from a model folder: use a model transformers itself provides"
        )
    kind = spec.get("model_type")
    if kind not in registered:
        raise NetworkError(
            f"teacher.path {path}: model_type {kind!r} is not a transformers depth-estimation model "
            f"(registered: {', '.join(sorted(registered))}); cream never runs code from a model folder"
        )


def hf_teacher(
    path: str,
    features: str | None = None,
    input_size: Sequence[int] | None = None,
    precision: str = "auto",
) -> PretrainedTeacher:
    """A transformers AutoModelForDepthEstimation folder (save_pretrained), read offline from safetensors."""
    folder = Path(str(path)).expanduser()
    for file in folder_files(folder) if folder.is_dir() else []:  # a FIFO or /dev/zero would hang a reader
        check_regular(file, "teacher.path ")
    if not (folder / "config.json").is_file():
        raise NetworkError(
            f"teacher.path {path} is not a local save_pretrained folder (no config.json there); cream never "
            "downloads: save the model with save_pretrained and pass its folder"
        )
    try:
        import transformers
        from transformers import AutoConfig, AutoModelForDepthEstimation
        from transformers.models.auto.modeling_auto import MODEL_FOR_DEPTH_ESTIMATION_MAPPING_NAMES
    except ImportError:
        raise NetworkError(f"teacher=hf needs transformers: {HF_EXTRA}") from None
    _refuse_custom_code(folder, path, set(MODEL_FOR_DEPTH_ESTIMATION_MAPPING_NAMES))
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    transformers.utils.logging.disable_progress_bar()
    transformers.utils.logging.set_verbosity_error()
    try:
        config = AutoConfig.from_pretrained(folder, local_files_only=True, trust_remote_code=False)
    except Exception as err:  # noqa: BLE001 (a value of the wrong type: TypeError, a strict-dataclass error)
        raise NetworkError(config_problem(err, path)) from None
    try:
        model = AutoModelForDepthEstimation.from_pretrained(
            folder, local_files_only=True, use_safetensors=True, trust_remote_code=False
        )
    except Exception as err:  # noqa: BLE001 (broken weights, or config values the model cannot be built from)
        raise NetworkError(
            f"teacher.path {path} is not a transformers depth-estimation model with safetensors weights "
            f"({type(err).__name__}: {one_line(err)[:160]}); save it again with save_pretrained"
        ) from None
    kind = getattr(config, "model_type", "?")
    features = features or HF_FEATURES.get(kind)
    if features is None:
        raise NetworkError(
            f"teacher.features=null: cream knows no default layer for model_type '{kind}'; name the tensor "
            f"the head should read with teacher.features=<module path> (e.g. {_examples(model)})"
        )
    mean, std = read_preprocessor(folder, path, IMAGENET_MEAN, IMAGENET_STD)
    record = {"source": source_of({"arch": "hf", "path": path}), "source_sha256": source_hash(folder)}
    record["model_type"], record["source_depth"] = kind, depth_kind(config)
    return PretrainedTeacher(
        source=model,
        run=lambda m, x: m(pixel_values=x),
        features=features,
        mean=mean,
        std=std,
        shape=source_shape(config),
        input_size=input_size,
        precision=_precision(precision),
        record=record,
    )


def module_teacher(
    target: str,
    features: str,
    kwargs: dict[str, Any] | None = None,
    weights: str | None = None,
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
    input_multiple: int = 32,
    input_size: Sequence[int] | None = None,
    precision: str = "auto",
    weights_state: Any = None,
) -> PretrainedTeacher:
    """Any PyTorch module: teacher.target builds it with teacher.kwargs, teacher.weights (a state_dict file,
    read weights-only by cream.runtime.checkpoint.build_from_files, which passes it as `weights_state`) fills
    it, teacher.features names the layer whose output the head reads."""
    if not features:
        raise NetworkError("teacher=module needs teacher.features=<module path> (the layer the head reads)")
    if weights and weights_state is None:
        raise NetworkError(
            f"teacher.weights {weights}: cream.runtime reads weights files; build with "
            "cream.runtime.checkpoint.build_from_files (or pass weights_state, its state_dict)"
        )
    net = teacher_class(target)(**dict(kwargs or {}))
    if weights:
        state = weights_state
        state = state.get("state_dict", state) if isinstance(state, dict) else state
        try:
            net.load_state_dict(state)
        except (RuntimeError, TypeError, AttributeError) as err:
            raise NetworkError(
                f"teacher.weights {weights} does not fit {target}: {one_line(err)[:200]}"
            ) from None
    source = source_of({"arch": "module", "target": target, "weights": weights})
    record = {"source": source, "source_sha256": source_hash(weights) if weights else None}
    return PretrainedTeacher(
        source=net,
        run=lambda m, x: m(x),
        features=features,
        mean=mean,
        std=std,
        shape=SourceShape(int(input_multiple)),
        input_size=input_size,
        precision=_precision(precision),
        record=record,
    )
