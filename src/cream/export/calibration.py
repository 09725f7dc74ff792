"""INT8 calibration data from the run's own training images, and TensorRT-style Q/DQ quantization."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from cream.data import build_datamodule
from cream.errors import CreamError
from cream.settings.nodes import frozen


def _images(dataset_cfg: Any, split: str, n: int) -> torch.Tensor:
    cfg = frozen(dataset_cfg)
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup()
    ds = dm.datasets[split]
    if len(ds) == 0:
        raise CreamError(f"dataset '{cfg.name}' has no {split} images to calibrate on")
    # evenly spaced frames: a spread of scenes, not the first trajectory only
    idx = np.linspace(0, len(ds) - 1, num=min(n, len(ds))).round().astype(int)
    return torch.stack([ds[int(i)]["image"] for i in idx]).float()


def calibration_batch(dataset_cfg: Any, n: int, height: int, width: int, split: str = "train") -> np.ndarray:
    """(N,3,H,W) float32 RGB in [0,1]: the network's own input format, resized to the export resolution."""
    images = _images(dataset_cfg, split, n)
    if images.shape[-2:] != (height, width):
        shrink = images.shape[-2] > height or images.shape[-1] > width
        images = F.interpolate(
            images, size=(height, width), mode="bilinear", align_corners=False, antialias=shrink
        )
    return images.clamp(0, 1).numpy().astype(np.float32)


def calibration_reader(calib: np.ndarray, input_name: str = "image"):
    """ONNX Runtime's calibration reader over `calib` (N,3,H,W), one image per batch."""
    from onnxruntime.quantization import CalibrationDataReader

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._it = iter(calib[i : i + 1] for i in range(len(calib)))

        def get_next(self) -> dict | None:
            batch = next(self._it, None)
            return None if batch is None else {input_name: batch}

    return Reader()


def quantize_qdq(onnx_path: str | Path, calib: np.ndarray, out_path: str | Path) -> Path:
    """Static int8 Q/DQ quantization as TensorRT reads it: symmetric int8, per-channel weights, entropy-free
    min/max calibration on `calib` (N,3,H,W)."""
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static

    quantize_static(
        str(onnx_path),
        str(out_path),
        calibration_reader(calib),
        quant_format=QuantFormat.QDQ,
        activation_type=QuantType.QInt8,
        weight_type=QuantType.QInt8,
        per_channel=True,
        extra_options={"ActivationSymmetric": True, "WeightSymmetric": True},
    )
    return Path(out_path)
