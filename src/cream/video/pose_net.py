"""A small pose network for self-supervised training (monodepth2's pose branch, written from the paper and
made cheap for a CPU): five 3x3 stride-2 convolutions with ReLU on the stacked pair (16, 32, 64, 128, 128
channels; about 0.25 M parameters, instead of monodepth2's ResNet-18), a 1x1 convolution to 6 numbers per
location, the global average, scaled by 0.01 as monodepth2 does (small motions at the start).

Input: the target frame and one source frame, each (B, 3, H, W) in [0, 1], stacked target first (6 channels).
Output: `axis_angle` (B, 3) and `translation` (B, 3) of T_target_to_source, the 4x4 (B, 4, 4) that maps a
point in the target camera's frame into the source camera's frame, X_s = R(axis_angle) X_t + translation
(OpenCV axes; the convention of cream.video.geometry.warp). Its translation is in the units of the depth it
is trained with (up to scale without metric labels or poses).

Cost (benchmarks/bench_video_warp.py, the machine of the warp's figures in geometry.py, one thread): 8 pairs
at 320x240, forward 45 ms, forward + backward 150 ms; about 95 M multiply-adds a pair at that size.

It is its own nn.Module, held by the training regime beside the student and never part of a student's
checkpoint export: deploying a student needs no pose network.
"""

from __future__ import annotations

import torch
from torch import nn

from cream.video.geometry import pose_vec_to_matrix

POSE_SCALE = 0.01


class PoseNet(nn.Module):
    """Pair (target, source) -> T_target_to_source as axis-angle, translation and a 4x4."""

    def __init__(self, widths: tuple[int, ...] = (16, 32, 64, 128, 128)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = 6
        for width in widths:  # each halves the resolution
            layers += [nn.Conv2d(c, width, 3, stride=2, padding=1), nn.ReLU(inplace=True)]
            c = width
        self.encoder = nn.Sequential(*layers)
        self.head = nn.Conv2d(c, 6, 1)

    def forward(self, target: torch.Tensor, source: torch.Tensor) -> dict[str, torch.Tensor]:
        x = torch.cat([target, source], 1) - 0.45  # roughly centred inputs
        out = POSE_SCALE * self.head(self.encoder(x)).mean(dim=(2, 3))
        axis_angle, translation = out[:, :3], out[:, 3:]
        return {
            "axis_angle": axis_angle,
            "translation": translation,
            "T_target_to_source": pose_vec_to_matrix(axis_angle, translation),
        }
