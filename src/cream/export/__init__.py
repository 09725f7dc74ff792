"""Deployment: TensorRT-ready ONNX export, hardware profiles, Jetson timing bundles.

Modules: profiles (HardwareConfig, load_profile, TensorRT opsets and ops), fold (BN folding), cpu_graph,
onnx_export (export_student), onnx_checks, calibration (int8 data and Q/DQ), pipeline (export_all), jetson
(write_bundle, write_block_bundle), trtexec_log (stdlib-only Table V parser). prune.py's latency tables
and block timing are cream.netadapt's; the backends that run an export, and their timing, are cream.runtime's;
the end-of-training export is cream.callbacks.ExportOnTrainEnd.
This package root stays light (the hardware schema itself is cream.settings.schemas').
"""

from cream.export.profiles import HardwareConfig, check_profile, check_resolutions

__all__ = [
    "HardwareConfig",
    "check_profile",
    "check_resolutions",
    # the modules other packages may import (cream.export.<module>); any other module is the package's own
    "calibration",
    "cpu_graph",
    "fold",
    "jetson",
    "onnx_cache",
    "onnx_checks",
    "onnx_export",
    "pipeline",
    "profiles",
    "trtexec_log",
]
