"""Peers bench.py times beside a trained student (`models=[...]`), built from their published configurations.

A peer without trained weights here has random weights: its speed is its architecture's, its accuracy means
nothing (bench.md says so). `depth_anything_v2_small` is Depth Anything V2 Small's published configuration
(a DINOv2-S/14 backbone, 384 wide, 12 layers, 6 heads, features from layers 9-12; the DPT neck at 48, 96, 192
and 384 channels, 64-channel fusion; 24.8 M parameters) run whole, its own head included, as a user of the
pretrained network would.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch.nn.functional as F
from torch import Tensor, nn

from cream.models.blocks import IMAGENET_MEAN, IMAGENET_STD, NetworkError, Normalize
from cream.models.fastdepth import FastDepth
from cream.models.hf_sources import SourceShape
from cream.models.student import Student
from cream.registry import Registry

HF_EXTRA = "pip install -e '.[hf]' (transformers)"


class HFDepthPeer(nn.Module):
    """A transformers depth model as a deployable network: RGB in [0, 1] (B,3,H,W) -> its depth (B,1,H,W),
    the input resized to the nearest size the model takes and the output back to (H, W)."""

    input_multiple = 1

    def __init__(self, model: nn.Module, shape: SourceShape) -> None:
        super().__init__()
        self.model, self.shape = model.eval(), shape
        self.normalize = Normalize(IMAGENET_MEAN, IMAGENET_STD)

    def forward(self, x: Tensor) -> Tensor:
        h, w = (int(v) for v in x.shape[-2:])
        size = self.shape.size_for(h, w)
        y = self.normalize(x)
        if size != (h, w):
            y = F.interpolate(y, size=size, mode="bilinear", align_corners=False)
        depth = self.model(pixel_values=y).predicted_depth[:, None]
        return F.interpolate(depth, size=(h, w), mode="bilinear", align_corners=False)


def depth_anything_v2_small() -> HFDepthPeer:
    try:
        from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config
    except ImportError:
        raise NetworkError(f"peer depth_anything_v2_small needs transformers: {HF_EXTRA}") from None
    backbone = Dinov2Config(
        hidden_size=384,
        num_attention_heads=6,
        num_hidden_layers=12,
        patch_size=14,
        image_size=518,
        out_indices=[9, 10, 11, 12],
        reshape_hidden_states=False,
    )
    config = DepthAnythingConfig(
        backbone_config=backbone,
        reassemble_hidden_size=384,
        reassemble_factors=[4, 2, 1, 0.5],
        neck_hidden_sizes=[48, 96, 192, 384],
        fusion_hidden_size=64,
        head_hidden_size=32,
        depth_estimation_type="relative",
    )
    return HFDepthPeer(DepthAnythingForDepthEstimation(config), SourceShape(14))


@dataclass(frozen=True)
class Peer:
    build: Callable[[], nn.Module]
    what: str  # for bench.md


PEERS: Registry[Peer] = Registry(
    "peer",
    {
        "student": Peer(Student, "Table I student (cream.models.student)"),
        "fastdepth": Peer(FastDepth, "FastDepth, Wofk et al. 2019 (cream.models.fastdepth)"),
        "depth_anything_v2_small": Peer(
            depth_anything_v2_small, "Depth Anything V2 Small's published configuration (transformers)"
        ),
    },
    hint="or a train.py checkpoint path",
    error=NetworkError,
)


def build_peer(name: str) -> nn.Module:
    """A peer by name, in eval mode, with random weights; NetworkError naming the valid ones otherwise."""
    return PEERS.lookup(name, where="in models").build().eval()


def peer_name(net: nn.Module) -> str:
    """The PEERS name of a network's architecture (a trained student's; a pruned student is
    `student_pruned` or `fastdepth_pruned`), else its class name."""
    kind = type(net)
    name = next((n for n, p in PEERS.items() if p.build is kind), kind.__name__)
    if isinstance(net, (Student, FastDepth)) and tuple(net.widths) != kind.FULL_WIDTHS:
        return f"{name}_pruned"
    return name
