"""Fold every BatchNorm of a depth network into the conv or deconv before it (and a student's adapter into its
solver), for deployment.

TensorRT and ONNX Runtime fuse Conv+BN themselves, but the legacy exporter leaves the BNs that follow a
Concat (Downsample) or a ConvTranspose (Upsample) as BatchNormalization nodes. Folding them here gives one
graph for every backend, with no BatchNormalization node left.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from cream.models.blocks import Downsample, NonBottleneck, Upsample
from cream.models.fastdepth import ConvBNReLU


class FoldedDownsample(nn.Module):
    """Downsample with its BN folded: the conv channels into the conv, the pooled channels into an affine."""

    def __init__(self, block: Downsample) -> None:
        super().__init__()
        n_conv = block.conv.out_channels
        bn = block.bn
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        shift = bn.bias - bn.running_mean * scale
        conv_bn = nn.BatchNorm2d(n_conv, eps=bn.eps).eval()
        with torch.no_grad():
            for name in ("weight", "bias", "running_mean", "running_var"):
                getattr(conv_bn, name).copy_(getattr(bn, name)[:n_conv])
        self.conv = fuse_conv_bn_eval(block.conv, conv_bn)
        self.pool = block.pool
        # max-pool does not commute with a negative scale, so the affine stays after the pool
        self.register_buffer("pool_scale", scale[n_conv:].detach().view(1, -1, 1, 1).clone())
        self.register_buffer("pool_shift", shift[n_conv:].detach().view(1, -1, 1, 1).clone())

    def forward(self, x: Tensor) -> Tensor:
        pooled = self.pool(x) * self.pool_scale + self.pool_shift
        return F.relu(torch.cat([self.conv(x), pooled], dim=1))


def _fold_nonbottleneck(block: NonBottleneck) -> None:
    block.conv1_h = fuse_conv_bn_eval(block.conv1_h, block.bn1)
    block.conv2_h = fuse_conv_bn_eval(block.conv2_h, block.bn2)
    block.bn1, block.bn2 = nn.Identity(), nn.Identity()
    block.dropout = nn.Identity()  # inference mode: dropout is the identity


def _fold_upsample(block: Upsample) -> None:
    block.deconv = fuse_conv_bn_eval(block.deconv, block.bn, transpose=True)
    block.bn = nn.Identity()


def _fold_adapter(net: nn.Module) -> None:
    """A student's 1x1 adapter (no bias) into the solver after it: solver(A x) is one conv on x, exactly
    (zero padding commutes with a bias-free linear map)."""
    adapter, solver = getattr(net, "adapter", None), getattr(net, "solver", None)
    if not isinstance(adapter, nn.Conv2d):
        return
    if adapter.kernel_size != (1, 1) or adapter.bias is not None or adapter.groups != 1:
        raise ValueError(f"cannot fold adapter {adapter}: expected a bias-free 1x1 convolution")
    merged = nn.Conv2d(
        adapter.in_channels,
        solver.out_channels,
        solver.kernel_size,
        solver.stride,
        solver.padding,
        bias=solver.bias is not None,
    )
    merged.weight.copy_(torch.einsum("ockl,cn->onkl", solver.weight, adapter.weight[:, :, 0, 0]))
    if solver.bias is not None:
        merged.bias.copy_(solver.bias)
    net.solver, net.adapter = merged, None
    net.feature_channels = adapter.in_channels


@torch.no_grad()
def fold_batchnorm(net: nn.Module) -> nn.Module:
    """A folded copy of `net` in eval mode (the original is untouched), a student's adapter folded into its
    solver; raises if a BN is left over."""
    net = copy.deepcopy(net).eval()
    _fold_adapter(net)
    for parent in list(net.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, ConvBNReLU):
                child.conv, child.bn = fuse_conv_bn_eval(child.conv, child.bn), nn.Identity()
            elif isinstance(child, Downsample):
                setattr(parent, name, FoldedDownsample(child))
            elif isinstance(child, NonBottleneck):
                _fold_nonbottleneck(child)
            elif isinstance(child, Upsample):
                _fold_upsample(child)
    left = [n for n, m in net.named_modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    if left:
        raise ValueError(f"cannot fold BatchNorm layers {left[:3]} of {type(net).__name__}: unknown block")
    return net.eval()
