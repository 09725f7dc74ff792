"""Threading sweep of the fastest CPU backends at one resolution (batch 1), for the deploy figures.

Usage: python benchmarks/deploy_threads.py CKPT [H W]   (a train.py checkpoint: its dataset calibrates int8)
Prints ms and fps per backend and thread count (1 and 2 on the 2-core machine); OpenVINO runs one stream
(PERFORMANCE_HINT=LATENCY) with INFERENCE_NUM_THREADS set, torch uses torch.set_num_threads.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from cream.export.calibration import calibration_batch
from cream.export.onnx_export import export_student
from cream.runtime.backends import GRAPH, make_backend
from cream.runtime.checkpoint import resolve_student
from cream.runtime.timing import fps_stats, time_runs


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    ckpt = sys.argv[1]
    h, w = (int(sys.argv[2]), int(sys.argv[3])) if len(sys.argv) > 3 else (240, 320)
    net, info, dataset = resolve_student(ckpt, "logs")
    with tempfile.TemporaryDirectory() as tmp:
        onnx = {g: Path(tmp) / f"s_{g}.onnx" for g in ("tensorrt", "cpu")}
        for graph, path in onnx.items():
            export_student(net, h, w, path, 17, info, graph=graph)
        calib = calibration_batch(dataset, 32, h, w)
        x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for name in ("torch_cl_bf16", "ort_fp32", "openvino_bf16", "openvino_int8"):
                be = make_backend(name, net, onnx[GRAPH[name]], threads, calib)
                if be.run is None:
                    print(f"{name:15s} threads={threads}: {be.note}")
                    continue
                s = fps_stats(time_runs(be.run, x, 10, 50))
                print(f"{name:15s} threads={threads}: {s['mean_ms']:7.2f} ms  {s['mean']:7.1f} fps")


if __name__ == "__main__":
    main()
