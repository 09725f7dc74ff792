"""Exact rewrites of the folded student for CPU backends (OpenVINO): one function, in shapes CPUs run well.

Two layers of Table I cost far more on an AVX-512/AMX CPU than their arithmetic, because of their shapes:
- the first Downsample max-pools and convolves the 3-channel image at full resolution, where a vector
  register holds 16 or 64 channels and 3 are used; here it runs on the space-to-depth image (12 channels at
  half resolution): the stride-2 3x3 conv is a 2x2 conv there, the 2x2 max-pool a max over the 4 phases,
  and the pooled channels are added by a 1x1 conv into the conv's zero channels instead of concatenated;
- the solver (3x3, 64 -> 1) has one output channel, which AMX pads to 16; here one 6x6 stride-4 conv gives
  the 16 pixels of every 4x4 output block as 16 channels (each the same 3x3 weights at its offset), then
  pixel_shuffle puts them in place: the same multiply-adds, all 16 output lanes used.
Results match the folded network to float rounding (checked at export, 1e-4 m). TensorRT gets Table I as is.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cream.export.fold import FoldedDownsample
from cream.models.blocks import DepthNet, NetworkError, Normalize, check_input_size

PHASE = 4  # output block of the phase solver: 4x4 pixels -> 16 channels


class SpaceToDepthDownsample(nn.Module):
    """The first (folded) Downsample with the input normalisation, computed on pixel_unshuffle(image, 2)."""

    def __init__(self, block: FoldedDownsample, norm: Normalize) -> None:
        super().__init__()
        conv, cin = block.conv, block.conv.in_channels
        n, cout = conv.out_channels, conv.out_channels + cin
        # pixel_unshuffle channel c*4 + 2p + q holds image channel c at row phase p, column phase q. Image
        # row 2i+dy (dy = -1, 0, 1) is row i-1 phase 1, row i phase 0, row i phase 1 (same for columns).
        where = {-1: (0, 1), 0: (1, 0), 1: (1, 1)}  # dy -> (2x2 kernel row, phase)
        weight = torch.zeros(cout, 4 * cin, 2, 2)
        for ky in range(3):
            ry, p = where[ky - 1]
            for kx in range(3):
                rx, q = where[kx - 1]
                for c in range(cin):
                    weight[:n, 4 * c + 2 * p + q, ry, rx] = conv.weight[:, c, ky, kx]
        self.conv = nn.Conv2d(4 * cin, cout, 2, bias=True)
        self.conv.weight.data.copy_(weight)
        self.conv.bias.data.zero_()
        self.conv.bias.data[:n] = conv.bias.detach() if conv.bias is not None else 0.0
        mean, std = norm.mean.flatten(), norm.std.flatten()
        self.register_buffer("mean4", mean.repeat_interleave(4).view(1, -1, 1, 1).clone())
        self.register_buffer("std4", std.repeat_interleave(4).view(1, -1, 1, 1).clone())
        # max-pool commutes with the normalisation (std > 0): pool the raw image, then one affine per channel
        scale, shift = block.pool_scale.flatten(), block.pool_shift.flatten()
        self.place = nn.Conv2d(cin, cout, 1, bias=True)
        self.place.weight.data.zero_()
        self.place.bias.data.zero_()
        for c in range(cin):
            self.place.weight.data[n + c, c, 0, 0] = scale[c] / std[c]
        self.place.bias.data[n:] = shift - scale * mean / std
        self.cin = cin

    def forward(self, x: Tensor) -> Tensor:
        z = F.pixel_unshuffle(x, 2)
        b, _, h, w = z.shape
        pooled = z.view(b, self.cin, 4, h, w).amax(dim=2)
        normalised = F.pad((z - self.mean4) / self.std4, (1, 0, 1, 0))  # the 3x3 conv's top/left zero padding
        return F.relu(self.conv(normalised) + self.place(pooled))


class PhaseSolver(nn.Module):
    """A 3x3 stride-1 conv with one output channel as a 6x6 stride-4 conv to 16 phases + pixel_shuffle(4)."""

    def __init__(self, solver: nn.Conv2d) -> None:
        super().__init__()
        if solver.out_channels != 1 or solver.kernel_size != (3, 3) or solver.padding != (1, 1):
            raise NetworkError(f"the phase solver rewrites a 3x3, padding 1 conv to 1 channel, got {solver}")
        k = PHASE + 2
        weight = torch.zeros(PHASE * PHASE, solver.in_channels, k, k)
        for p in range(PHASE):
            for q in range(PHASE):
                weight[PHASE * p + q, :, p : p + 3, q : q + 3] = solver.weight[0]
        self.conv = nn.Conv2d(solver.in_channels, PHASE * PHASE, k, stride=PHASE, padding=1, bias=True)
        self.conv.weight.data.copy_(weight)
        self.conv.bias.data.fill_(float(solver.bias[0]) if solver.bias is not None else 0.0)

    def forward(self, x: Tensor) -> Tensor:
        return F.pixel_shuffle(self.conv(x), PHASE)


class CpuStudent(nn.Module):
    """The folded student, both rewrites: RGB in [0, 1] (B,3,H,W) -> metres (B,1,H,W); H, W multiples of 8."""

    def __init__(self, folded: DepthNet) -> None:
        super().__init__()
        encoder = list(folded.encoder)
        if not isinstance(encoder[0], FoldedDownsample):
            raise NetworkError(
                "the CPU graph needs a folded student (fold_batchnorm), its first layer a Downsample"
            )
        self.first = SpaceToDepthDownsample(encoder[0], folded.normalize)
        self.body = nn.Sequential(*encoder[1:], *folded.decoder)
        self.solver = PhaseSolver(folded.solver)

    def forward(self, x: Tensor) -> Tensor:
        check_input_size(x)
        return self.solver(self.body(self.first(x)))


@torch.no_grad()
def cpu_graph(folded: DepthNet) -> CpuStudent:
    """The CPU rewrite of a folded student (fold_batchnorm's output), in eval mode; `folded` is untouched."""
    return CpuStudent(copy.deepcopy(folded)).eval()
