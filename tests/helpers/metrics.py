"""An independent numpy reference for cream.metrics."""

from __future__ import annotations

import numpy as np


def reference_metrics(pred: np.ndarray, gt: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    """The 8 metrics of one image from their definitions (monodepth2 style; numpy), over already-valid 1D
    arrays: an independent reference for cream.metrics."""
    pred = np.clip(pred, min_depth, max_depth)
    thresh = np.maximum(gt / pred, pred / gt)
    return np.array(
        [
            np.mean(np.abs(gt - pred) / gt),
            np.mean((gt - pred) ** 2 / gt),
            np.sqrt(np.mean((gt - pred) ** 2)),
            np.sqrt(np.mean((np.log(gt) - np.log(pred)) ** 2)),
            np.mean(np.abs(np.log10(gt) - np.log10(pred))),
            np.mean(thresh < 1.25),
            np.mean(thresh < 1.25**2),
            np.mean(thresh < 1.25**3),
        ]
    )
