"""Depth evaluation metrics (abs_rel, sq_rel, rmse, rmse_log, log10, delta1..3).

One implementation serves both the one-shot function :func:`compute_depth_metrics` and the streaming
:class:`DepthMetrics` (torchmetrics): :func:`_batch_term_sums` turns a batch into per-image sums of the
per-pixel terms, :func:`_accumulate` folds those into sum-only accumulators, :func:`_finalize` turns the
accumulators into the 8 metrics. Sums reduce exactly across ranks, so DDP results equal one-process ones.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torchmetrics import Metric

from cream.protocol import crop_mask, scored_mask

__all__ = ["METRIC_KEYS", "DepthMetrics", "compute_depth_metrics", "crop_mask", "format_metrics"]

METRIC_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "delta1", "delta2", "delta3")
AVERAGING = ("image", "pixel")

# Indices of the per-pixel terms whose mean is square-rooted (rmse, rmse_log).
_SQRT_IDX = (2, 3)

ArrayLike = np.ndarray | torch.Tensor


def _to_bhw(x: ArrayLike, name: str) -> torch.Tensor:
    """Bring (H,W), (B,H,W) or (B,1,H,W) input to a (B,H,W) tensor (dtype unchanged)."""
    t = torch.as_tensor(np.asarray(x)) if isinstance(x, np.ndarray) else x
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"{name} must be a numpy array or torch tensor, got {type(x).__name__}")
    t = t.detach()
    if t.ndim == 2:
        t = t.unsqueeze(0)
    elif t.ndim == 4:
        if t.shape[1] != 1:
            raise ValueError(f"{name} must have one channel, got shape {tuple(t.shape)}")
        t = t[:, 0]
    elif t.ndim != 3:
        raise ValueError(f"{name} must be (H,W), (B,H,W) or (B,1,H,W), got shape {tuple(t.shape)}")
    return t


def _batch_term_sums(
    pred: ArrayLike,
    gt: ArrayLike,
    valid: ArrayLike | None,
    *,
    min_depth: float,
    max_depth: float,
    crop: Sequence[float] | None,
    crop_fractional: bool,
    median_scaling: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-image sums of the 8 per-pixel terms and valid-pixel counts, in float64.

    Returns:
        ``(sums, counts)`` of shapes (B, 8) and (B,). The terms are |d-d*|/d*, (d-d*)^2/d*, (d-d*)^2,
        (ln d - ln d*)^2, |log10 d - log10 d*| and the three delta indicators.
    """
    gt_t = _to_bhw(gt, "gt").to(torch.float64)
    pred_t = _to_bhw(pred, "pred").to(device=gt_t.device, dtype=torch.float64)
    if pred_t.shape[0] != gt_t.shape[0]:
        raise ValueError(f"batch sizes differ: pred {pred_t.shape[0]} vs gt {gt_t.shape[0]}")
    height, width = gt_t.shape[-2:]
    if pred_t.shape[-2:] != gt_t.shape[-2:]:
        # The GT is never resized: resampling sparse LiDAR or holes would invent depths.
        pred_t = F.interpolate(pred_t[:, None], size=(height, width), mode="bilinear", align_corners=False)
        pred_t = pred_t[:, 0]

    valid_t = None
    if valid is not None:
        valid_t = _to_bhw(valid, "valid").to(device=gt_t.device, dtype=torch.bool)
        if valid_t.shape != gt_t.shape:
            raise ValueError(f"valid shape {tuple(valid_t.shape)} does not match gt {tuple(gt_t.shape)}")
    mask = scored_mask(gt_t, valid_t, min_depth, max_depth, crop, crop_fractional)

    if median_scaling:
        ratios = torch.ones(gt_t.shape[0], dtype=torch.float64, device=gt_t.device)
        for i in range(gt_t.shape[0]):
            if mask[i].any():
                # Clamp before the median so a non-positive prediction cannot give an infinite ratio.
                pred_med = pred_t[i][mask[i]].clamp_min(min_depth).quantile(0.5)
                ratios[i] = gt_t[i][mask[i]].quantile(0.5) / pred_med
        pred_t = pred_t * ratios[:, None, None]
    pred_t = pred_t.clamp(min_depth, max_depth)

    # Invalid GT (0, NaN, inf) gives NaN/inf terms; substitute 1 so sums stay finite, then mask them out.
    gt_s = torch.where(mask, gt_t, torch.ones_like(gt_t))
    diff = pred_t - gt_s
    ratio = torch.maximum(pred_t / gt_s, gt_s / pred_t)
    terms = torch.stack(
        [
            diff.abs() / gt_s,
            diff.square() / gt_s,
            diff.square(),
            (pred_t.log() - gt_s.log()).square(),
            (pred_t.log10() - gt_s.log10()).abs(),
            (ratio < 1.25).double(),
            (ratio < 1.25**2).double(),
            (ratio < 1.25**3).double(),
        ],
        dim=1,
    )  # (B, 8, H, W)
    sums = torch.where(mask[:, None], terms, torch.zeros_like(terms)).sum(dim=(-2, -1))
    counts = mask.sum(dim=(-2, -1)).to(torch.float64)
    return sums, counts


def _terms_to_metrics(term_sums: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """Means of the per-pixel terms, with sqrt for rmse and rmse_log. Works on (..., 8) and (...)."""
    metrics = term_sums / counts[..., None]
    for idx in _SQRT_IDX:
        metrics[..., idx] = metrics[..., idx].sqrt()
    return metrics


def _accumulate(
    term_sums: torch.Tensor, counts: torch.Tensor, averaging: str
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Fold per-image sums into sum-only accumulators ``(acc (8,), n, skipped)``.

    For "image" ``acc`` is the sum of per-image metrics and ``n`` the image count; for "pixel" ``acc`` is
    the sum of per-pixel terms and ``n`` the pixel count. ``skipped`` counts images with no valid pixel.
    """
    ok = counts > 0
    skipped = (~ok).sum().to(torch.float64)
    if averaging == "image":
        return _terms_to_metrics(term_sums[ok], counts[ok]).sum(dim=0), ok.sum().to(torch.float64), skipped
    return term_sums.sum(dim=0), counts.sum(), skipped


def _finalize(acc: torch.Tensor, n: torch.Tensor, averaging: str) -> torch.Tensor:
    """Turn accumulators into the 8 metrics (NaN when ``n`` is zero)."""
    if float(n) == 0:
        return torch.full((len(METRIC_KEYS),), math.nan, dtype=torch.float64, device=acc.device)
    return acc / n if averaging == "image" else _terms_to_metrics(acc, n)


def _check_averaging(averaging: str) -> None:
    if averaging not in AVERAGING:
        raise ValueError(f"unknown averaging '{averaging}' (valid: {', '.join(AVERAGING)})")


def _warn_invalid(skipped: float, n: float, where: str) -> None:
    """One warning: either some images were excluded, or nothing was valid and the metrics are NaN."""
    if n == 0:
        warnings.warn(
            f"{where}: no valid ground-truth pixel in any of the {int(skipped)} image(s); metrics are NaN",
            stacklevel=3,
        )
    elif skipped > 0:
        warnings.warn(
            f"{where}: {int(skipped)} image(s) had no valid ground-truth pixel and were excluded",
            stacklevel=3,
        )


def compute_depth_metrics(
    pred: ArrayLike,
    gt: ArrayLike,
    valid: ArrayLike | None = None,
    min_depth: float = 1e-3,
    max_depth: float = 10.0,
    crop: Sequence[float] | None = None,
    crop_fractional: bool = False,
    averaging: str = "image",
    median_scaling: bool = False,
) -> dict[str, float]:
    """Standard depth metrics for one image (H,W) or a batch (B,H,W) / (B,1,H,W).

    Valid pixels: finite GT with ``min_depth < gt < max_depth``, inside ``crop`` and ``valid``. ``pred`` is
    resized (bilinear) to the GT's resolution, optionally median-scaled per image, then clipped into
    [min_depth, max_depth]. ``averaging="image"`` averages per-image metrics (BTS/monodepth2);
    ``"pixel"`` pools all valid pixels (DenseDepth). Deltas are fractions in [0, 1].

    Returns:
        The 8 :data:`METRIC_KEYS` as python floats; all NaN (with a warning) if no pixel is valid.
    """
    _check_averaging(averaging)
    sums, counts = _batch_term_sums(
        pred,
        gt,
        valid,
        min_depth=min_depth,
        max_depth=max_depth,
        crop=crop,
        crop_fractional=crop_fractional,
        median_scaling=median_scaling,
    )
    acc, n, skipped = _accumulate(sums, counts, averaging)
    _warn_invalid(float(skipped), float(n), "compute_depth_metrics")
    values = _finalize(acc, n, averaging)
    return {key: float(v) for key, v in zip(METRIC_KEYS, values.tolist(), strict=True)}


def format_metrics(metrics: dict[str, float]) -> str:
    """One-line summary, e.g. ``abs_rel=0.1234 sq_rel=...``."""
    return " ".join(f"{k}={float(metrics[k]):.4f}" for k in METRIC_KEYS if k in metrics)


class DepthMetrics(Metric):
    """Streaming depth metrics with sum-only float64 states, exact under distributed reduction.

    Args: as :func:`compute_depth_metrics`. ``compute()`` returns a dict of the 8 :data:`METRIC_KEYS`.
    """

    is_differentiable = False
    higher_is_better = None  # mixed: errors lower, deltas higher
    full_state_update = False

    def __init__(
        self,
        *,
        min_depth: float = 1e-3,
        max_depth: float = 10.0,
        crop: Sequence[float] | None = None,
        crop_fractional: bool = False,
        averaging: str = "image",
        median_scaling: bool = False,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        _check_averaging(averaging)
        self.min_depth = min_depth
        self.max_depth = max_depth
        self.crop = tuple(crop) if crop is not None else None
        self.crop_fractional = crop_fractional
        self.averaging = averaging
        self.median_scaling = median_scaling
        zeros8 = torch.zeros(len(METRIC_KEYS), dtype=torch.float64)
        zero = torch.zeros((), dtype=torch.float64)
        if averaging == "image":
            self.add_state("metric_sum", default=zeros8, dist_reduce_fx="sum")
            self.add_state("num_images", default=zero.clone(), dist_reduce_fx="sum")
        else:
            self.add_state("term_sum", default=zeros8, dist_reduce_fx="sum")
            self.add_state("num_pixels", default=zero.clone(), dist_reduce_fx="sum")
        self.add_state("num_skipped", default=zero.clone(), dist_reduce_fx="sum")

    def _acc_names(self) -> tuple[str, str]:
        return ("metric_sum", "num_images") if self.averaging == "image" else ("term_sum", "num_pixels")

    def update(self, pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None) -> None:
        """Add a batch: (B,1,H,W) or (B,H,W) tensors; pred is resized to gt's resolution."""
        sums, counts = _batch_term_sums(
            pred,
            gt,
            valid,
            min_depth=self.min_depth,
            max_depth=self.max_depth,
            crop=self.crop,
            crop_fractional=self.crop_fractional,
            median_scaling=self.median_scaling,
        )
        acc, n, skipped = _accumulate(sums, counts, self.averaging)
        acc_name, n_name = self._acc_names()
        setattr(self, acc_name, getattr(self, acc_name) + acc.to(self.device))
        setattr(self, n_name, getattr(self, n_name) + n.to(self.device))
        self.num_skipped += skipped.to(self.device)

    def compute(self) -> dict[str, torch.Tensor]:
        """The 8 metrics as float64 scalar tensors (NaN, with a warning, if nothing valid was seen)."""
        acc_name, n_name = self._acc_names()
        acc, n = getattr(self, acc_name), getattr(self, n_name)
        _warn_invalid(float(self.num_skipped), float(n), "DepthMetrics")
        values = _finalize(acc, n, self.averaging)
        return {key: values[i] for i, key in enumerate(METRIC_KEYS)}
