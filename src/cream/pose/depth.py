"""Predicted depth for whole frames: resize to the network's training resolution, predict, resize back."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch import nn

from cream.checkpoints import load_trained
from cream.models import Student

log = logging.getLogger(__name__)
UNTRAINED = "untrained Student (ckpt=null): smoke test only, the depth is meaningless"


@dataclass
class DepthPredictor:
    net: nn.Module
    height: int | None  # the network's input size; None: the frame's own, rounded down to multiples of 8
    width: int | None
    min_depth: float
    max_depth: float
    label: str  # the checkpoint path, or UNTRAINED

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """(H,W,3) uint8 RGB -> (H,W) float32 metres, clipped to the training dataset's caps."""
        h, w = rgb.shape[:2]
        size = (self.width or max(8, w // 8 * 8), self.height or max(8, h // 8 * 8))
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        x = torch.from_numpy(np.ascontiguousarray(small.transpose(2, 0, 1), np.float32) / 255.0)[None]
        pred = self.net(x)[0, 0].float().numpy()
        pred = cv2.resize(pred, (w, h), interpolation=cv2.INTER_LINEAR)
        return np.clip(pred, self.min_depth, self.max_depth).astype(np.float32)


def load_predictor(ckpt: str | None, max_depth: float = 10.0) -> DepthPredictor:
    """From a train.py checkpoint (its dataset's resolution and caps), or an untrained Student for smoke tests
    (run at the frame's own size, so tests on tiny frames stay fast)."""
    if ckpt is None:
        log.warning("using an %s", UNTRAINED)
        torch.manual_seed(0)
        return DepthPredictor(Student().eval(), None, None, 1e-3, max_depth, UNTRAINED)
    run = load_trained(ckpt)
    d = run.config["dataset"]
    return DepthPredictor(
        run.net,
        int(d["height"]),
        int(d["width"]),
        float(d["min_depth"]),
        float(d["max_depth"]),
        str(run.path),
    )
