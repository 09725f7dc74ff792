"""Fold every BatchNorm of a depth network into the conv or deconv before it, for deployment.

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


@torch.no_grad()
def fold_batchnorm(net: nn.Module) -> nn.Module:
    """A folded copy of `net` in eval mode (the original is untouched); raises if a BN is left over."""
    net = copy.deepcopy(net).eval()
    for parent in list(net.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, Downsample):
                setattr(parent, name, FoldedDownsample(child))
            elif isinstance(child, NonBottleneck):
                _fold_nonbottleneck(child)
            elif isinstance(child, Upsample):
                _fold_upsample(child)
    left = [n for n, m in net.named_modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    if left:
        raise ValueError(f"cannot fold BatchNorm layers {left[:3]} of {type(net).__name__}: unknown block")
    return net.eval()
