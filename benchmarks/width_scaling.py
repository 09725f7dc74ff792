"""How the student's latency follows its inner widths, per backend: Table I, every block at half and at a
quarter of its inner width (cream.models.pruning), each timed as bench.py times (batch 1, 10 warm-up, 50
runs), the median of 3 timings.

    python benchmarks/width_scaling.py --ckpt PATH [--size 240x320]
        [--backends openvino_int8_stream,openvino_int8,openvino_bf16,openvino_fp32,torch_fp32]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import numpy as np

from cream.models.pruning import prune_block
from cream.runtime.checkpoint import load_trained
from cream.runtime.predictor import predictor_for
from cream.runtime.timing import fps_stats, time_backend


def narrowed(net, keep: float):
    """Every block's inner width (not the decoder's trunks: Student.widths[INNER:]) times `keep`."""
    for i, w in enumerate(net.widths[: net.INNER]):
        net = prune_block(net, i, w - max(1, int(w * keep)))[0]
    return net


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--ckpt", required=True)
    p.add_argument("--size", default="240x320")
    p.add_argument(
        "--backends", default="openvino_int8_stream,openvino_int8,openvino_bf16,openvino_fp32,torch_fp32"
    )
    args = p.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    run = load_trained(args.ckpt)
    nets = {"table_i": run.net, "half": narrowed(run.net, 0.5), "quarter": narrowed(run.net, 0.25)}
    x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
    for name in args.backends.split(","):
        ms = {}
        for label, net in nets.items():
            with tempfile.TemporaryDirectory() as tmp:
                predictor = predictor_for(run, name, Path(tmp))
                predictor.net, predictor.calib_images = net, 16
                be = predictor.backend_for(h, w)
            ms[label] = statistics.median(fps_stats(time_backend(be, x, 10, 50))["mean_ms"] for _ in range(3))
        print(name, " ".join(f"{k} {v:.2f} ms" for k, v in ms.items()), flush=True)


if __name__ == "__main__":
    main()
