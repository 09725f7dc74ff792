"""Reading config nodes: a node typed against its schema (one line naming the key), the keys left at
MISSING, plain Python containers of a node, and a node frozen for the packages below the tasks (read-only,
attribute access as on the node, no omegaconf)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from types import MappingProxyType
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from cream.errors import CreamError


def fields(schema: type) -> list[str]:
    return [f.name for f in dataclasses.fields(schema)]


def typed(node: DictConfig, schema: type, where: str) -> DictConfig:
    try:
        return OmegaConf.merge(OmegaConf.structured(schema), node)
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or getattr(err, "key", "")
        msg = str(err).splitlines()[0]
        raise CreamError(
            f"invalid {where} config: {msg} (key '{key}'; valid keys: {', '.join(fields(schema))})"
        ) from None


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
    if isinstance(node, FrozenNode):
        return node.to_dict()
    if isinstance(node, DictConfig) or OmegaConf.is_config(node):
        return OmegaConf.to_container(node, resolve=True)
    return node


class FrozenNode(Mapping):
    """A config node's values, resolved and read-only: `node.key`, `node["key"]` and `node.get("key")` as on
    the node; nested mappings are FrozenNodes too (lists stay lists). Picklable (DDP spawn)."""

    __slots__ = ("_values",)

    def __init__(self, values: Mapping[str, Any]) -> None:
        frozen = {k: FrozenNode(v) if isinstance(v, Mapping) else v for k, v in values.items()}
        object.__setattr__(self, "_values", frozen)

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __getattr__(self, key: str) -> Any:
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(key) from None

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"settings are read-only: {key}")

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"FrozenNode({self.to_dict()!r})"

    def __reduce__(self) -> tuple:
        return FrozenNode, (self.to_dict(),)

    def to_dict(self) -> dict[str, Any]:
        return {k: v.to_dict() if isinstance(v, FrozenNode) else v for k, v in self._values.items()}


def frozen_map(node: Any) -> MappingProxyType:
    """A config node (or a mapping; None: empty) as a read-only view of its plain copy, one level deep (the
    commands' settings hold their dataset, config and slam.orb nodes so)."""
    return MappingProxyType(dict(to_dict(node) or {}))


def frozen(node: Any) -> FrozenNode:
    """A config node (or a mapping) as a FrozenNode, interpolations resolved."""
    return FrozenNode(to_dict(node))
