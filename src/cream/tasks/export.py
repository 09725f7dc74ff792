"""The export task: `python export.py ckpt=PATH|latest|null hardware=tx2` -> ONNX files + timing bundle."""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

from omegaconf import DictConfig

from cream.export.pipeline import export_all
from cream.export.profiles import load_profile
from cream.netadapt.block_timing import add_block_bundle, check_block_files
from cream.runtime.checkpoint import resolve_student
from cream.settings.checks import check_values, check_writable
from cream.settings.deploy import export_settings

log = logging.getLogger(__name__)


def export(cfg: DictConfig) -> dict[str, Any]:
    s = export_settings(cfg)
    check_values(cfg)  # the dataset.* keys calibrate an untrained student (ckpt=null)
    out = check_writable(s.out, s.out_key)
    profile = load_profile(cfg.hardware)
    net, info, run_dataset = resolve_student(s.ckpt, s.log_dir)
    dataset = run_dataset or dict(s.dataset)  # calibrate on the data the student was trained on
    if info.min_depth is None:
        info = dataclasses.replace(
            info, min_depth=dataset.get("min_depth"), max_depth=dataset.get("max_depth")
        )
    blocks = s.latency_table and s.bundle and profile.kind in ("jetson", "gpu")
    if blocks:
        check_block_files(net)  # before anything is written
    summary = export_all(
        net,
        profile=profile,
        out_dir=out,
        info=info,
        resolutions=s.resolutions,
        opset=s.opset,
        dynamo=s.dynamo,
        parity_tol=s.parity_tol,
        dataset_cfg=dataset,
        calib_images=s.calib_images,
        bundle=s.bundle,
    )
    if blocks:  # prune.py's block files and run_blocks.sh beside the bundle
        summary = add_block_bundle(net, profile, summary, s.latency_granularity)
    lines = [f"exported {info.regime} student ({info.checkpoint or 'untrained'}) for {profile.name}:"]
    for m in summary["models"]:
        side = m["sidecar"]
        extra = f", int8 Q/DQ {m['qdq']}" if m.get("qdq") else ""
        lines.append(
            f"  {m['onnx']}: opset {side['opset']}, "
            f"ORT parity {side.get('ort_parity_max_abs_diff_m', 'skipped')} m{extra}"
        )
    if "bundle" in summary:
        lines.append(f"timing bundle: copy {summary['out_dir']} to the device and run: bash run.sh")
    if "block_bundle" in summary:
        lines.append("  then bash run_blocks.sh: latency_table_<W>x<H>.csv for prune.py latency_table=<file>")
    lines.append(f"folder: {summary['out_dir']} (export.json, *.json sidecars)")
    print("\n".join(lines), flush=True)
    return summary
