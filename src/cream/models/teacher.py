"""The large supervisor network: a ResNet bottleneck encoder and an up-projection decoder with skips.

The encoder's module names follow torchvision's ResNet exactly, so a local torchvision state_dict (.pth)
loads into `Teacher.encoder` key for key (fc.* is ignored). Nothing is ever downloaded.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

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

log = logging.getLogger(__name__)
EXPANSION = 4  # bottleneck output channels = 4 x its inner width, as in ResNet-50/101/152


class Bottleneck(nn.Module):
    """ResNet v1.5 bottleneck (stride on the 3x3 conv), named like torchvision's for weight loading."""

    def __init__(self, cin: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        cout = planes * EXPANSION
        self.conv1 = nn.Conv2d(cin, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, cout, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module | None = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.relu(self.bn2(self.conv2(y)))
        return self.relu(self.bn3(self.conv3(y)) + identity)


class ResNetEncoder(nn.Module):
    """Stem (7x7/2 conv, BN, ReLU, 3x3/2 max-pool) and four bottleneck stages with strides 1, 2, 2, 2."""

    def __init__(self, layers: Sequence[int] = (3, 4, 6, 3), width: int = 64) -> None:
        super().__init__()
        if len(layers) != 4 or any(int(n) < 1 for n in layers):
            raise NetworkError(f"layers needs 4 positive block counts, e.g. (3, 4, 6, 3), got {list(layers)}")
        if width < 1:
            raise NetworkError(f"width must be positive, got {width}")
        self.conv1 = nn.Conv2d(3, width, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        cin = width
        # Output channels of the stem and each stage, coarsest last; the decoder's skips use them.
        self.channels: list[int] = [width]
        for i, (n, stride) in enumerate(zip(layers, (1, 2, 2, 2), strict=True)):
            planes = width * 2**i
            blocks = [Bottleneck(cin, planes, stride)]
            cin = planes * EXPANSION
            blocks += [Bottleneck(cin, planes) for _ in range(int(n) - 1)]
            self.add_module(f"layer{i + 1}", nn.Sequential(*blocks))
            self.channels.append(cin)

    def forward(self, x: Tensor) -> list[Tensor]:
        """Returns [stem (1/2), layer1 (1/4), layer2 (1/8), layer3 (1/16), layer4 (1/32)]."""
        stem = self.relu(self.bn1(self.conv1(x)))
        feats = [stem]
        y = self.maxpool(stem)
        for name in ("layer1", "layer2", "layer3", "layer4"):
            y = getattr(self, name)(y)
            feats.append(y)
        return feats


class UpProjection(nn.Module):
    """Laina et al.-style up-projection: upsample, then (5x5 conv-BN-ReLU-3x3 conv-BN) + (5x5 conv-BN), ReLU.

    The upsampling goes to an explicit size (that of the next skip, or the input) so any H, W divisible
    by 8 works, e.g. 240 -> 8 at 1/32 and back to 15, 30, 60, 120, 240. A skip tensor, if given, is
    projected by a 1x1 conv and added before the two branches, so the block refines the fused signal.
    """

    def __init__(self, cin: int, cout: int, skip_channels: int | None = None) -> None:
        super().__init__()
        self.skip = nn.Conv2d(skip_channels, cin, 1) if skip_channels else None
        self.conv1 = nn.Conv2d(cin, cout, 5, padding=2, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.proj = nn.Conv2d(cin, cout, 5, padding=2, bias=False)
        self.bn_proj = nn.BatchNorm2d(cout)

    def forward(self, x: Tensor, size: tuple[int, int], skip: Tensor | None = None) -> Tensor:
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
        if self.skip is not None and skip is not None:
            x = x + self.skip(skip)
        main = self.bn2(self.conv2(F.relu(self.bn1(self.conv1(x)))))
        return F.relu(main + self.bn_proj(self.proj(x)))


@dataclass(kw_only=True)
class EncoderLoadReport:
    """What load_encoder_state_dict did: keys copied, model keys left at init, file keys not used."""

    loaded: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)  # the classifier (fc.*), never used for depth


class Teacher(DepthNet):
    """Large encoder-decoder supervisor; `Teacher()` is ResNet-50 + 5 up-projections (~60 GMACs at 320x240).

    Args:
        layers: bottleneck blocks per stage; (3, 4, 6, 3) is ResNet-50, (1, 1, 1, 1) a CPU-sized toy.
        width: stem / first-stage channels (64 in torchvision's ResNet).
        decoder_channels: 6 ints: the 1x1 reduction of layer4 at 1/32, then the outputs of the
            up-projections at 1/16, 1/8, 1/4, 1/2, 1/1; the last must be 64. Default (16w, 8w, 4w, 2w, w, 64).
        mean, std: input normalisation inside the network (input is RGB in [0, 1]).
        encoder_weights: optional path to a local torchvision ResNet state_dict to start the encoder from
            (recorded; cream.runtime.checkpoint.build_from_files reads it and passes `encoder_state`).
        encoder_state: that file's state_dict.
    """

    def __init__(
        self,
        *,
        layers: Sequence[int] = (3, 4, 6, 3),
        width: int = 64,
        decoder_channels: Sequence[int] | None = None,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        encoder_weights: str | os.PathLike | None = None,
        encoder_state: Mapping[str, Tensor] | None = None,
    ) -> None:
        super().__init__()
        w = int(width)
        dec = [int(c) for c in (decoder_channels or (16 * w, 8 * w, 4 * w, 2 * w, w, FEATURE_CHANNELS))]
        if len(dec) != 6 or dec[-1] != FEATURE_CHANNELS or min(dec) < 1:
            raise NetworkError(
                f"decoder_channels needs 6 positive ints ending in {FEATURE_CHANNELS} (the solver's input), "
                f"got {dec}"
            )
        self.normalize = Normalize(mean, std)
        self.encoder = ResNetEncoder(layers, w)
        enc = self.encoder.channels  # [stem, layer1, layer2, layer3, layer4]
        self.reduce = nn.Sequential(
            nn.Conv2d(enc[4], dec[0], 1, bias=False), nn.BatchNorm2d(dec[0]), nn.ReLU()
        )
        # Skips for the outputs at 1/16, 1/8, 1/4, 1/2 come from layer3, layer2, layer1, stem; none at 1/1.
        skips: list[int | None] = [enc[3], enc[2], enc[1], enc[0], None]
        self.decoder = nn.ModuleList(UpProjection(dec[i], dec[i + 1], skips[i]) for i in range(5))
        self.solver = make_solver()
        init_weights(self)
        self.init_solver()
        if encoder_weights is not None:
            if encoder_state is None:
                raise NetworkError(
                    f"encoder_weights {os.fspath(encoder_weights)}: cream.runtime reads weights files; build "
                    "with cream.runtime.checkpoint.build_from_files (or pass encoder_state, its state_dict)"
                )
            self.load_encoder_state_dict(encoder_state, where=f" in {os.fspath(encoder_weights)}")

    def _features(self, x: Tensor) -> Tensor:
        feats = self.encoder(x)
        y = self.reduce(feats[4])
        skips = [feats[3], feats[2], feats[1], feats[0], None]
        for block, skip in zip(self.decoder, skips, strict=True):
            size = tuple(skip.shape[-2:]) if skip is not None else tuple(x.shape[-2:])
            y = block(y, size, skip)
        return y

    def load_encoder_state_dict(self, state: Mapping[str, Tensor], where: str = "") -> EncoderLoadReport:
        """Copy a torchvision-format ResNet state_dict into the encoder (`where`: " in <its file>", for the
        messages; cream.runtime reads the file).

        Every shape is checked before anything is copied; fc.* is ignored; missing and unexpected keys
        are logged and returned (BN's num_batches_tracked is not required: old torchvision files lack it).
        """
        if not isinstance(state, Mapping):
            raise NetworkError(
                f"expected a state_dict (a mapping of names to tensors){where}, got {type(state)}"
            )
        own = self.encoder.state_dict()
        report = EncoderLoadReport()
        usable: dict[str, Tensor] = {}
        for key, value in state.items():
            if not isinstance(key, str):
                raise NetworkError(
                    f"encoder weights{where} have a {type(key).__name__} key {key!r}, expected names"
                )
            if key.startswith("fc."):
                report.ignored.append(key)
            elif key not in own:
                report.unexpected.append(key)
            elif not isinstance(value, Tensor) or value.shape != own[key].shape:
                got = tuple(value.shape) if isinstance(value, Tensor) else type(value).__name__
                raise NetworkError(
                    f"encoder weight {key!r}{where} has shape {got}, but the model expects "
                    f"{tuple(own[key].shape)} (layers/width do not match the file?)"
                )
            else:
                usable[key] = value
        if not usable:
            raise NetworkError(f"no encoder weights matched{where}: is this a torchvision ResNet state_dict?")
        report.loaded = list(usable)
        report.missing = [k for k in own if k not in usable and not k.endswith("num_batches_tracked")]
        self.encoder.load_state_dict(usable, strict=False)
        log.info(
            "encoder: loaded %d tensors%s, ignored %d fc.* keys", len(usable), where, len(report.ignored)
        )
        if report.missing:
            log.warning(
                "encoder: %d keys missing from the file, left at init: %s",
                len(report.missing),
                report.missing,
            )
        if report.unexpected:
            log.warning(
                "encoder: %d unexpected keys in the file, not used: %s",
                len(report.unexpected),
                report.unexpected,
            )
        return report
