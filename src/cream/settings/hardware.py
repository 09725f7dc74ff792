"""A hardware profile (config group `hardware`) as a typed node, and the resolutions a command may time or
export: checked values, one line naming the key otherwise."""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import MissingMandatoryValue

from cream import CONF_DIR
from cream.errors import CreamError
from cream.settings.nodes import typed
from cream.settings.schemas import HardwareConfig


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
