"""Depth networks: the Table I student, FastDepth (a peer student), the ResNet teacher, pretrained teachers
under a fitted CReaM head (`hf`, `module`), and a builder from a plain config dict."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from cream.models.blocks import DepthNet, NetworkError, Normalize
from cream.models.fastdepth import FastDepth
from cream.models.pretrained import PretrainedTeacher, hf_teacher, module_teacher
from cream.models.student import Student
from cream.models.teacher import EncoderLoadReport, Teacher
from cream.registry import Registry

ARCHS: Registry[Callable[..., DepthNet]] = Registry(
    "network arch",
    {
        "student": Student,
        "fastdepth": FastDepth,
        "teacher": Teacher,
        "hf": hf_teacher,  # a transformers depth-estimation folder under a fitted head
        "module": module_teacher,  # any PyTorch module under a fitted head
    },
    error=NetworkError,
)
PRETRAINED_ARCHS = ("hf", "module")  # teachers whose head regime=teacher_head fits
STUDENT_ARCHS = ("student", "fastdepth")  # real-time networks: distilled, exported, timed


def build_network(cfg: Mapping[str, Any]) -> DepthNet:
    """Build a network from {"arch": one of ARCHS, **constructor kwargs}."""
    kwargs = dict(cfg)
    arch = kwargs.pop("arch", None)
    build = ARCHS.lookup(arch)
    try:
        return build(**kwargs)
    except TypeError as err:  # a misspelt key must fail loudly, naming the arch
        raise NetworkError(f"bad options for arch {arch!r}: {err}") from err


__all__ = [
    "ARCHS",
    "DepthNet",
    "EncoderLoadReport",
    "FastDepth",
    "NetworkError",
    "Normalize",
    "PRETRAINED_ARCHS",
    "PretrainedTeacher",
    "STUDENT_ARCHS",
    "Student",
    "Teacher",
    "build_network",
    # the modules other packages may import (cream.models.<module>); any other module is the package's own
    "blocks",
    "fastdepth",
    "peers",
    "pretrained",
    "pruning",
    "stats",
    "student",
]
