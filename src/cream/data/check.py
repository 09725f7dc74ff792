"""What `check_data.py` reports about a dataset: per split, what was found, what is missing, depth statistics,
the protocol in force, and a preview grid; all from the native frames, before any augmentation."""

from __future__ import annotations

import time
from typing import Any

import cv2
import numpy as np

from cream.colour import colorize
from cream.data.real import SHOW, Inventory, Source
from cream.data.transforms import Frame
from cream.errors import CreamError

PREVIEW_HEIGHT = 120  # rows of the preview grid, in pixels


def spread(n: int, k: int) -> list[int]:
    """k indices spread evenly over range(n) (all of them when k >= n)."""
    return sorted({int(i) for i in np.linspace(0, n - 1, min(k, n))}) if n else []


def depth_stats(depths: list[np.ndarray]) -> dict[str, float | None]:
    valid = [d[np.isfinite(d) & (d > 0)] for d in depths]
    pooled = np.concatenate(valid) if valid else np.zeros(0)
    total = sum(d.size for d in depths)
    if not pooled.size:
        return {"valid_fraction": 0.0, "min_m": None, "median_m": None, "max_m": None}
    return {
        "valid_fraction": round(float(pooled.size / total), 4),
        "min_m": round(float(pooled.min()), 4),
        "median_m": round(float(np.median(pooled)), 4),
        "max_m": round(float(pooled.max()), 4),
    }


def preview_row(frame: Frame, vmax: float) -> np.ndarray:
    """RGB | depth (jet, 0 .. vmax metres, invalid black), scaled to PREVIEW_HEIGHT rows."""
    h, w = frame.depth.shape
    width = max(1, round(w * PREVIEW_HEIGHT / h))
    rgb = cv2.resize(frame.rgb, (width, PREVIEW_HEIGHT), interpolation=cv2.INTER_AREA)
    depth = cv2.resize(frame.depth, (width, PREVIEW_HEIGHT), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([rgb, colorize(depth, 0.0, vmax, ~(depth > 0))], 1)


def grid(rows: list[np.ndarray]) -> np.ndarray:
    width = max(r.shape[1] for r in rows)
    return np.concatenate([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows], 0)


def split_report(
    source: Source, inv: Inventory, stats_frames: int, preview: int
) -> tuple[dict, list[np.ndarray]]:
    """The report of one split and its preview rows."""
    depths, corrupt, rows, sizes = [], [], [], set()
    chosen = set(spread(len(inv.records), preview))
    spent = 0.0  # seconds reading and decoding the frames read (source.load: files or bag messages)
    for i in spread(len(inv.records), max(stats_frames, preview)):
        tic = time.perf_counter()
        try:
            frame = source.load(inv.records[i])
        except CreamError as err:
            corrupt.append(str(err))
            continue
        spent += time.perf_counter() - tic
        depths.append(frame.depth)
        sizes.add(f"{frame.depth.shape[1]}x{frame.depth.shape[0]}")
        if i in chosen:
            rows.append(preview_row(frame, float(source.cfg["max_depth"])))
    report: dict[str, Any] = {
        "source": inv.source,
        "samples": len(inv.records),
        "missing": len(inv.missing),
        "missing_first": inv.missing[:SHOW],
        "unpaired": len(inv.unpaired),
        "unpaired_first": inv.unpaired[:SHOW],
        "without_gt": len(inv.no_gt),
        "without_gt_first": inv.no_gt[:SHOW],
        "checked_frames": len(depths) + len(corrupt),
        "corrupt": corrupt[:SHOW],
        "corrupt_count": len(corrupt),
        "native_sizes": sorted(sizes),
        "depth": depth_stats(depths),
        "decode_ms_per_frame": round(1000 * spent / len(depths), 3) if depths else None,
    }
    return report, rows


def problems(report: dict) -> list[str]:
    """The findings that make the check fail: an empty split, missing or corrupt files, no valid depth."""
    out = []
    for split, r in report["splits"].items():
        if r["samples"] == 0:
            out.append(f"{split} split is empty")
        if r["missing"]:
            out.append(f"{split}: {r['missing']} file(s) missing, first {r['missing_first'][0]}")
        if r["without_gt"]:
            out.append(
                f"{split}: {r['without_gt']} frame(s) without ground truth, first {r['without_gt_first'][0]}"
            )
        if r["corrupt_count"]:
            out.append(f"{split}: {r['corrupt_count']} corrupt sample(s): {r['corrupt'][0]}")
        read = r["checked_frames"] - r["corrupt_count"]
        if read and not r["depth"]["valid_fraction"]:  # every pixel invalid: nothing to train or score on
            out.append(
                f"{split}: no valid depth pixel in the {read} frame(s) read (check the depth files, "
                "dataset.depth_scale and dataset.invalid_value)"
            )
    return out


def markdown(report: dict) -> str:
    p = report["protocol"]
    crop = (
        f"{p['crop']} ({'fractions of H, W' if p['crop_fractional'] else 'pixels'})" if p["crop"] else "none"
    )
    lines = [
        f"# {report['dataset']} at {report['root']}",
        "",
        f"- ground truth: {p.get('gt', '-')}",
        f"- evaluation crop: {crop}; caps {p['min_depth']:g} .. {p['max_depth']:g} m",
        "",
        "| split | samples | missing | unpaired | no GT | corrupt | native size | valid | min m | median m "
        "| max m | decode ms/frame |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for split, r in report["splits"].items():
        d = r["depth"]
        cells = [d["valid_fraction"], d["min_m"], d["median_m"], d["max_m"]]
        lines.append(
            f"| {split} | {r['samples']} | {r['missing']} | {r['unpaired']} | {r['without_gt']} "
            f"| {r['corrupt_count']} "
            f"| {', '.join(r['native_sizes']) or '-'} | "
            + " | ".join("-" if c is None else f"{c:g}" for c in [*cells, r["decode_ms_per_frame"]])
            + " |"
        )
    for split, r in report["splits"].items():
        for what in ("missing", "unpaired", "without_gt"):
            if r[what]:
                lines.append(
                    f"\n{split} {what.replace('_', ' ')} ({r[what]}): " + ", ".join(r[f"{what}_first"])
                )
        if r["corrupt"]:
            lines.append(f"\n{split} corrupt ({r['corrupt_count']}): " + "; ".join(r["corrupt"]))
    return "\n".join(lines) + "\n"
