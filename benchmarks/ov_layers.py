"""Where OpenVINO int8 spends a frame: per-layer times of the paper's graph and cream's CPU rewrites.

Usage: python benchmarks/ov_layers.py CKPT [H W] [THREADS]   (defaults 240 320 1; needs the openvino extra)
The three graphs (tensorrt, cpu, avx2) are quantized the way bench.py's openvino_int8 does it (NNCF, 64
training images of the checkpoint's dataset) and profiled with PERF_COUNT over 50 runs; per graph it prints
the summed kernel time, the time per node type and the slowest nodes. Profiling adds overhead: compare the
graphs, not the totals with bench.py.
"""

from __future__ import annotations

import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from cream.export.calibration import calibration_batch
from cream.export.onnx_export import export_student
from cream.runtime.backends import openvino_config, openvino_model
from cream.runtime.checkpoint import resolve_student


def profile(model, threads: int, x: np.ndarray, runs: int = 50) -> dict[str, tuple[str, float]]:
    import openvino as ov

    config = {"PERFORMANCE_HINT": "LATENCY", "INFERENCE_NUM_THREADS": threads, "PERF_COUNT": True}
    request = (
        ov.Core().compile_model(model, "CPU", {**config, **openvino_config("int8")}).create_infer_request()
    )
    for _ in range(10):
        request.infer({0: x})
    ms: dict[str, float] = defaultdict(float)
    kind: dict[str, str] = {}
    for _ in range(runs):
        request.infer({0: x})
        for p in request.profiling_info:
            ms[p.node_name] += p.real_time.total_seconds() * 1e3 / runs
            kind[p.node_name] = f"{p.node_type}/{p.exec_type}"
    return {name: (kind[name], t) for name, t in ms.items()}


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    h, w = (int(sys.argv[2]), int(sys.argv[3])) if len(sys.argv) > 3 else (240, 320)
    threads = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    net, info, dataset = resolve_student(sys.argv[1], "logs")
    calib = calibration_batch(dataset, 64, h, w)
    x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        for graph in ("tensorrt", "cpu", "avx2"):
            path = Path(tmp) / f"{graph}.onnx"
            export_student(net, h, w, path, 17, info, graph=graph)
            nodes = profile(openvino_model(path, "int8", calib), threads, x)
            by_type: dict[str, float] = defaultdict(float)
            for node_type, t in nodes.values():
                by_type[node_type.split("/")[0]] += t
            total = sum(t for _, t in nodes.values())
            print(f"\n== graph={graph} {w}x{h}, {threads} thread(s): {total:.2f} ms of kernels")
            ranked = sorted(by_type.items(), key=lambda kv: -kv[1])
            print("   " + ", ".join(f"{k} {v:.2f}" for k, v in ranked))
            for name, (node_type, t) in sorted(nodes.items(), key=lambda kv: -kv[1][1])[:12]:
                print(f"   {t:6.3f} ms  {node_type:40s} {name[:60]}")


if __name__ == "__main__":
    main()
