"""Exact rewrites of the folded student for CPU backends (OpenVINO): one function, in shapes CPUs run well.

Two layers of Table I cost far more on an AVX-512/AMX CPU than their arithmetic, because of their shapes:
- the first Downsample max-pools and convolves the 3-channel image at full resolution, where a vector
  register holds 16 or 64 channels and 3 are used; here it runs on the space-to-depth image (12 channels at
  half resolution): the stride-2 3x3 conv is a 2x2 conv there, the 2x2 max-pool a max over the 4 phases,
  and the pooled channels are added by a 1x1 conv into the conv's zero channels instead of concatenated;
- the solver (3x3, 64 -> 1) has one output channel, which AMX pads to 16; here one 6x6 stride-4 conv gives
  the 16 pixels of every 4x4 output block as 16 channels (each the same 3x3 weights at its offset), then
  pixel_shuffle puts them in place: the same multiply-adds, all 16 output lanes used.
The avx2 graph also rewrites each Upsample's 4x4 stride-2 deconv as one 2x2 conv per output phase
(PhaseUpsample): on AVX2 OpenVINO runs deconvolutions in f32 (40% of an int8 frame there), convs in int8. The
solver then reads the last Upsample's phases (PhaseSpaceSolver), so the full-resolution 64-channel map, whose
depth-to-space and crop ran in f32 (15% of the frame), is never formed.
Results match the folded network to float rounding (checked at export, 1e-4 m). TensorRT gets Table I as is.
"""

from __future__ import annotations

import copy
import itertools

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
    """A folded Upsample (ConvTranspose2d 4x4, stride 2, padding 1; ReLU) as one 2x2 conv per output phase:
    pixel (2m+a, 2n+b) reads input rows m-1+a, m+a and columns n-1+b, n+b, so phase (a, b) is a conv of the
    input zero-padded by 1-a above, a below, 1-b left and b right. The deconv's multiply-adds, each phase
    aligned with the input grid: no crop, and interleaving the phases is a plain depth-to-space."""

    def __init__(self, block: Upsample) -> None:
        super().__init__()
        deconv = block.deconv
        if deconv.kernel_size != (4, 4) or deconv.stride != (2, 2) or deconv.padding != (1, 1):
            raise NetworkError(f"the phase upsample rewrites a 4x4, stride 2, padding 1 deconv, got {deconv}")
        wt = deconv.weight.detach()  # (Cin, Cout, 4, 4); row 2m+a takes tap 3-a-2t from input row m-1+a+t
        cin, cout = wt.shape[:2]
        bias = deconv.bias.detach() if deconv.bias is not None else torch.zeros(cout)
        self.convs = nn.ModuleList()
        for a in range(2):
            for b in range(2):
                conv = nn.Conv2d(cin, cout, 2, bias=True)
                for ty in range(2):
                    for tx in range(2):
                        conv.weight.data[:, :, ty, tx] = wt[:, :, 3 - a - 2 * ty, 3 - b - 2 * tx].T
                conv.bias.data.copy_(bias)
                self.convs.append(conv)
                # OpenVINO merges equal constants, and a bias shared by 4 convs is not fused into them (their
                # f32 outputs then cost 3-4% of an int8 frame): each phase's bias is a few ulps from the next
                bias = torch.nextafter(bias, torch.full_like(bias, float("inf")))

    def phases(self, x: Tensor) -> list[Tensor]:
        """The 4 output phases (B, Cout, H, W), phase (a, b) at index 2a+b."""
        return [
            F.relu(conv(F.pad(x, (1 - i % 2, i % 2, 1 - i // 2, i // 2))))
            for i, conv in enumerate(self.convs)
        ]

    def forward(self, x: Tensor) -> Tensor:
        q = torch.cat(self.phases(x), 1)
        b, c4, h, w = q.shape
        c = c4 // 4
        return q.view(b, 2, 2, c, h, w).permute(0, 3, 4, 1, 5, 2).reshape(b, c, 2 * h, 2 * w)


class PhaseSpaceSolver(nn.Module):
    """The solver (3x3, padding 1, one output channel) on the 4 phases of the last PhaseUpsample, so the
    full-resolution 64-channel map is never formed: from each phase one (2, 3) conv of stride (1, 2) gives
    the pixels of every 2x4 output block it touches as 8 channels (all 8 AVX2 lanes used); their sum,
    rearranged, is the depth map."""

    def __init__(self, solver: nn.Conv2d) -> None:
        super().__init__()
        if solver.out_channels != 1 or solver.kernel_size != (3, 3) or solver.padding != (1, 1):
            raise NetworkError(f"the phase solver rewrites a 3x3, padding 1 conv to 1 channel, got {solver}")
        w0 = solver.weight.detach()[0]  # (C, 3, 3)
        self.convs = nn.ModuleList()
        for ay in range(2):
            for ax in range(2):
                conv = nn.Conv2d(solver.in_channels, 8, (2, 3), stride=(1, 2), bias=ay == ax == 0)
                conv.weight.data.zero_()
                # output pixel (2m+a, 4N+b) reads full-resolution row 2m+a+dy = 2(m+ry)+ay: kernel row ry+ay
                for a, b, dy, dx in itertools.product(range(2), range(4), (-1, 0, 1), (-1, 0, 1)):
                    (ry, py), (rx, px) = divmod(a + dy, 2), divmod(b + dx, 2)
                    if (py, px) == (ay, ax):
                        conv.weight.data[4 * a + b, :, ry + ay, rx + ax] = w0[:, dy + 1, dx + 1]
                if conv.bias is not None:
                    conv.bias.data.fill_(float(solver.bias[0]) if solver.bias is not None else 0.0)
                self.convs.append(conv)

    def forward(self, phases: list[Tensor]) -> Tensor:
        pads = [(i % 2, 1 - i % 2, i // 2, 1 - i // 2) for i in range(4)]
        parts = [conv(F.pad(q, pad)) for conv, q, pad in zip(self.convs, phases, pads, strict=True)]
        out = parts[0] + parts[1] + parts[2] + parts[3]
        b, _, h, w = out.shape
        return out.view(b, 2, 4, h, w).permute(0, 3, 1, 4, 2).reshape(b, 1, 2 * h, 4 * w)


class CpuStudent(nn.Module):
    """The folded student, both rewrites: RGB in [0, 1] (B,3,H,W) -> metres (B,1,H,W); H, W multiples of 8.
    phase_upsample: the deconvs as phase convs, the solver reading the last one's phases (the avx2 graph)."""

    def __init__(self, folded: DepthNet, phase_upsample: bool = False) -> None:
        super().__init__()
        encoder = list(folded.encoder)
        if not isinstance(encoder[0], FoldedDownsample):
            raise NetworkError(
                "the CPU graph needs a folded student (fold_batchnorm), its first layer a Downsample"
            )
        self.first = SpaceToDepthDownsample(encoder[0], folded.normalize)
        decoder = [
            PhaseUpsample(b) if phase_upsample and isinstance(b, Upsample) else b for b in folded.decoder
        ]
        self.last = decoder.pop() if decoder and isinstance(decoder[-1], PhaseUpsample) else None
        self.body = nn.Sequential(*encoder[1:], *decoder)
        self.solver = PhaseSolver(folded.solver) if self.last is None else PhaseSpaceSolver(folded.solver)

    def forward(self, x: Tensor) -> Tensor:
        check_input_size(x)
        h = self.body(self.first(x))
        return self.solver(h) if self.last is None else self.solver(self.last.phases(h))


@torch.no_grad()
def cpu_graph(folded: DepthNet, phase_upsample: bool = False) -> nn.Module:
    """The CPU rewrite of a folded Table I student (fold_batchnorm's output), in eval mode; `folded` is
    untouched. phase_upsample: also the deconvs as phase convs (the avx2 graph). Another student (FastDepth:
    no 3-channel pooling, no deconv) is its folded graph as is."""
    if not isinstance(folded, Student):
        return folded
    return CpuStudent(copy.deepcopy(folded), phase_upsample).eval()
