"""Depth networks: the Table I student, the ResNet teacher, and a builder from a plain config dict."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cream.models.blocks import DepthNet, NetworkError, Normalize
from cream.models.student import Student
from cream.models.teacher import EncoderLoadReport, Teacher

ARCHS: dict[str, type[DepthNet]] = {"student": Student, "teacher": Teacher}


def build_network(cfg: Mapping[str, Any]) -> DepthNet:
    """Build a network from {"arch": "student" | "teacher", **constructor kwargs}."""
    kwargs = dict(cfg)
    arch = kwargs.pop("arch", None)
    if arch not in ARCHS:
        raise NetworkError(f"unknown network arch {arch!r}; valid archs: {', '.join(sorted(ARCHS))}")
    try:
        return ARCHS[arch](**kwargs)
    except TypeError as err:  # a misspelt key must fail loudly, naming the arch
        raise NetworkError(f"bad options for arch {arch!r}: {err}") from err


__all__ = [
    "ARCHS",
    "DepthNet",
    "EncoderLoadReport",
    "NetworkError",
    "Normalize",
    "Student",
    "Teacher",
    "build_network",
]
