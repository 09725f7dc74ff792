"""Typed config nodes: a node merged into its dataclass schema, with a one-line error naming the key.

The bottom layer of the config checks: cream.config (regime, dataset) and cream.export.profiles (hardware)
use it, so no subpackage imports cream.config.
"""

from __future__ import annotations

import dataclasses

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
