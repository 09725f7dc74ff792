"""Channel pruning of cream's students: remove channels of one entry of a network's `widths`.

The Table I student (Student.widths: the 9 non-bottleneck blocks' inner widths, then the decoder's two
trunks). A trunk (the channels one deconvolution writes, its block adds onto and the next deconvolution reads)
keeps the channels with the largest summed |gamma| of the two BatchNorms that write it. A block's inner width:

A non-bottleneck block's three inner tensors (after its k1x1 conv, after 1xk1 + BN, after k2x1) have the
block's `mid` width; its input, output and residual keep the block's channels, so the decoder's last tensor,
the solver's input, stays 64 channels and T and TR still apply to a pruned student. Each inner tensor keeps
its most important channels by its own measure (the L1 norm of the filters that produce it; for the BN'd
tensor the |gamma| of its BatchNorm, as network slimming does), and the kept channels' weights are copied, so
a pruned student starts from what the unpruned one learnt.

FastDepth (FastDepth.widths: its first convolution, the 13 MobileNet blocks' and the first decoder stage's
outputs): each entry is one tensor, made by a pointwise convolution + BN + ReLU (two, summed, where a skip
adds an encoder tensor to a decoder stage's) and read by the next depthwise-separable block(s). The tensor
keeps the channels with the largest summed |gamma| of the BatchNorms that make it (network slimming); its
producers lose those output channels, its readers' depthwise convolutions those channels and their pointwise
convolutions those inputs. The decoder's last tensor (the distillation point) keeps its 32 channels.

A NetAdapt-style search (cream.netadapt) builds on `prune_block`.
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn

from cream.models.blocks import NetworkError, NonBottleneck
from cream.models.fastdepth import FastDepth
from cream.models.student import Student

PRUNABLE = (Student, FastDepth)  # the networks prune_block prunes
Prunable = Student | FastDepth


def blocks(net: Student) -> list[NonBottleneck]:
    """The 9 non-bottleneck blocks in the order of `Student.widths`."""
    return [m for m in [*net.encoder, *net.decoder] if isinstance(m, NonBottleneck)]


def _keep(score: Tensor, n: int) -> Tensor:
    """Indices of the n highest scores, in their original order."""
    return torch.sort(torch.topk(score, n).indices).values


def _out(conv: nn.Conv2d, idx: Tensor) -> None:
    conv.weight = nn.Parameter(conv.weight.data[idx].clone())
    if conv.bias is not None:
        conv.bias = nn.Parameter(conv.bias.data[idx].clone())
    conv.out_channels = len(idx)


def _in(conv: nn.Conv2d, idx: Tensor) -> None:
    conv.weight = nn.Parameter(conv.weight.data[:, idx].clone())
    conv.in_channels = len(idx)


def _bn(bn: nn.BatchNorm2d, idx: Tensor) -> None:
    bn.weight = nn.Parameter(bn.weight.data[idx].clone())
    bn.bias = nn.Parameter(bn.bias.data[idx].clone())
    bn.running_mean = bn.running_mean[idx].clone()
    bn.running_var = bn.running_var[idx].clone()
    bn.num_features = len(idx)


@torch.no_grad()
def prune_block(net: Prunable, index: int, remove: int) -> tuple[Prunable, dict[str, list[int]]]:
    """A copy of `net` with `remove` channels less in `net.widths[index]`; returns it and the kept channels
    of each tensor it changed (Student: `a` after conv1_v, `b` after conv1_h + bn1, `c` after conv2_v;
    FastDepth: `out`)."""
    if not isinstance(net, PRUNABLE):
        raise NetworkError(f"{type(net).__name__} cannot be pruned (prunable: Student, FastDepth)")
    if not 0 <= index < len(net.widths):
        raise NetworkError(f"block index must be in [0, {len(net.widths) - 1}], got {index}")
    keep = net.widths[index] - int(remove)
    if remove < 1 or keep < 1:
        raise NetworkError(
            f"block {index} has {net.widths[index]} {'inner ' if isinstance(net, Student) else ''}channels: "
            f"cannot remove {remove} (at least 1 stays)"
        )
    out = copy.deepcopy(net)
    kept = _student(out, index, keep) if isinstance(out, Student) else _fastdepth(out, index, keep)
    out.widths = [*net.widths[:index], keep, *net.widths[index + 1 :]]
    return out, kept


def _student(out: Student, index: int, keep: int) -> dict[str, list[int]]:
    if index >= Student.INNER:
        return _trunk(out, index - Student.INNER, keep)
    block = blocks(out)[index]
    a = _keep(block.conv1_v.weight.abs().sum(dim=(1, 2, 3)), keep)
    _out(block.conv1_v, a)
    _in(block.conv1_h, a)
    b = _keep(block.bn1.weight.abs(), keep)
    _out(block.conv1_h, b)
    _bn(block.bn1, b)
    _in(block.conv2_v, b)
    c = _keep(block.conv2_v.weight.abs().sum(dim=(1, 2, 3)), keep)
    _out(block.conv2_v, c)
    _in(block.conv2_h, c)
    block.mid = keep
    return {"a": a.tolist(), "b": b.tolist(), "c": c.tolist()}


def _trunk(out: Student, trunk: int, keep: int) -> dict[str, list[int]]:
    up, block, reader = out.decoder[2 * trunk : 2 * trunk + 3]
    idx = _keep(up.bn.weight.abs() + block.bn2.weight.abs(), keep)
    up.deconv.weight = nn.Parameter(up.deconv.weight.data[:, idx].clone())  # ConvTranspose2d: (in, out, ...)
    up.deconv.out_channels = keep
    _bn(up.bn, idx)
    _in(block.conv1_v, idx)
    _out(block.conv2_h, idx)
    _bn(block.bn2, idx)
    reader.deconv.weight = nn.Parameter(reader.deconv.weight.data[idx].clone())
    reader.deconv.in_channels = keep
    return {"trunk": idx.tolist()}


def _fastdepth(out: FastDepth, index: int, keep: int) -> dict[str, list[int]]:
    producers, readers = out.width_groups()[index]
    idx = _keep(sum(p.bn.weight.abs() for p in producers), keep)
    for p in producers:
        _out(p.conv, idx)
        _bn(p.bn, idx)
    gone = torch.ones(out.widths[index], dtype=torch.bool)
    gone[idx] = False
    for depthwise, pointwise in readers:
        # a removed channel still gave the pointwise layer ReLU(BN(0)) where its input was 0: its BN absorbs
        # that constant, so channels that carried nothing leave the network exact
        bn = depthwise.bn
        floor = torch.relu(bn.bias - bn.weight * bn.running_mean / torch.sqrt(bn.running_var + bn.eps))
        pointwise.bn.running_mean -= pointwise.conv.weight[:, gone, 0, 0] @ floor[gone]
        _out(depthwise.conv, idx)
        depthwise.conv.in_channels = depthwise.conv.groups = keep
        _bn(depthwise.bn, idx)
        _in(pointwise.conv, idx)
    return {"out": idx.tolist()}
