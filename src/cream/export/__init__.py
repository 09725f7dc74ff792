"""Deployment: TensorRT-ready ONNX export, hardware profiles, Jetson timing bundles, CPU backends.

Modules: profiles (HardwareConfig, load_profile, TensorRT opsets and ops), fold (BN folding), onnx_export
(export_student), onnx_checks, calibration (int8 data and Q/DQ), pipeline (export_all, resolve_student),
on_train_end (ExportOnTrainEnd), jetson (write_bundle), trtexec_log (stdlib-only Table V parser), backends and
timing (bench.py), latency_table (stdlib-only prune.py tables) and block_timing (timing blocks for them).
This package root stays light: cream.config imports the hardware schema from it.
"""

from cream.export.profiles import HardwareConfig, check_profile, check_resolutions

__all__ = ["HardwareConfig", "check_profile", "check_resolutions"]
