"""Shared pieces of the depth networks: the DepthNet interface, input checks, init, the student's blocks."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cream.errors import CreamError

IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)
FEATURE_CHANNELS = 64  # width of the penultimate tensor, fixed so the solver can be transplanted


class NetworkError(CreamError, ValueError):
    """A bad network input or configuration; a ValueError for callers, a CreamError for the entry scripts."""


def check_input_size(x: Tensor, multiple: int = 8) -> None:
    """Reject inputs whose spatial size the three 2x downsamplings cannot halve exactly."""
    if x.ndim != 4 or x.shape[1] != 3:
        raise NetworkError(f"expected an RGB batch of shape (B,3,H,W), got {tuple(x.shape)}")
    h, w = x.shape[-2:]
    if h % multiple or w % multiple:
        raise NetworkError(f"input height and width must be divisible by {multiple}, got {h}x{w}")


class Normalize(nn.Module):
    """Per-channel (x - mean) / std, kept inside the network so deployment feeds plain RGB in [0, 1]."""

    def __init__(self, mean: Sequence[float] = IMAGENET_MEAN, std: Sequence[float] = IMAGENET_STD) -> None:
        super().__init__()
        if len(mean) != 3 or len(std) != 3:
            raise NetworkError(f"mean and std need 3 values each, got {list(mean)} and {list(std)}")
        if any(s <= 0 for s in std):
            raise NetworkError(f"std values must be positive, got {list(std)}")
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean.to(x.dtype)) / self.std.to(x.dtype)


def init_weights(module: nn.Module) -> None:
    """MSRA (Kaiming normal, ReLU gain) init for every conv and deconv; BN to identity; biases to zero.

    Hidden layers use fan_out, as torchvision's ResNet does. The solver is re-initialised with fan_in by
    DepthNet.init_solver: with one output channel fan_out is only 9, which would scale the initial depth
    by sqrt(576 / 9) = 8 relative to its input features.
    """
    for m in module.modules():
        if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
            # For a deconv PyTorch's fan_out is in_channels * k * k; BN follows every deconv, so its scale
            # only sets the starting point, not the trained function.
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Linear):
            nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)


def make_solver() -> nn.Conv2d:
    """The predictor layer shared by teacher and student, so it can be transplanted between them."""
    return nn.Conv2d(FEATURE_CHANNELS, 1, kernel_size=3, padding=1)


class DepthNet(nn.Module):
    """Interface of every depth network: features() -> (B,64,H,W), forward() = solver(features()).

    Subclasses set self.normalize and self.solver and implement _features on the normalised image; a
    student narrower than the teacher's 64 channels also sets self.adapter (a 1x1 conv, FitNets' regressor).
    """

    feature_channels: int = FEATURE_CHANNELS
    input_multiple: int = 8  # H and W must be multiples of this
    normalize: Normalize
    solver: nn.Conv2d

    def _features(self, x: Tensor) -> Tensor:
        raise NotImplementedError

    def features(self, x: Tensor) -> Tensor:
        """RGB in [0, 1] (B,3,H,W) -> penultimate activations (B,C,H,W) at full input resolution: what the
        tensor loss matches and the solver reads (C = feature_channels; through a student's adapter, if it
        has one, to the teacher's 64)."""
        check_input_size(x, self.input_multiple)
        y = self._features(self.normalize(x))
        adapter = getattr(self, "adapter", None)  # nn.Module's lookup: a registered child or None
        return y if adapter is None else adapter(y)

    def forward(self, x: Tensor) -> Tensor:
        """RGB in [0, 1] (B,3,H,W) -> depth in metres (B,1,H,W), linear output."""
        return self.solver(self.features(x))

    def init_solver(self) -> None:
        # fan_in keeps the linear output on the scale of its inputs (see init_weights).
        nn.init.kaiming_normal_(self.solver.weight, mode="fan_in", nonlinearity="relu")
        nn.init.zeros_(self.solver.bias)


class Downsample(nn.Module):
    """ENet-style 2x downsampling: a stride-2 3x3 conv with (cout - cin) filters beside a 2x2 max-pool.

    The pooled input supplies the remaining cin channels for free; BN and ReLU act on the concatenation.
    """

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        if cout <= cin:
            raise NetworkError(f"Downsample needs cout > cin, got {cin}->{cout}")
        self.conv = nn.Conv2d(cin, cout - cin, kernel_size=3, stride=2, padding=1, bias=False)
        self.pool = nn.MaxPool2d(kernel_size=2, stride=2)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.bn(torch.cat([self.conv(x), self.pool(x)], dim=1)))


def _asym_pair(cin: int, mid: int, cout: int, k: int, bias_second: bool) -> tuple[nn.Conv2d, nn.Conv2d]:
    """A kx1 (cin -> mid) then 1xk (mid -> cout) factorised conv; no bias on the second when BN follows."""
    if k % 2 == 0 or k < 1:
        raise NetworkError(f"non-bottleneck kernel sizes must be odd and positive, got {k}")
    vertical = nn.Conv2d(cin, mid, (k, 1), padding=(k // 2, 0), bias=True)
    horizontal = nn.Conv2d(mid, cout, (1, k), padding=(0, k // 2), bias=bias_second)
    return vertical, horizontal


class NonBottleneck(nn.Module):
    """Fig. 4 residual block: [k1x1, ReLU, 1xk1, BN, ReLU, k2x1, ReLU, 1xk2, BN] + x, ReLU.

    kernels=(3, 3) is the "Non-btl 1D (3x3)" block. Table I's "Non-btl ND (3xN)" is read as kernels=(3, N):
    the first pair stays 3x1/1x3 and the second pair grows to Nx1/1xN. This mirrors ERFNet, whose second
    pair is the one that is dilated; TensorRT lacked dilation, so a longer kernel widens the receptive field.
    `mid` is the width of its three inner tensors (None: `channels`, Table I); the residual keeps `channels`,
    so a pruned block (mid != channels) still adds onto its input.
    """

    def __init__(
        self,
        channels: int,
        *,
        kernels: tuple[int, int] = (3, 3),
        dropout: float = 0.0,
        mid: int | None = None,
    ) -> None:
        super().__init__()
        if not 0.0 <= dropout < 1.0:
            raise NetworkError(f"dropout must be in [0, 1), got {dropout}")
        mid = channels if mid is None else int(mid)
        if mid < 1:  # a pruned trunk may be narrower than its block's inside
            raise NetworkError(f"a non-bottleneck block's inner width must be at least 1, got {mid}")
        self.kernels, self.mid = tuple(kernels), mid
        self.conv1_v, self.conv1_h = _asym_pair(channels, mid, mid, kernels[0], bias_second=False)
        self.bn1 = nn.BatchNorm2d(mid)
        self.conv2_v, self.conv2_h = _asym_pair(mid, mid, channels, kernels[1], bias_second=False)
        self.bn2 = nn.BatchNorm2d(channels)
        self.dropout = nn.Dropout2d(dropout) if dropout > 0 else nn.Identity()

    def forward(self, x: Tensor) -> Tensor:
        y = F.relu(self.conv1_v(x))
        y = F.relu(self.bn1(self.conv1_h(y)))
        y = F.relu(self.conv2_v(y))
        y = self.dropout(self.bn2(self.conv2_h(y)))
        return F.relu(y + x)


class Upsample(nn.Module):
    """Exact 2x learned upsampling: ConvTranspose2d(4x4, stride 2, padding 1), then BN and ReLU."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.deconv = nn.ConvTranspose2d(cin, cout, kernel_size=4, stride=2, padding=1, bias=False)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.bn(self.deconv(x)))


def set_trainable(module: nn.Module, trainable: bool) -> None:
    for p in module.parameters():
        p.requires_grad_(trainable)
        if not trainable:
            p.grad = None  # a frozen layer must not be stepped with a stale gradient
