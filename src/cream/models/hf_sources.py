"""What cream knows about each transformers depth-estimation architecture, read from its configuration.

Per `model_type`: the tensor the CReaM head reads by default (the decoder's last fusion, or its
full-resolution output); what the source's own output is (metric depth, or relative depth that the fitted
head turns into metres); the inputs it takes (`SourceShape`: patch size or total stride, square-only ViTs,
a fixed size). An architecture a later transformers adds gets the generic rule (its patch size or stride) and
names its layer with teacher.features; tests/test_hf_archs.py enumerates the registry.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cream.errors import CreamError, one_line
from cream.io import read_regular

# The tensor the head reads, per model_type.
HF_FEATURES = {
    "chmv2": "head.fusion_layers.3",
    "depth_anything": "neck.fusion_stage.layers.3",
    "depth_pro": "fusion_stage.final",
    "dpt": "neck.fusion_stage.layers.3",
    "glpn": "decoder.final_upsample",
    "prompt_depth_anything": "neck.fusion_stage.layers.3",
    "tipsv2_dpt": "neck.fusion_stage.layers.3",
    "zoedepth": "neck.fusion_stage.layers.3",
}
# What the source's own prediction is: metric depth (metres) or relative (affine-invariant, often disparity).
METRIC = {"chmv2", "depth_pro", "glpn", "tipsv2_dpt", "zoedepth"}
RELATIVE = {"dpt"}


@dataclass(frozen=True)
class SourceShape:
    """The inputs a source takes: sides in multiples of `multiple`, square if `square`, or exactly `fixed`."""

    multiple: int
    square: bool = False
    fixed: tuple[int, int] | None = None

    def size_for(self, h: int, w: int) -> tuple[int, int]:
        """The input for an (h, w) image: the smallest the source takes that holds it, aspect kept unless
        the source is square-only."""
        if self.fixed:
            return self.fixed
        m = self.multiple
        if self.square:
            h = w = max(h, w)
        return math.ceil(h / m) * m, math.ceil(w / m) * m

    def accepts(self, h: int, w: int) -> bool:
        if self.fixed:
            return (h, w) == self.fixed
        return (
            h > 0 and w > 0 and not (h % self.multiple or w % self.multiple)
            and (h == w or not self.square)
        )  # fmt: skip

    def rule(self) -> str:
        if self.fixed:
            return f"exactly {self.fixed[0]}x{self.fixed[1]}"
        return f"multiples of {self.multiple}" + (", square" if self.square else "")


def depth_kind(config: Any) -> str:
    """'metric', 'relative' or 'unknown': what the source's own output is (its head is fitted to metres
    either way)."""
    kind = getattr(config, "model_type", None)
    if kind in ("depth_anything", "prompt_depth_anything"):
        return "metric" if getattr(config, "depth_estimation_type", "relative") == "metric" else "relative"
    return "metric" if kind in METRIC else "relative" if kind in RELATIVE else "unknown"


def _patch(config: Any) -> int | None:
    for node in (getattr(config, "backbone_config", None), config):
        patch = getattr(node, "patch_size", None)
        if isinstance(patch, int) and patch > 0:
            return patch
    return None


def source_shape(config: Any) -> SourceShape:
    """The input rule of a transformers depth model, from its configuration."""
    kind = getattr(config, "model_type", None)
    if kind == "depth_pro":  # tiles of patch_size at the smallest of its scaled_images_ratios: fixed, square
        side = round(int(config.patch_size) / min(config.scaled_images_ratios))
        return SourceShape(int(config.image_model_config.patch_size), fixed=(side, side))
    if kind == "dpt":  # a plain (or hybrid) ViT neck assumes a square token grid
        square = getattr(config, "backbone_config", None) is None or bool(getattr(config, "is_hybrid", False))
        return SourceShape(_patch(config) or 16, square=square)
    patch = _patch(config)
    if patch:
        return SourceShape(patch)
    strides = getattr(config, "strides", None)
    return SourceShape(math.prod(int(s) for s in strides) if strides else 32)


# ----- reading a save_pretrained folder's own files (one line for any value transformers cannot take) -----
WEIGHT_SUFFIXES = (".safetensors", ".json", ".bin", ".pt", ".pth")


def folder_files(folder: Path) -> list[Path]:
    """The weight and configuration files of a model folder (what its hash covers), in name order."""
    return sorted(p for p in folder.iterdir() if p.suffix in WEIGHT_SUFFIXES)


def config_problem(err: BaseException, path: str) -> str:
    """The one line for a config.json transformers refuses: the key it names where it names one."""
    field = re.search(r"field '([^']+)'", str(err))
    cause = err.__cause__ or err  # a strict-dataclass error wraps the TypeError that says what is wrong
    detail = " ".join(str(cause).split(". Errors:")[0].split())[:160] or type(cause).__name__
    what = f"config.json key '{field.group(1)}'" if field else "config.json"
    return (
        f"teacher.path {path}: transformers cannot take {what} ({type(cause).__name__}: {detail}); fix "
        "that value, or save the model again with save_pretrained"
    )


def read_preprocessor(folder: Path, path: str, mean: Sequence[float], std: Sequence[float]) -> tuple:
    """(image_mean, image_std) of the folder's preprocessor_config.json, each 3 finite numbers (a single one
    is every channel's; std > 0); `mean`, `std` where the file or a key is absent; one line otherwise."""
    pre = folder / "preprocessor_config.json"
    if not pre.exists():
        return mean, std
    name = f"teacher.path {path}: preprocessor_config.json"
    try:
        spec = json.loads(read_regular(pre, "teacher.path ").decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise CreamError(f"{name} is not readable JSON ({one_line(err)[:120]})") from None
    if not isinstance(spec, dict):
        raise CreamError(
            f"{name} holds a JSON {type(spec).__name__}, not an object of preprocessing settings: save the "
            "model's image processor again with save_pretrained"
        )
    out = []
    for key, default, low in (("image_mean", mean, -math.inf), ("image_std", std, 0.0)):
        value = spec.get(key, default)
        values = [value] * 3 if isinstance(value, int | float) and not isinstance(value, bool) else value
        ok = isinstance(values, list | tuple) and len(values) == 3
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if not ok or not all(math.isfinite(v) and v > low for v in values):
            need = "3 numbers > 0" if low == 0 else "3 finite numbers"
            raise CreamError(f"{name} key '{key}' is {value!r}, expected {need} (one per RGB channel)")
        out.append([float(v) for v in values])
    return tuple(out)
