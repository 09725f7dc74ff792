"""One export of a student for one hardware profile: ONNX per resolution, int8 calibration, timing bundle."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from torch import nn

from cream.export.calibration import calibration_batch, quantize_qdq
from cream.export.jetson import write_bundle
from cream.export.onnx_checks import check_trt_ops, ort_parity
from cream.export.onnx_export import ExportInfo, export_student, onnx_file, resolution_label
from cream.export.profiles import HardwareConfig, check_profile, check_resolutions
from cream.io import atomic_write_bytes, atomic_write_json

log = logging.getLogger(__name__)
SIDECAR_KEYS = ("export_key", "onnx_sha256")  # what bundle.json repeats of each model's sidecar


def export_all(
    net: nn.Module,
    *,
    profile: HardwareConfig,
    out_dir: str | Path,
    info: ExportInfo,
    resolutions: list | None = None,
    opset: int | None = None,
    dynamo: bool = False,
    parity_tol: float | None = 1e-4,
    dataset_cfg: Any = None,
    calib_images: int = 0,
    bundle: bool = True,
) -> dict[str, Any]:
    """Export every resolution; with int8 in the profile and calib_images > 0 also a calibrated Q/DQ model
    (prune.py's block files for a Jetson table: cream.netadapt.block_timing.add_block_bundle)."""
    opset = check_profile(profile, opset)
    sizes = check_resolutions(resolutions if resolutions is not None else profile.resolutions)
    out = Path(out_dir)
    info = dataclasses.replace(info, hardware=profile.name, tensorrt=profile.tensorrt)
    models = []
    for h, w in sizes:
        label = resolution_label(h, w)
        onnx_path = onnx_file(out, h, w)
        side = export_student(
            net, h, w, onnx_path, opset, info, dynamo=dynamo, parity_tol=parity_tol, graph=profile.graph
        )
        entry: dict[str, Any] = {"label": label, "onnx": onnx_path.name, "qdq": None, "sidecar": side}
        if "int8" in profile.precisions and calib_images > 0 and dataset_cfg is not None:
            entry.update(_int8(onnx_path, dataset_cfg, calib_images, h, w, info.tensorrt))
        models.append(entry)
        log.info(
            "exported %s (opset %d, ORT parity %s m)", onnx_path, opset, side.get("ort_parity_max_abs_diff_m")
        )
    # the deployed files name the checkpoint they came from, and each model its export key and sha256
    source = {"checkpoint": info.checkpoint, "checkpoint_sha256": info.checkpoint_sha256}
    summary = {"profile": profile.name, "opset": opset, "out_dir": str(out), **source, "models": models}
    if bundle and profile.kind in ("jetson", "gpu"):
        recorded = [
            {**{k: m[k] for k in ("label", "onnx", "qdq")}, **{k: m["sidecar"][k] for k in SIDECAR_KEYS}}
            for m in models
        ]
        write_bundle(out, profile, recorded, source)
        summary["bundle"] = str(out / "run.sh")
    atomic_write_json(out / "export.json", summary)
    return summary


def _int8(onnx_path: Path, dataset_cfg: Any, n: int, h: int, w: int, tensorrt: str | None) -> dict[str, Any]:
    """Calibration batch from the training split (.npy in the bundle) and the Q/DQ model calibrated on it."""
    calib = calibration_batch(dataset_cfg, n, h, w, split="train")
    npy = onnx_path.parent / f"calib_{onnx_path.stem.removeprefix('student_')}.npy"
    buf = _npy_bytes(calib)
    atomic_write_bytes(npy, buf)
    qdq = onnx_path.with_name(f"{onnx_path.stem}_int8qdq.onnx")
    quantize_qdq(onnx_path, calib, qdq)
    model = onnx.load(qdq)
    check_trt_ops(model, tensorrt, qdq.name)
    fp32 = onnx_path.read_bytes()
    diff = ort_parity(model.SerializeToString(), calib[:1], _run(fp32, calib[:1]))
    return {
        "qdq": qdq.name,
        "calibration": {
            "file": npy.name,
            "images": len(calib),
            "split": "train",
            "int8_vs_fp32_max_abs_diff_m": diff,
        },
    }


def _run(model_bytes: bytes, image: np.ndarray) -> np.ndarray:
    from cream.export.onnx_checks import ort_session

    sess = ort_session(model_bytes)
    return sess.run(None, {sess.get_inputs()[0].name: image})[0]


def _npy_bytes(array: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()
