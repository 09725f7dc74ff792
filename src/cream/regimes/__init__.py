"""One LightningModule per training regime of the paper, over the shared DepthModule."""

from __future__ import annotations

from cream.regimes.base import DepthModule
from cream.transfer.transplant import transplant_solver


class TeacherRegime(DepthModule):
    """teacher: the large network trained with the depth loss."""

    regime = "teacher"


class RandomRegime(DepthModule):
    """R: MSRA-initialised student, depth loss (Eq. 1)."""

    regime = "r"


class TensorRegime(DepthModule):
    """T: tensor loss (Eq. 2) with the solver untouched, then fine-tune everything with the depth loss."""

    regime = "t"

    # The solver gets no gradient from the tensor loss, so it stays as initialised in stage 1 and is
    # trained with everything else in stage 2. Its requires_grad is never toggled: a layer frozen when DDP
    # wraps the model would never have its gradients synchronised after being freed.
    def stages(self) -> list[tuple[str, int]]:
        return [("tensor", self.tensor_epochs), ("depth", self.epochs)]


class TransplantRegime(DepthModule):
    """TR: the teacher's solver copied into the student and frozen; the depth loss trains the rest."""

    regime = "tr"

    def enter_stage(self, stage: str) -> None:
        transplant_solver(self.teacher, self.net, freeze=True)


class TensorTransplantRegime(DepthModule):
    """T+TR: tensor loss for N1 epochs, then transplant and freeze the solver and fine-tune for N2."""

    regime = "t_tr"

    def stages(self) -> list[tuple[str, int]]:
        return [("tensor", self.tensor_epochs), ("depth", self.epochs)]

    def enter_stage(self, stage: str) -> None:
        if stage == "depth":  # the solver is untouched by the tensor stage (no gradient reaches it)
            transplant_solver(self.teacher, self.net, freeze=True)


REGIME_MODULES: dict[str, type[DepthModule]] = {
    m.regime: m for m in (TeacherRegime, RandomRegime, TensorRegime, TransplantRegime, TensorTransplantRegime)
}

__all__ = ["DepthModule", "REGIME_MODULES", *[m.__name__ for m in REGIME_MODULES.values()]]
