"""One LightningModule per training regime of the paper, over the shared DepthModule.

What a regime is (its stages, whether it transplants, which network it trains) is its row of the regime table
(`cream.regime_table`); DepthModule reads it, so each module here only names its row.
"""

from __future__ import annotations

from cream.regime_table import REGIMES, RegimeSpec, regime_spec
from cream.regimes.depth_module import DepthModule
from cream.regimes.video_module import (
    TensorVideoDistilRegime,
    VideoDistilRegime,
    VideoGivenRegime,
    VideoRegime,
)
from cream.registry import Registry


class TeacherRegime(DepthModule):
    """teacher: the large network trained with the depth loss."""

    regime = "teacher"


class TeacherHeadRegime(DepthModule):
    """teacher_head: the CReaM head of a pretrained teacher fitted with the depth loss (the source frozen)."""

    regime = "teacher_head"


class RandomRegime(DepthModule):
    """R: MSRA-initialised student, depth loss (Eq. 1)."""

    regime = "r"


class TensorRegime(DepthModule):
    """T: tensor loss (Eq. 2) with the solver untouched, then fine-tune everything with the depth loss."""

    regime = "t"


class TransplantRegime(DepthModule):
    """TR: the teacher's solver copied into the student and frozen; the depth loss trains the rest."""

    regime = "tr"


class TensorTransplantRegime(DepthModule):
    """T+TR: tensor loss for N1 epochs, then transplant and freeze the solver and fine-tune for N2."""

    regime = "t_tr"


class DistilRegime(DepthModule):
    """KD: output distillation, the teacher's depth on every frame plus the depth loss on labelled ones."""

    regime = "kd"


class AllLabelsRegime(DepthModule):
    """r_all: R with every training frame labelled, the upper bound of a few-labels experiment."""

    regime = "r_all"


REGIME_MODULES: Registry[type[DepthModule]] = Registry(
    "regime",
    {
        m.regime: m
        for m in (
            TeacherRegime,
            TeacherHeadRegime,
            RandomRegime,
            TensorRegime,
            TransplantRegime,
            TensorTransplantRegime,
            DistilRegime,
            AllLabelsRegime,
            VideoRegime,
            VideoGivenRegime,
            VideoDistilRegime,
            TensorVideoDistilRegime,
        )
    },
)

__all__ = [
    "REGIMES",
    "DepthModule",
    "REGIME_MODULES",
    "RegimeSpec",
    "regime_spec",
    "factory",  # the module factory: cream.regimes.factory
    "video_module",  # the video regimes: cream.regimes.video_module
    *[m.__name__ for m in REGIME_MODULES.values()],
]
