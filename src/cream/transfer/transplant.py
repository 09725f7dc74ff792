"""The solver transplant (TR): copy the teacher's last layer into the student and freeze it."""

from __future__ import annotations

import logging

import torch
from torch import nn

from cream.errors import CreamError
from cream.models.blocks import set_trainable

log = logging.getLogger(__name__)


@torch.no_grad()
def transplant_solver(teacher: nn.Module, student: nn.Module, freeze: bool = True) -> dict[str, list[int]]:
    """Check shapes, copy `teacher.solver` into `student.solver`, optionally freeze it, and log it.

    Returns the copied parameter names and shapes (for the run log).
    """
    src, dst = teacher.solver.state_dict(), student.solver.state_dict()
    if src.keys() != dst.keys():
        raise CreamError(
            f"teacher solver has parameters {sorted(src)}, student solver {sorted(dst)}: cannot transplant"
        )
    for name, tensor in src.items():
        if tensor.shape != dst[name].shape:
            raise CreamError(
                f"teacher solver {name} has shape {tuple(tensor.shape)} but the student's is "
                f"{tuple(dst[name].shape)}: the teacher's penultimate tensor must have "
                f"{student.feature_channels} channels to transplant"
            )
    for name, tensor in src.items():
        dst[name].copy_(tensor.to(dst[name].device, dst[name].dtype))
    if freeze:
        set_trainable(student.solver, False)
    copied = {name: list(t.shape) for name, t in src.items()}
    log.info("transplanted teacher solver into student (%s), frozen=%s", copied, freeze)
    return copied
