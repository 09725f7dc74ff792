"""Reading config nodes: the keys left at MISSING, and plain Python containers of a node."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf


def missing_keys(node: DictConfig, prefix: str = "") -> list[str]:
    """Keys left at MISSING (???), without resolving any interpolation."""
    out = []
    for key in node:
        child = node._get_node(key)
        if OmegaConf.is_missing(node, key):
            out.append(f"{prefix}{key}")
        elif isinstance(child, DictConfig) and not OmegaConf.is_interpolation(node, key):
            out += missing_keys(child, f"{prefix}{key}.")
    return out


def to_dict(node: Any) -> Any:
    """Plain python containers (safe for weights_only checkpoints and JSON)."""
    if isinstance(node, DictConfig) or OmegaConf.is_config(node):
        return OmegaConf.to_container(node, resolve=True)
    return node
