"""Predicted depth for whole frames: resize to the network's training resolution, predict, resize back."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from cream.checkpoints import load_trained
from cream.errors import CreamError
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
    backend: str = "torch_fp32"  # one of FRAME_BACKENDS: what runs the network
    work_dir: Path | None = None  # ONNX files of the ONNX-reading backends land in work_dir/onnx
    dataset: dict[str, Any] | None = None  # the checkpoint's dataset: int8 calibrates on its training images
    calib_images: int = 64
    _runners: dict = field(default_factory=dict, repr=False)  # (h, w) -> (1,3,h,w) array -> (1,1,h,w) metres

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """(H,W,3) uint8 RGB -> (H,W) float32 metres, clipped to the training dataset's caps."""
        h, w = rgb.shape[:2]
        size = (self.width or max(8, w // 8 * 8), self.height or max(8, h // 8 * 8))
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        x = np.ascontiguousarray(small.transpose(2, 0, 1), np.float32)[None] / np.float32(255.0)
        pred = self.runner(size[1], size[0])(x)[0, 0]
        pred = cv2.resize(np.asarray(pred, np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
        return np.clip(pred, self.min_depth, self.max_depth).astype(np.float32)

    def runner(self, h: int, w: int) -> Callable[[np.ndarray], np.ndarray]:
        """The backend for one input size, built on first use (static ONNX shapes: one per size)."""
        if (h, w) not in self._runners:
            self._runners[(h, w)] = self._build(h, w)
        return self._runners[(h, w)]

    def _build(self, h: int, w: int) -> Callable[[np.ndarray], np.ndarray]:
        if self.backend == "torch_fp32":  # the trained module itself, as evaluated
            return lambda x: self.net(torch.from_numpy(x)).float().numpy()
        from cream.export.backends import GRAPH, ONNX_BACKENDS, PRECISION, make_backend
        from cream.export.calibration import calibration_batch
        from cream.export.onnx_export import ExportInfo, export_student, resolution_label

        calib = None
        if PRECISION[self.backend] == "int8":
            if self.dataset is None:
                raise CreamError(
                    f"backend={self.backend} calibrates on the checkpoint's training images: give a train.py "
                    "checkpoint (ckpt=PATH), or use backend=openvino_bf16"
                )
            calib = calibration_batch(self.dataset, self.calib_images, h, w, split="train")
        graph = GRAPH[self.backend]
        onnx_path = Path(self.work_dir or ".") / "onnx" / f"student_{resolution_label(h, w)}_{graph}.onnx"
        if self.backend in ONNX_BACKENDS:  # the torch and CUDA backends run the module, not a file
            export_student(self.net, h, w, onnx_path, 17, ExportInfo(checkpoint=self.label), graph=graph)
        backend = make_backend(self.backend, self.net, onnx_path, calib=calib)
        if backend.run is None:
            raise CreamError(f"backend={self.backend}: {backend.note.removeprefix('skipped: ')}")
        log.info("depth by %s at %dx%d", self.backend, w, h)
        return backend.run


def load_predictor(
    ckpt: str | None, max_depth: float = 10.0, backend: str = "torch_fp32", work_dir: Path | None = None
) -> DepthPredictor:
    """From a train.py checkpoint (its dataset's resolution and caps), or an untrained Student for smoke tests
    (run at the frame's own size, so tests on tiny frames stay fast). backend: one of FRAME_BACKENDS."""
    from cream.export.backends import FRAME_BACKENDS

    if backend not in FRAME_BACKENDS:
        raise CreamError(f"unknown backend '{backend}' (valid: {', '.join(FRAME_BACKENDS)})")
    if ckpt is None:
        log.warning("using an %s", UNTRAINED)
        torch.manual_seed(0)
        net = Student().eval()
        return DepthPredictor(net, None, None, 1e-3, max_depth, UNTRAINED, backend, work_dir)
    run = load_trained(ckpt)
    d = run.config["dataset"]
    try:
        size = (int(d["height"]), int(d["width"]), float(d["min_depth"]), float(d["max_depth"]))
    except (KeyError, TypeError, ValueError) as err:
        raise CreamError(
            f"checkpoint {run.path}: config.dataset lacks a number for height, width, min_depth or max_depth "
            f"({type(err).__name__}: {err})"
        ) from None
    return DepthPredictor(run.net, *size, str(run.path), backend, work_dir, dict(d))
