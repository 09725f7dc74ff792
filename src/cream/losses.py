"""Masked depth losses (L2 = the paper's Eq. 1, L1, berHu, SILog) and the tensor loss (Eq. 2).

Every loss takes ``pred``/``gt`` (B,1,H,W) and a bool ``valid`` (B,1,H,W). Beyond ``valid``, non-finite
GT and GT <= 0 are always ignored. Invalid pixels are removed with ``torch.where`` on both the value and
the GT fed to the arithmetic: multiplying by a mask would turn NaN GT into NaN (NaN * 0 = NaN), in the
loss and in its gradient. An empty mask gives a zero loss that is still connected to ``pred``.
"""

from __future__ import annotations

import torch
from torch import nn

from cream.registry import Registry


def _depth_mask(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None) -> torch.Tensor:
    """Check shapes and return the bool mask of usable pixels."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred shape {tuple(pred.shape)} does not match gt {tuple(gt.shape)}")
    mask = torch.isfinite(gt) & (gt > 0)
    if valid is not None:
        if valid.shape != gt.shape:
            raise ValueError(f"valid shape {tuple(valid.shape)} does not match gt {tuple(gt.shape)}")
        mask = mask & valid.bool()
    return mask


def _safe_gt(gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """GT with invalid pixels replaced by 1, so no NaN/inf reaches the forward or backward pass."""
    return torch.where(mask, gt, torch.ones_like(gt))


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` over ``mask`` (broadcastable); 0 with a live grad_fn when the mask is empty."""
    mask = mask.expand_as(x)
    total = torch.where(mask, x, torch.zeros_like(x)).sum()
    return total / mask.sum().clamp_min(1)


class L2Loss(nn.Module):
    """Mean squared error over valid pixels (the paper's Eq. 1 depth loss)."""

    def forward(
        self, pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None
    ) -> torch.Tensor:
        mask = _depth_mask(pred, gt, valid)
        return _masked_mean((pred - _safe_gt(gt, mask)).square(), mask)


class L1Loss(nn.Module):
    """Mean absolute error over valid pixels."""

    def forward(
        self, pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None
    ) -> torch.Tensor:
        mask = _depth_mask(pred, gt, valid)
        return _masked_mean((pred - _safe_gt(gt, mask)).abs(), mask)


class BerHuLoss(nn.Module):
    """Reverse Huber (Laina et al. 2016): |r| if |r| <= c else (r^2 + c^2) / (2c).

    ``c = threshold_ratio * max |r|`` over the valid pixels of the batch, detached (a constant per batch).
    """

    def __init__(self, threshold_ratio: float = 0.2) -> None:
        super().__init__()
        if threshold_ratio <= 0:
            raise ValueError(f"threshold_ratio must be > 0, got {threshold_ratio}")
        self.threshold_ratio = threshold_ratio

    def forward(
        self, pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None
    ) -> torch.Tensor:
        mask = _depth_mask(pred, gt, valid)
        r = (pred - _safe_gt(gt, mask)).abs()
        r_valid = torch.where(mask, r, torch.zeros_like(r))
        c = self.threshold_ratio * r_valid.detach().max()
        # c == 0 (perfect fit or empty mask) would make the unused L2 branch 0/0 and poison the gradient.
        c = c.clamp_min(torch.finfo(r.dtype).eps)
        per_pixel = torch.where(r <= c, r, (r.square() + c.square()) / (2 * c))
        return _masked_mean(per_pixel, mask)


class SILogLoss(nn.Module):
    """Scale-invariant log loss (Eigen et al.), as BTS uses it.

    ``scale * sqrt(mean(g^2) - lambd * mean(g)^2)`` with ``g = ln(max(pred, eps)) - ln(gt)``.
    """

    def __init__(self, lambd: float = 0.85, scale: float = 10.0, eps: float = 1e-6) -> None:
        super().__init__()
        self.lambd = lambd
        self.scale = scale
        self.eps = eps

    def forward(
        self, pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None
    ) -> torch.Tensor:
        mask = _depth_mask(pred, gt, valid)
        g = pred.clamp_min(self.eps).log() - _safe_gt(gt, mask).log()
        var = _masked_mean(g.square(), mask) - self.lambd * _masked_mean(g, mask).square()
        # sqrt has an infinite slope at 0 (perfect fit, empty mask): the clamp keeps gradients finite.
        loss = self.scale * var.clamp_min(1e-12).sqrt()
        # where(), not an `if`, so there is no host sync on GPU; an empty mask gives exactly 0.
        return torch.where(mask.any(), loss, torch.zeros_like(loss))


class TensorLoss(nn.Module):
    """Mean squared difference of two (B,C,H,W) feature tensors (the paper's Eq. 2 tensor loss).

    The target (teacher penultimate activations) is detached: the teacher is frozen. An optional
    (B,1,H,W) bool ``mask`` restricts the mean to the selected spatial positions (all channels).
    """

    def forward(
        self, student: torch.Tensor, teacher: torch.Tensor, mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        if student.shape != teacher.shape:
            raise ValueError(
                f"student features {tuple(student.shape)} do not match teacher {tuple(teacher.shape)}"
            )
        sq = (student - teacher.detach()).square()
        if mask is None:
            return sq.mean()
        expected = (student.shape[0], 1, *student.shape[2:])
        if tuple(mask.shape) != expected:
            raise ValueError(f"mask shape {tuple(mask.shape)} must be {expected}")
        return _masked_mean(sq, mask.bool())


DEPTH_LOSSES: Registry[type[nn.Module]] = Registry(
    "loss", {"l2": L2Loss, "l1": L1Loss, "berhu": BerHuLoss, "silog": SILogLoss}
)


def build_depth_loss(name: str, **kwargs) -> nn.Module:
    """Instantiate a depth loss by registry name (``l2``, ``l1``, ``berhu``, ``silog``)."""
    return DEPTH_LOSSES.lookup(name)(**kwargs)
