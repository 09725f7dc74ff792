"""The export task: `python export.py ckpt=PATH|latest|null hardware=tx2` -> ONNX files + timing bundle."""

from __future__ import annotations

import logging
from typing import Any

from omegaconf import DictConfig

from cream.export.pipeline import export_all
from cream.export.profiles import load_profile
from cream.netadapt.block_timing import add_block_bundle, check_block_files
from cream.runtime.checkpoint import resolve_student
from cream.settings.checks import check_values, check_writable
from cream.settings.nodes import to_dict

log = logging.getLogger(__name__)


def export(cfg: DictConfig) -> dict[str, Any]:
    check_values(cfg)  # the dataset.* keys calibrate an untrained student (ckpt=null)
    out = check_writable(cfg.out_dir or cfg.paths.output_dir, "out_dir" if cfg.out_dir else "paths.log_dir")
    profile = load_profile(cfg.hardware)
    net, info, run_dataset = resolve_student(cfg.ckpt, cfg.paths.log_dir)
    dataset = run_dataset or to_dict(cfg.dataset)  # calibrate on the data the student was trained on
    if info.min_depth is None:
        info.min_depth, info.max_depth = dataset.get("min_depth"), dataset.get("max_depth")
    blocks = bool(cfg.latency_table and cfg.bundle) and profile.kind in ("jetson", "gpu")
    if blocks:
        check_block_files(net)  # before anything is written
    summary = export_all(
        net,
        profile,
        out,
        info,
        resolutions=to_dict(cfg.resolutions),
        opset=cfg.opset,
        dynamo=bool(cfg.dynamo),
        parity_tol=cfg.parity_tol,
        dataset_cfg=dataset,
        calib_images=int(cfg.calib_images),
        bundle=bool(cfg.bundle),
    )
    if blocks:  # prune.py's block files and run_blocks.sh beside the bundle
        summary = add_block_bundle(net, profile, summary, int(cfg.latency_granularity))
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
