"""FastDepth (Wofk et al., ICRA 2019), written from its paper: a peer of the Table I student.

A MobileNet (v1, width 1.0) encoder to 1/32 resolution and the NNConv5 decoder: five stages of a 5x5
depthwise and a pointwise convolution, each followed by 2x nearest-neighbour upsampling, with additive skips
from the encoder at 1/8, 1/4 and 1/2 resolution, then a pointwise convolution to depth. About 3.9 M
parameters and 0.74 GMACs at 224x224 (the paper's figures, before its NetAdapt pruning).

cream's interface on top (cream.models.blocks.DepthNet): the input is padded (edge-replicated) to a multiple
of 32 and the features cropped back, so any size runs; the solver is a linear 1x1 convolution (the paper's
last pointwise layer, without its BN and ReLU, so depth is in metres as for every cream network). The
distillation point is the decoder's last tensor (32 channels at full resolution); `adapter=True` adds
FitNets' learnt 1x1 regressor (32 -> 64 channels, no bias) and the teacher-shaped 3x3 solver after it, so the
tensor loss (T) and the transplanted solver (TR) see the teacher's 64 channels. The export folds the adapter
into the solver (one 3x3 convolution on 32 channels: exact, the adapter has no bias).

`widths` are the 15 channel counts prune.py may shrink (cream.models.pruning), in order: the first
convolution's output, the 13 MobileNet blocks' pointwise outputs, the first decoder stage's output. A skip
ties each of the encoder's 1/8, 1/4 and 1/2 outputs to the decoder stage it is added to, so those stages take
the encoder's width; the last decoder stage (the distillation point) keeps its 32 channels.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch.nn.functional as F
from torch import Tensor, nn

from cream.models.blocks import (
    FEATURE_CHANNELS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    DepthNet,
    NetworkError,
    Normalize,
    init_weights,
    make_solver,
)

STRIDE = 32  # five stride-2 stages
# MobileNet v1 after its first 3x3 stride-2 convolution (3 -> 32): (in, out, stride) of the 13
# depthwise-separable blocks
MOBILENET = [(32, 64, 1), (64, 128, 2), (128, 128, 1), (128, 256, 2), (256, 256, 1), (256, 512, 2)]
MOBILENET += [(512, 512, 1)] * 5 + [(512, 1024, 2), (1024, 1024, 1)]
SKIPS = {1: 4, 2: 2, 3: 0}  # decoder stage (after its upsample) <- MOBILENET block (256, 128, 64 channels)
DECODER = [1024, 512, 256, 128, 64, 32]  # NNConv5's widths, in to out
NATIVE_CHANNELS = DECODER[-1]
FULL_WIDTHS = (32, *(cout for _, cout, _ in MOBILENET), DECODER[1])  # what `widths` prunes
FIRST, DEC0 = 0, len(FULL_WIDTHS) - 1  # widths[FIRST]: the first convolution; widths[DEC0]: decoder stage 0


class ConvBNReLU(nn.Module):
    """A convolution without bias, BatchNorm and ReLU (every layer of MobileNet and NNConv5)."""

    def __init__(self, cin: int, cout: int, kernel: int, *, stride: int = 1, depthwise: bool = False) -> None:
        super().__init__()
        groups = cin if depthwise else 1
        self.conv = nn.Conv2d(cin, cout, kernel, stride, kernel // 2, groups=groups, bias=False)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.bn(self.conv(x)))


def separable(cin: int, cout: int, kernel: int, stride: int = 1) -> nn.Sequential:
    """A depthwise kernel x kernel convolution, then a pointwise one, each with BN and ReLU."""
    return nn.Sequential(
        ConvBNReLU(cin, cin, kernel, stride=stride, depthwise=True), ConvBNReLU(cin, cout, 1)
    )


class FastDepth(DepthNet):
    """FastDepth: MobileNet encoder, NNConv5 decoder, additive skips; RGB in [0, 1] -> metres.

    Args:
        mean, std: input normalisation inside the network, as for the Table I student.
        adapter: add the learnt 1x1 adapter to the teacher's 64 channels and a 3x3 solver after it (what T
            and TR need; train.py sets it from the regime when the model's `adapter` is auto).
        widths: the 15 prunable widths (see the module's docstring); None: the paper's.
    """

    input_multiple = 1  # padded to STRIDE inside
    FULL_WIDTHS = FULL_WIDTHS

    def __init__(
        self,
        *,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        adapter: bool = False,
        widths: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        full = list(FULL_WIDTHS)
        widths = full if widths is None else [int(w) for w in widths]
        if len(widths) != len(full) or not all(1 <= w <= f for w, f in zip(widths, full, strict=True)):
            raise NetworkError(
                f"FastDepth widths needs {len(full)} widths, each in [1, the paper's {full}], "
                f"got {list(widths)}"
            )
        self.widths = widths
        enc = widths[1:DEC0]
        self.normalize = Normalize(mean, std)
        ins = [widths[FIRST], *enc[:-1]]
        self.encoder = nn.Sequential(
            ConvBNReLU(3, widths[FIRST], 3, stride=2),
            *[separable(cin, cout, 3, s) for cin, cout, (_, _, s) in zip(ins, enc, MOBILENET, strict=True)],
        )
        # the decoder's chain: each stage a skip feeds ends at that encoder output's width
        chain = [enc[-1], widths[DEC0], *(enc[SKIPS[k]] for k in sorted(SKIPS)), NATIVE_CHANNELS]
        self.decoder = nn.ModuleList(separable(a, b, 5) for a, b in zip(chain, chain[1:], strict=False))
        init_weights(self)
        if adapter:
            self.adapter = nn.Conv2d(NATIVE_CHANNELS, FEATURE_CHANNELS, 1, bias=False)
            nn.init.kaiming_normal_(self.adapter.weight, mode="fan_in", nonlinearity="linear")
            self.solver = make_solver()
        else:
            self.solver = nn.Conv2d(NATIVE_CHANNELS, 1, 1)
        self.feature_channels = FEATURE_CHANNELS if adapter else NATIVE_CHANNELS
        self.init_solver()

    def width_groups(self) -> list[tuple[list[ConvBNReLU], list[nn.Sequential]]]:
        """Per entry of `widths`: the layers that produce that tensor (a skip's tensor has two, summed) and
        the separable blocks that read it."""
        enc, dec = list(self.encoder), list(self.decoder)
        producers = [[enc[0]], *([b[1]] for b in enc[1:]), [dec[0][1]]]
        for stage, block in SKIPS.items():
            producers[block + 1].append(dec[stage][1])
        readers = [[b] for b in enc[1:]] + [[dec[0]], [dec[1]]]
        for stage, block in SKIPS.items():
            readers[block + 1].append(dec[stage + 1])
        return list(zip(producers, readers, strict=True))

    def _features(self, x: Tensor) -> Tensor:
        h, w = (int(v) for v in x.shape[-2:])  # constants in an exported (static-shape) graph
        pad_h, pad_w = -h % STRIDE, -w % STRIDE
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
        skips = {}
        for i, block in enumerate(self.encoder):
            x = block(x)
            if i - 1 in SKIPS.values():  # i - 1: the index in MOBILENET (-1: the first convolution)
                skips[i - 1] = x
        for stage, block in enumerate(self.decoder):
            x = F.interpolate(block(x), scale_factor=2, mode="nearest")
            if stage in SKIPS:
                x = x + skips[SKIPS[stage]]
        return x[..., :h, :w]
