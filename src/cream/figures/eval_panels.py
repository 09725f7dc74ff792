"""Figures of an evaluation: the qualitative panel (the paper's Figs. 7 and 8) and the tensor diagnostics
of Fig. 6 (per-pixel magnitude of each penultimate tensor, their cosine similarity, the depth error).

Every panel is drawn at the ground truth's native resolution (the prediction and the maps are resized to
it, bilinear, never the ground truth), with a caption band under it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from cream.colour import colorize, encode_png, image_to_uint8, to_numpy
from cream.data.datamodule import collate
from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json
from cream.metrics import compute_depth_metrics
from cream.protocol import scored_mask

Predict = Any  # a batch -> depth callable; the diagnostics: a DepthPredictor (backend=torch)


# ----- drawing -------------------------------------------------------------------------------------------
def _font_scale(width: int) -> float:
    return float(np.clip(width / 420, 0.3, 1.0))


def band_height(width: int) -> int:
    """Height in pixels of the caption band under a panel of this width."""
    return int(round(28 * _font_scale(width))) + 6


def captioned(panel: np.ndarray, text: str) -> np.ndarray:
    """The panel with a white band under it holding `text` (shrunk to fit the panel's width)."""
    h, w = panel.shape[:2]
    band = np.full((band_height(w), w, 3), 255, np.uint8)
    scale = _font_scale(w)
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    if tw > w - 4:
        scale *= 0.95 * (w - 4) / tw
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    org = (max((w - tw) // 2, 2), (band.shape[0] + th) // 2)
    cv2.putText(band, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([panel, band], 0)


def _fit(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize an (h,w,3) panel to (H,W) when it differs (rows of one figure share one panel size)."""
    if rgb.shape[:2] == size:
        return rgb
    return cv2.resize(rgb, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def _scaled(
    values: np.ndarray, mask: np.ndarray, lo: float | None = None, hi: float | None = None
) -> np.ndarray:
    """Jet image of a map on the 1st..99th percentile of its valid pixels (or on [lo, hi])."""
    vals = values[mask] if mask.any() else values.ravel()
    lo = float(np.percentile(vals, 1)) if lo is None else lo
    hi = float(np.percentile(vals, 99)) if hi is None else hi
    return colorize(values, lo, hi, ~mask)


# ----- data access ---------------------------------------------------------------------------------------
def batches(dataset: Dataset, indices: Sequence[int], size: int = 8) -> Iterator[dict]:
    """Collated batches of the chosen samples of a split."""
    for i in indices:
        if not 0 <= int(i) < len(dataset):
            raise CreamError(f"figure image index {i} is outside the split's {len(dataset)} images (0..)")
    for start in range(0, len(indices), size):
        yield collate([dataset[int(i)] for i in indices[start : start + size]])


def _per_image(batch: dict) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """(image (3,h,w), gt (h,w), valid (h,w)) per sample; the ground truth may be a list."""
    for i in range(len(batch["image"])):
        yield batch["image"][i], batch["depth"][i][0], batch["valid"][i][0].bool()


def metric_mask(gt: torch.Tensor, valid: torch.Tensor, metric_kwargs: dict[str, Any]) -> torch.Tensor:
    """The pixels the metrics score: valid, inside the caps and the evaluation crop (H,W) bool."""
    return scored_mask(gt, valid, **metric_kwargs)


def _to(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(h,w) map -> (H,W), bilinear (maps and predictions follow the ground truth, never the reverse)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x.float()
    return F.interpolate(x[None, None].float(), size=size, mode="bilinear", align_corners=False)[0, 0]


def _rmse(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor, metric_kwargs: dict) -> float:
    return compute_depth_metrics(pred, gt, valid, **metric_kwargs)["rmse"]


# ----- Figs. 7 / 8 ---------------------------------------------------------------------------------------
def qualitative_figure(rows: list[dict[str, Any]]) -> np.ndarray:
    """RGB | ground truth | prediction (one jet scale per row) | |error| (one scale for the whole figure).

    Each row: image (3,h,w), gt (H,W), valid (H,W) scored pixels, pred (H,W) at GT size, rmse.
    """
    errs = [np.abs(r["pred"] - r["gt"])[r["valid"]] for r in rows]
    emax = max((float(np.percentile(e, 99)) for e in errs if e.size), default=1.0) or 1.0
    size = rows[0]["gt"].shape
    out = []
    for r in rows:
        gt, pred, valid = r["gt"], r["pred"], r["valid"]
        vals = gt[valid] if valid.any() else pred.ravel()
        lo, hi = float(np.percentile(vals, 1)), float(np.percentile(vals, 99))
        panels = [
            captioned(_fit(_fit(image_to_uint8(r["image"]), gt.shape), size), "RGB"),
            captioned(_fit(colorize(gt, lo, hi, ~valid), size), f"GT {lo:.2f}-{hi:.2f} m"),
            captioned(_fit(colorize(pred, lo, hi), size), f"RMSE {r['rmse']:.3f} m"),
            captioned(_fit(colorize(np.abs(pred - gt), 0.0, emax, ~valid), size), f"|error| 0-{emax:.2f} m"),
        ]
        out.append(np.concatenate(panels, 1))
    return np.concatenate(out, 0)


def qualitative(
    predict: Predict, dataset: Dataset, indices: list[int], metric_kwargs: dict, out: Path
) -> Path:
    """Predict the chosen images and write qualitative.png."""
    rows = []
    with torch.inference_mode():
        for batch in batches(dataset, indices):
            preds = predict(batch["image"]).cpu()
            for (image, gt, valid), pred in zip(_per_image(batch), preds, strict=True):
                mask = metric_mask(gt, valid, metric_kwargs)
                # clipped into the caps, as the metrics score it
                pred_gt = _to(pred[0], tuple(gt.shape)).clamp(
                    metric_kwargs["min_depth"], metric_kwargs["max_depth"]
                )
                rmse = _rmse(pred_gt, gt, valid, metric_kwargs)
                row = {"image": image, "gt": to_numpy(gt), "valid": mask.numpy(), "pred": to_numpy(pred_gt)}
                rows.append({**row, "rmse": rmse})
    return atomic_write_bytes(out / "qualitative.png", encode_png(qualitative_figure(rows)))


# ----- Fig. 6 --------------------------------------------------------------------------------------------
def tensor_maps(student: torch.Tensor, teacher: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-pixel magnitude (L2 norm over channels) of each (B,C,H,W) tensor and their cosine similarity."""
    if student.shape != teacher.shape:
        raise CreamError(
            f"student penultimate tensor {tuple(student.shape)} and teacher's {tuple(teacher.shape)} differ: "
            "the diagnostics compare tensors of the same channels and resolution"
        )
    return {
        "mag_s": student.norm(dim=1),
        "mag_t": teacher.norm(dim=1),
        "cos": F.cosine_similarity(student, teacher, dim=1, eps=1e-8),
    }


class Pearson:
    """Streaming Pearson correlation from float64 sums (exact pooling over any number of pixels)."""

    def __init__(self) -> None:
        self.s = np.zeros(6)  # n, sx, sy, sxx, syy, sxy

    def add(self, x: torch.Tensor, y: torch.Tensor) -> None:
        x, y = x.double().ravel(), y.double().ravel()
        self.s += [x.numel(), x.sum(), y.sum(), (x * x).sum(), (y * y).sum(), (x * y).sum()]

    def value(self) -> float | None:
        n, sx, sy, sxx, syy, sxy = self.s
        den = math.sqrt(max(n * sxx - sx * sx, 0.0) * max(n * syy - sy * sy, 0.0))
        return float((n * sxy - sx * sy) / den) if den > 0 else None


def _diag_row(image, gt, valid, m: dict[str, np.ndarray], rmse_s: float, rmse_t: float) -> np.ndarray:
    """RGB | GT | |T| | |S| | cosine | |error S| | |error T| for one image."""
    vals = gt[valid] if valid.any() else m["pred_s"].ravel()
    lo, hi = float(np.percentile(vals, 1)), float(np.percentile(vals, 99))
    err_s, err_t = np.abs(m["pred_s"] - gt), np.abs(m["pred_t"] - gt)
    emax = float(np.percentile(np.concatenate([err_s[valid], err_t[valid]]), 99)) if valid.any() else 1.0
    everywhere = np.ones_like(valid)
    panels = [
        captioned(_fit(image_to_uint8(image), gt.shape), "RGB"),
        captioned(colorize(gt, lo, hi, ~valid), f"GT {lo:.2f}-{hi:.2f} m"),
        captioned(_scaled(m["mag_t"], everywhere), f"|T| mean {m['mag_t'].mean():.2f}"),
        captioned(_scaled(m["mag_s"], everywhere), f"|S| mean {m['mag_s'].mean():.2f}"),
        captioned(_scaled(m["cos"], everywhere, -1.0, 1.0), f"cos mean {m['cos'].mean():.2f}"),
        captioned(colorize(err_s, 0.0, emax or 1.0, ~valid), f"S RMSE {rmse_s:.3f} m"),
        captioned(colorize(err_t, 0.0, emax or 1.0, ~valid), f"T RMSE {rmse_t:.3f} m"),
    ]
    return np.concatenate(panels, 1)


def _image_stats(m: dict[str, torch.Tensor], gt: torch.Tensor, mask: torch.Tensor, caps: tuple) -> dict:
    """Sums over one image's scored pixels, and its own cosine-vs-error correlation."""
    err = (m["pred_s"].clamp(*caps) - gt).abs()  # the error the metrics see (clipped prediction)
    cos, mag_s, mag_t = m["cos"][mask], m["mag_s"][mask], m["mag_t"][mask]
    corr = Pearson()
    corr.add(cos, err[mask])
    return {"cos": cos, "err": err[mask], "mag_s": mag_s, "mag_t": mag_t, "corr": corr.value()}


def diagnose(
    student: Predict, teacher: Predict, dataset: Dataset, cfg: Any, metric_kwargs: dict, out: Path
) -> dict[str, Any]:
    """Tensor diagnostics over the first `cfg.images` images (null: all); figure rows for `cfg.indices`.

    Writes diagnostics.json (summary and per image) and diagnostics.png; returns {"summary", "figures"}.
    Statistics pool the scored pixels (valid, capped, cropped) at ground-truth resolution.
    """
    count = len(dataset) if cfg.images is None else min(int(cfg.images), len(dataset))
    chosen = [int(i) for i in cfg.indices]
    positions = sorted(set(range(count)) | set(chosen))
    caps = (metric_kwargs["min_depth"], metric_kwargs["max_depth"])
    corr_err, corr_mag, sums, per_image, rows = Pearson(), Pearson(), np.zeros(4), [], {}
    it = iter(positions)
    with torch.inference_mode():
        for batch in batches(dataset, positions):
            fs, ft = student.features(batch["image"]), teacher.features(batch["image"])
            maps = tensor_maps(fs, ft)
            pred_s, pred_t = student.net.solver(fs), teacher.net.solver(ft)
            for b, (image, gt, valid) in enumerate(_per_image(batch)):
                pos, size = next(it), tuple(gt.shape)
                m = {k: _to(v[b].cpu(), size) for k, v in maps.items()}
                m["pred_s"], m["pred_t"] = _to(pred_s[b, 0].cpu(), size), _to(pred_t[b, 0].cpu(), size)
                mask = metric_mask(gt, valid, metric_kwargs)
                rmse_s = _rmse(m["pred_s"], gt, valid, metric_kwargs)
                rmse_t = _rmse(m["pred_t"], gt, valid, metric_kwargs)
                if pos < count:
                    st = _image_stats(m, gt, mask, caps)
                    corr_err.add(st["cos"], st["err"])
                    corr_mag.add(st["mag_s"], st["mag_t"])
                    part = np.array(
                        [float(st[k].sum()) for k in ("cos", "mag_s", "mag_t")] + [st["cos"].numel()]
                    )
                    sums += part
                    per_image.append(
                        {
                            "position": pos,
                            "mean_cosine": part[0] / part[3] if part[3] else None,
                            "magnitude_ratio": part[1] / part[2] if part[2] else None,
                            "cosine_error_corr": st["corr"],
                            "rmse_student": rmse_s,
                            "rmse_teacher": rmse_t,
                        }
                    )
                if pos in chosen:
                    np_maps = {k: to_numpy(v) for k, v in m.items()}
                    rows[pos] = _diag_row(image, to_numpy(gt), mask.numpy(), np_maps, rmse_s, rmse_t)
    n = sums[3]
    summary = {
        "images": len(per_image),
        "pixels": int(n),
        "mean_cosine": float(sums[0] / n) if n else None,
        "magnitude_ratio": float(sums[1] / sums[2]) if sums[2] else None,
        "magnitude_corr": corr_mag.value(),
        "cosine_error_corr": corr_err.value(),
        "rmse_student": float(np.mean([p["rmse_student"] for p in per_image])) if per_image else None,
        "rmse_teacher": float(np.mean([p["rmse_teacher"] for p in per_image])) if per_image else None,
    }
    atomic_write_json(out / "diagnostics.json", {"summary": summary, "per_image": per_image})
    figures: dict[str, Path] = {}
    if rows:
        size = rows[chosen[0]].shape[:2]
        figure = np.concatenate([_fit(rows[i], size) for i in chosen], 0)
        figures["diagnostics"] = atomic_write_bytes(out / "diagnostics.png", encode_png(figure))
    return {"summary": summary, "figures": figures}
