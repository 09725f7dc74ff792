"""Colour maps and depth panels (RGB | ground truth | prediction on one shared jet scale)."""

from __future__ import annotations

import cv2
import numpy as np
import torch


def to_numpy(x) -> np.ndarray:
    return x.detach().float().cpu().numpy() if torch.is_tensor(x) else np.asarray(x)


def colorize(depth: np.ndarray, vmin: float, vmax: float, invalid: np.ndarray | None = None) -> np.ndarray:
    """Depth (H,W) metres -> RGB uint8 (H,W,3) with OpenCV's jet map; invalid pixels black."""
    d = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=vmin, posinf=vmax, neginf=vmin)
    scaled = np.clip((d - vmin) / max(vmax - vmin, 1e-6), 0.0, 1.0)
    rgb = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1].copy()
    if invalid is not None:
        rgb[invalid] = 0
    return rgb


def image_to_uint8(image) -> np.ndarray:
    """(3,H,W) float in [0, 1] -> (H,W,3) uint8."""
    return (np.clip(to_numpy(image).transpose(1, 2, 0), 0, 1) * 255).round().astype(np.uint8)


def depth_panel(images, gts, preds, valids=None) -> np.ndarray:
    """One row per image: RGB | ground truth | prediction; the row's scale is its ground truth's range."""
    rows = []
    for i in range(len(images)):
        gt = to_numpy(gts[i]).squeeze()
        pred = to_numpy(preds[i]).squeeze()
        valid = to_numpy(valids[i]).squeeze().astype(bool) if valids is not None else gt > 0
        vals = gt[valid] if valid.any() else pred.ravel()
        vmin, vmax = float(np.percentile(vals, 1)), float(np.percentile(vals, 99))
        if pred.shape != gt.shape:
            pred = cv2.resize(pred, (gt.shape[1], gt.shape[0]), interpolation=cv2.INTER_LINEAR)
        rgb = image_to_uint8(images[i])
        if rgb.shape[:2] != gt.shape:
            rgb = cv2.resize(rgb, (gt.shape[1], gt.shape[0]), interpolation=cv2.INTER_AREA)
        rows.append(np.concatenate([rgb, colorize(gt, vmin, vmax, ~valid), colorize(pred, vmin, vmax)], 1))
    return np.concatenate(rows, 0)


def encode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
