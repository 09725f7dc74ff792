"""The evaluation protocol: everything besides the weights that decides the numbers, in one object.

The DataModule builds it once (`dm.protocol(split=..., ...)`); the metrics, the figures, the reports and
every metrics.json read it. Two rows of a report compare only if their protocols agree. The rule for which
pixels are scored is here, once: `in_caps` (the dataset's valid mask) and `scored_mask` (metrics, figures).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

# The keys two rows must share to be compared; a key a row does not record matches anything.
COMPARED = (
    "dataset", "split", "min_depth", "max_depth", "crop", "crop_fractional", "averaging", "median_scaling",
    "flip_tta", "gt_source", "images",
)  # fmt: skip


def in_caps(depth: Any, min_depth: float, max_depth: float) -> Any:
    """Ground truth that counts (numpy or torch): inside the caps; 0, NaN and inf never do (NaN compares
    False, inf lies outside)."""
    return (depth > min_depth) & (depth < max_depth)


def crop_mask(
    height: int, width: int, crop: Sequence[float] | None, fractional: bool = False
) -> torch.Tensor:
    """Boolean (H, W) mask that is True inside the evaluation crop.

    Args:
        height: Image height H (of the ground truth).
        width: Image width W.
        crop: None (whole image) or (top, bottom, left, right), half-open like python slicing. Pixel
            values are defined at the ground truth's resolution (NYU Eigen crop: (45, 471, 41, 601)).
        fractional: The four numbers are fractions of H and W (KITTI Garg crop), converted with
            ``int(frac * size)`` as the monodepth2/BTS evaluation code does.

    Raises:
        ValueError: If the crop is malformed, empty or falls outside the image.
    """
    mask = torch.zeros(height, width, dtype=torch.bool)
    if crop is None:
        mask[:] = True
        return mask
    if len(crop) != 4:
        raise ValueError(f"crop must be (top, bottom, left, right), got {tuple(crop)}")
    if fractional:
        if not all(0.0 <= float(c) <= 1.0 for c in crop):
            raise ValueError(f"fractional crop values must lie in [0, 1], got {tuple(crop)}")
        top, bottom = int(crop[0] * height), int(crop[1] * height)
        left, right = int(crop[2] * width), int(crop[3] * width)
    else:
        if not all(float(c).is_integer() for c in crop):
            raise ValueError(f"pixel crop must be integers, got {tuple(crop)} (use crop_fractional=True?)")
        top, bottom, left, right = (int(c) for c in crop)
    if not (0 <= top < bottom <= height and 0 <= left < right <= width):
        raise ValueError(
            f"crop rows {top}:{bottom}, cols {left}:{right} falls outside (or is empty in) the "
            f"{height}x{width} ground truth"
        )
    mask[top:bottom, left:right] = True
    return mask


def scored_mask(
    gt: torch.Tensor,
    valid: torch.Tensor | None,
    min_depth: float,
    max_depth: float,
    crop: Sequence[float] | None,
    crop_fractional: bool = False,
) -> torch.Tensor:
    """The pixels the metrics score, (..., H, W) bool: in the caps, inside the crop, and valid."""
    mask = in_caps(gt, min_depth, max_depth)
    mask &= crop_mask(*gt.shape[-2:], crop, crop_fractional).to(gt.device)
    if valid is not None:
        mask &= valid.to(device=gt.device, dtype=torch.bool)
    return mask


@dataclass(frozen=True, kw_only=True)
class Protocol:
    """How a split is scored; `source` holds what the dataset adds (its ground-truth kind, layout, ...)."""

    dataset: str
    min_depth: float
    max_depth: float
    crop: tuple[float, ...] | None = None
    crop_fractional: bool = False
    split: str = "test"
    averaging: str = "image"  # image: per image, then the mean; pixel: pooled over the split
    images: int | None = None  # how many images were scored (None: the whole split, not counted)
    gt_source: str | None = None  # a ground truth chosen in the config (e.g. KITTI dataset.gt)
    median_scaling: bool = False
    flip_tta: bool = False
    input_size: tuple[int, int] | None = None  # the network's (H, W)
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def metric_kwargs(self) -> dict[str, Any]:
        """Caps and crop, as DepthMetrics and compute_depth_metrics take them."""
        return {
            "min_depth": self.min_depth,
            "max_depth": self.max_depth,
            "crop": self.crop,
            "crop_fractional": self.crop_fractional,
        }

    def scored(self, gt: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        return scored_mask(gt, valid, self.min_depth, self.max_depth, self.crop, self.crop_fractional)

    def replace(self, **changes: Any) -> Protocol:
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """The metrics.json form: flat, lists for tuples, the dataset's own keys beside the rest."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "source"}
        out["crop"] = list(self.crop) if self.crop is not None else None
        out["input_size"] = list(self.input_size) if self.input_size is not None else None
        if self.images is None:  # not counted: matches any count in a report
            del out["images"]
        return {**self.source, **out}

    def line(self) -> str:
        return protocol_line(self.to_json())


def protocol_line(proto: dict[str, Any]) -> str:
    """One sentence naming a recorded protocol (a metrics.json's; keys it lacks read as defaults)."""
    crop = proto.get("crop")
    crop_s = "none" if crop is None else f"{crop}{' (fractions)' if proto.get('crop_fractional') else ''}"
    images = f", {proto['images']} images" if proto.get("images") else ""
    return (
        f"{proto.get('dataset')} {proto.get('split')} split{images}; caps {proto.get('min_depth')}-"
        f"{proto.get('max_depth')} m; crop {crop_s}; "
        f"ground truth {proto.get('gt_source') or 'dataset default'}; "
        f"{proto.get('averaging')} averaging; flip TTA {'on' if proto.get('flip_tta') else 'off'}"
        f"{'; median scaling per image' if proto.get('median_scaling') else ''}"
        f"{_source_phrase(proto.get('pretrained_source'))}"
    )


def _source_phrase(facts: dict[str, Any] | None) -> str:
    if not facts:
        return ""
    kind, depth = facts.get("model_type"), facts.get("source_depth")
    return f"; a pretrained {kind} source ({depth} depth) under a metric head"
