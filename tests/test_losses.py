"""Masked depth losses and the tensor loss: hand-worked values, masking, gradients, edge cases."""

from __future__ import annotations

import math

import pytest
import torch

from cream.losses import (
    DEPTH_LOSSES,
    BerHuLoss,
    L1Loss,
    L2Loss,
    SILogLoss,
    TensorLoss,
    build_depth_loss,
)

ALL = [L2Loss, L1Loss, BerHuLoss, SILogLoss]


def val(x: torch.Tensor) -> float:
    return float(x.detach())


def t(values) -> torch.Tensor:
    """(1,1,H,W) float tensor from a nested list."""
    return torch.tensor(values, dtype=torch.float64)[None, None]


def test_l2_l1_hand_computed():
    pred, gt = t([[1.0, 3.0], [2.0, 2.0]]), t([[2.0, 1.0], [2.0, 5.0]])  # residuals -1, 2, 0, -3
    valid = torch.ones_like(gt, dtype=torch.bool)
    assert val(L2Loss()(pred, gt, valid)) == pytest.approx((1 + 4 + 0 + 9) / 4)
    assert val(L1Loss()(pred, gt, valid)) == pytest.approx((1 + 2 + 0 + 3) / 4)
    valid[0, 0, 1, 1] = False
    assert val(L2Loss()(pred, gt, valid)) == pytest.approx(5 / 3)


@pytest.mark.parametrize("cls", ALL)
def test_invalid_gt_ignored_and_no_nan(cls):
    pred = t([[1.5, 2.0], [3.0, 4.0]]).requires_grad_()
    gt = t([[1.0, 0.0], [math.nan, math.inf]])
    valid = torch.ones_like(
        gt, dtype=torch.bool
    )  # says True everywhere: the loss must still ignore 0/NaN/inf
    loss = cls()(pred, gt, valid)
    ref = cls()(pred[..., :1, :1], gt[..., :1, :1], valid[..., :1, :1])
    assert torch.isfinite(loss) and val(loss) == pytest.approx(val(ref))
    loss.backward()
    assert torch.isfinite(pred.grad).all()
    assert pred.grad[0, 0, 0, 0] != 0
    assert torch.equal(pred.grad.flatten()[1:], torch.zeros(3, dtype=pred.dtype))


@pytest.mark.parametrize("cls", ALL)
def test_gradient_only_through_valid(cls):
    torch.manual_seed(0)
    pred = (torch.rand(2, 1, 4, 4, dtype=torch.float64) + 0.5).requires_grad_()
    gt = torch.rand(2, 1, 4, 4, dtype=torch.float64) + 0.5
    valid = torch.rand(2, 1, 4, 4) > 0.5
    cls()(pred, gt, valid).backward()
    assert torch.equal(pred.grad[~valid], torch.zeros_like(pred.grad[~valid]))
    assert (pred.grad[valid] != 0).all()


@pytest.mark.parametrize("cls", ALL)
def test_empty_mask_zero_with_grad(cls):
    pred = torch.rand(2, 1, 3, 3, requires_grad=True)
    gt = torch.rand(2, 1, 3, 3) + 0.1
    loss = cls()(pred, gt, torch.zeros_like(gt, dtype=torch.bool))
    assert val(loss) == 0.0 and loss.grad_fn is not None
    loss.backward()
    assert torch.equal(pred.grad, torch.zeros_like(pred))


@pytest.mark.parametrize("cls", ALL)
def test_perfect_prediction_finite_grad(cls):
    gt = torch.rand(1, 1, 3, 3) + 0.5
    pred = gt.clone().requires_grad_()
    loss = cls()(pred, gt, torch.ones_like(gt, dtype=torch.bool))
    loss.backward()
    assert val(loss) == pytest.approx(0.0, abs=1e-5) and torch.isfinite(pred.grad).all()


def test_berhu_regimes():
    # residuals 1, 2, 10 -> c = 0.2 * 10 = 2: |r| <= 2 is L1, above it (r^2 + c^2) / (2c)
    pred, gt = t([[2.0, 3.0, 11.0]]), t([[1.0, 1.0, 1.0]])
    valid = torch.ones_like(gt, dtype=torch.bool)
    got = val(BerHuLoss()(pred, gt, valid))
    assert got == pytest.approx((1 + 2 + (100 + 4) / 4) / 3)
    # the branches meet at r = c (continuity), and c follows the batch's largest *valid* residual
    valid[0, 0, 0, 2] = False  # max residual now 2 -> c = 0.4: residual 1 and 2 are both in the L2 regime
    got = val(BerHuLoss()(pred, gt, valid))
    assert got == pytest.approx(((1 + 0.16) / 0.8 + (4 + 0.16) / 0.8) / 2)
    assert val(BerHuLoss(threshold_ratio=1.0)(pred, gt, valid)) == pytest.approx(1.5)  # all L1


def test_berhu_threshold_detached():
    pred = t([[2.0, 5.0]]).requires_grad_()
    gt = t([[1.0, 1.0]])
    BerHuLoss()(pred, gt, torch.ones_like(gt, dtype=torch.bool)).backward()
    # c = 0.8; both in L2 regime; d/dpred (r^2 + c^2)/(2c) / N = r / (c N) with c constant
    assert pred.grad.flatten().tolist() == pytest.approx([1 / 0.8 / 2, 4 / 0.8 / 2])


def test_silog_hand_computed():
    pred, gt = t([[2.0, 1.0]]), t([[1.0, 1.0]])
    valid = torch.ones_like(gt, dtype=torch.bool)
    g = [math.log(2.0), 0.0]
    mean_g, mean_g2 = sum(g) / 2, sum(x * x for x in g) / 2
    want = 10 * math.sqrt(mean_g2 - 0.85 * mean_g**2)
    assert val(SILogLoss()(pred, gt, valid)) == pytest.approx(want)
    # lambda = 1 is fully scale invariant: a global scale costs nothing
    assert val(SILogLoss(lambd=1.0)(gt * 3, gt, valid)) == pytest.approx(0.0, abs=1e-4)
    # non-positive predictions are clamped before the log, never NaN
    assert torch.isfinite(SILogLoss()(t([[-1.0, 0.0]]), gt, valid))


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="does not match"):
        L2Loss()(torch.ones(1, 1, 2, 2), torch.ones(1, 1, 2, 3), torch.ones(1, 1, 2, 3, dtype=torch.bool))
    with pytest.raises(ValueError, match="valid shape"):
        L1Loss()(torch.ones(1, 1, 2, 2), torch.ones(1, 1, 2, 2), torch.ones(1, 1, 2, 3, dtype=torch.bool))


def test_tensor_loss():
    student = torch.zeros(2, 3, 2, 2, requires_grad=True)
    teacher = torch.ones(2, 3, 2, 2, requires_grad=True)
    teacher_vals = teacher.detach().clone()
    teacher_vals[0, :, 0, 0] = 3.0
    loss = TensorLoss()(student, teacher_vals)
    assert val(loss) == pytest.approx((3 * 9 + 21 * 1) / 24)
    mask = torch.zeros(2, 1, 2, 2, dtype=torch.bool)
    mask[0, 0, 0, 0] = True
    masked = TensorLoss()(student, teacher_vals, mask)
    assert val(masked) == pytest.approx(9.0)
    masked.backward()
    assert (student.grad[0, :, 0, 0] != 0).all() and int((student.grad != 0).sum()) == 3
    # teacher is a frozen target: no gradient reaches it
    TensorLoss()(student, teacher).backward()
    assert teacher.grad is None
    empty = TensorLoss()(student, teacher, torch.zeros(2, 1, 2, 2, dtype=torch.bool))
    assert val(empty) == 0.0 and empty.grad_fn is not None
    with pytest.raises(ValueError, match="do not match"):
        TensorLoss()(student, torch.ones(2, 4, 2, 2))
    with pytest.raises(ValueError, match="mask shape"):
        TensorLoss()(student, teacher, torch.ones(2, 3, 2, 2, dtype=torch.bool))


def test_registry_and_build():
    assert set(DEPTH_LOSSES) == {"l2", "l1", "berhu", "silog"}
    assert isinstance(build_depth_loss("silog", lambd=0.5), SILogLoss)
    assert build_depth_loss("silog", lambd=0.5).lambd == 0.5
    with pytest.raises(ValueError, match=r"unknown loss 'huber' \(valid: berhu, l1, l2, silog\)"):
        build_depth_loss("huber")
