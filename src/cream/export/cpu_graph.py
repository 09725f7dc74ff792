"""Exact rewrites of the folded student for CPU backends (OpenVINO): one function, in shapes CPUs run well.

Two layers of Table I cost far more on an AVX-512/AMX CPU than their arithmetic, because of their shapes:
- the first Downsample max-pools and convolves the 3-channel image at full resolution, where a vector
  register holds 16 or 64 channels and 3 are used; here it runs on the space-to-depth image (12 channels at
  half resolution): the stride-2 3x3 conv is a 2x2 conv there, the 2x2 max-pool a max over the 4 phases,
  and the pooled channels are added by a 1x1 conv into the conv's zero channels instead of concatenated;
- the solver (3x3, 64 -> 1) has one output channel, which AMX pads to 16; here one 6x6 stride-4 conv gives
  the 16 pixels of every 4x4 output block as 16 channels (each the same 3x3 weights at its offset), then
  pixel_shuffle puts them in place: the same multiply-adds, all 16 output lanes used.
The avx2 graph also rewrites each Upsample's 4x4 stride-2 deconv as a 2x2 conv to its 4 output phases
(PhaseUpsample): on AVX2 OpenVINO runs deconvolutions in f32 (40% of an int8 frame there), convs in int8.
Results match the folded network to float rounding (checked at export, 1e-4 m). TensorRT gets Table I as is.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cream.export.fold import FoldedDownsample
from cream.models.blocks import DepthNet, NetworkError, Normalize, Upsample, check_input_size
from cream.models.student import Student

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


class PhaseUpsample(nn.Module):
    """A folded Upsample (ConvTranspose2d 4x4, stride 2, padding 1; ReLU) as a 2x2 conv with padding 1 to
    4 x Cout phases, ReLU, pixel_shuffle(2) and a 1-pixel crop: the deconv's multiply-adds, in a Conv."""

    def __init__(self, block: Upsample) -> None:
        super().__init__()
        deconv = block.deconv
        if deconv.kernel_size != (4, 4) or deconv.stride != (2, 2) or deconv.padding != (1, 1):
            raise NetworkError(f"the phase upsample rewrites a 4x4, stride 2, padding 1 deconv, got {deconv}")
        wt = deconv.weight.detach()  # (Cin, Cout, 4, 4)
        cin, cout = wt.shape[:2]
        # Conv window j (padded) covers input rows j-1, j (tap t = 0, 1) and gives output rows 2j-1 (sub-row
        # s = 0) and 2j (s = 1); deconv tap k = o - 2i + 1 = 2 + s - 2t; pixel_shuffle channel 4co+2sy+sx.
        weight = torch.zeros(cout, 2, 2, cin, 2, 2)
        for sy in range(2):
            for sx in range(2):
                for ty in range(2):
                    for tx in range(2):
                        weight[:, sy, sx, :, ty, tx] = wt[:, :, 2 + sy - 2 * ty, 2 + sx - 2 * tx].T
        self.conv = nn.Conv2d(cin, 4 * cout, 2, padding=1, bias=True)
        self.conv.weight.data.copy_(weight.reshape(4 * cout, cin, 2, 2))
        bias = deconv.bias.detach() if deconv.bias is not None else torch.zeros(cout)
        self.conv.bias.data.copy_(bias.repeat_interleave(4))

    def forward(self, x: Tensor) -> Tensor:
        return F.pixel_shuffle(F.relu(self.conv(x)), 2)[..., 1:-1, 1:-1]


class CpuStudent(nn.Module):
    """The folded student, both rewrites: RGB in [0, 1] (B,3,H,W) -> metres (B,1,H,W); H, W multiples of 8."""

    def __init__(self, folded: DepthNet, phase_upsample: bool = False) -> None:
        super().__init__()
        encoder = list(folded.encoder)
        if not isinstance(encoder[0], FoldedDownsample):
            raise NetworkError(
                "the CPU graph needs a folded student (fold_batchnorm), its first layer a Downsample"
            )
        self.first = SpaceToDepthDownsample(encoder[0], folded.normalize)
        phase = phase_upsample
        decoder = [PhaseUpsample(b) if phase and isinstance(b, Upsample) else b for b in folded.decoder]
        self.body = nn.Sequential(*encoder[1:], *decoder)
        self.solver = PhaseSolver(folded.solver)

    def forward(self, x: Tensor) -> Tensor:
        check_input_size(x)
        return self.solver(self.body(self.first(x)))


@torch.no_grad()
def cpu_graph(folded: DepthNet, phase_upsample: bool = False) -> nn.Module:
    """The CPU rewrite of a folded Table I student (fold_batchnorm's output), in eval mode; `folded` is
    untouched. phase_upsample: also the deconvs as phase convs (the avx2 graph). Another student (FastDepth:
    no 3-channel pooling, no deconv) is its folded graph as is."""
    if not isinstance(folded, Student):
        return folded
    return CpuStudent(copy.deepcopy(folded), phase_upsample).eval()
