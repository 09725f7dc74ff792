"""What cream knows about each transformers depth-estimation architecture, read from its configuration.

Per `model_type`: the tensor the CReaM head reads by default (the decoder's last fusion, or its
full-resolution output); what the source's own output is (metric depth, or relative depth that the fitted
head turns into metres); the inputs it takes (`SourceShape`: patch size or total stride, square-only ViTs,
a fixed size). An architecture a later transformers adds gets the generic rule (its patch size or stride) and
names its layer with teacher.features; tests/test_hf_archs.py enumerates the registry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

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
