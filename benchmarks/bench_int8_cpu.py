"""The int8 levers on a CPU without AMX (issue 28): OpenVINO graphs, streams, fp32 ends, ONNX Runtime int8.

    python benchmarks/bench_int8_cpu.py [--ckpt PATH|latest|null] [--sizes 240x320,480x640] [--runs 50]
        [--repeats 3] [--levers a,b,...] [--calib 64] [--accuracy-images 0] [--out logs/bench_int8_cpu.json]

Each lever is built for each size and timed batch 1 (bench.py's timers) in `--repeats` passes of `--runs`
frames, the passes interleaved across levers so that load from other processes hits them alike; a row gives
the mean fps of each pass and their mean, min and max. The levers:
- torch_fp32, ort_fp32: fp32 references (the tensorrt graph for ONNX Runtime);
- ov:<graph>[:sync|:stream][:fp32_solver][:fp32_first]: NNCF int8 (PERFORMANCE preset, `--calib` training
  images) of graph tensorrt, cpu or avx2 (cream.export.cpu_graph), one synchronous request on all cores
  (bench.py's openvino_int8*) or one 1-thread stream per core (openvino_int8*_stream); fp32_solver /
  fp32_first keep the solver / the first layer out of quantization (NNCF ignored scope);
- ort:<graph>:<qdq|qop>:<u8|s8>[:pc][:rr][:t1]: onnxruntime.quantization.quantize_static on the same images
  (QDQ or QOperator format, u8 or s8 activations with s8 weights, per-channel weights, reduce_range i.e.
  7-bit weights that AVX2's vpmaddubsw cannot saturate), all cores or 1 intra-op thread (t1).
--accuracy-images N > 0 also scores delta1 on N test images at the dataset's resolution, change vs torch_fp32.
A lever that cannot build here is recorded with its error. Prints and writes the machine (cream.device).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from bench_levers import accuracy  # noqa: I001 (the sibling benchmark's delta1 of a backend)
from omegaconf import OmegaConf

from cream import device
from cream.data import build_datamodule
from cream.export.calibration import calibration_batch
from cream.export.onnx_export import export_student
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.runtime.backends import Backend, make_backend, openvino_compile, openvino_core, openvino_stream
from cream.runtime.checkpoint import resolve_student
from cream.runtime.timing import fps_stats, time_backend
from cream.settings.nodes import to_dict

DEFAULT_LEVERS = (
    "torch_fp32,ort_fp32,ov:cpu:sync,ov:cpu:stream,ov:tensorrt:sync,ov:tensorrt:stream,ov:avx2:sync,"
    "ov:avx2:stream,ov:avx2:sync:fp32_solver,ov:avx2:sync:fp32_solver:fp32_first,"
    "ov:avx2:stream:fp32_solver,ort:tensorrt:qdq:u8:pc,ort:tensorrt:qop:u8:rr,ort:avx2:qop:u8:rr,"
    "ort:avx2:qop:u8:rr:t1"
)


def default_dataset() -> dict:
    """bench.py's dataset (conf/bench.yaml): the calibration and test images of an untrained student."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(Path(__file__).resolve().parents[1] / "conf"), version_base=None):
        return to_dict(compose("bench").dataset)


def ov_int8(onnx: Path, calib: np.ndarray, opts: list[str]) -> Backend:
    import nncf

    ov = openvino_core()
    ignored = [
        p for o, p in (("fp32_solver", ".*solver.*"), ("fp32_first", ".*(first|encoder\\.0).*")) if o in opts
    ]
    scope = nncf.IgnoredScope(patterns=ignored, validate=False) if ignored else None
    model = nncf.quantize(
        ov.Core().read_model(str(onnx)),
        nncf.Dataset([calib[i : i + 1] for i in range(len(calib))]),
        subset_size=len(calib),
        preset=nncf.QuantizationPreset.PERFORMANCE,
        **({"ignored_scope": scope} if scope else {}),
    )
    if "stream" in opts:
        run, timer, streams, in_flight = openvino_stream(model, "int8", 0)
        return Backend(
            name="ov",
            precision="int8",
            run=run,
            note=f"{streams} streams, {in_flight} in flight",
            timer=timer,
        )
    return Backend(name="ov", precision="int8", run=openvino_compile(model, "int8", 0))


def ort_int8(onnx: Path, calib: np.ndarray, opts: list[str], work: Path) -> Backend:
    import onnxruntime as ort
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    from cream.export.calibration import calibration_reader

    out, pre = work / f"ort_{'_'.join(opts)}_{onnx.name}", work / f"pre_{onnx.name}"
    if not pre.is_file():  # shape inference first: the quantizer fails on the CPU graphs' Constant biases
        quant_pre_process(str(onnx), str(pre))
    quantize_static(
        str(pre),
        str(out),
        calibration_reader(calib),
        quant_format=QuantFormat.QDQ if "qdq" in opts else QuantFormat.QOperator,
        activation_type=QuantType.QUInt8 if "u8" in opts else QuantType.QInt8,
        weight_type=QuantType.QInt8,
        per_channel="pc" in opts,
        reduce_range="rr" in opts,
    )
    so = ort.SessionOptions()
    so.intra_op_num_threads, so.log_severity_level = (1 if "t1" in opts else 0), 3
    sess = ort.InferenceSession(str(out), so, providers=["CPUExecutionProvider"])
    return Backend(name="ort", precision="int8", run=lambda x: sess.run(None, {"image": x})[0])


def build(lever: str, net, info, calib: np.ndarray, h: int, w: int, work: Path) -> Backend:
    kind, *opts = lever.split(":")
    if kind in ("torch_fp32", "ort_fp32"):
        graph = "tensorrt"
    else:
        graph, opts = opts[0], opts[1:]
    onnx = work / f"{graph}_{w}x{h}.onnx"
    if not onnx.is_file():
        export_student(net, h, w, onnx, 17, info, parity_tol=1e-4, graph=graph)
    if kind in ("torch_fp32", "ort_fp32"):
        return make_backend(kind, net, onnx)
    return ov_int8(onnx, calib, opts) if kind == "ov" else ort_int8(onnx, calib, opts, work)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--ckpt", default="latest")
    p.add_argument("--sizes", default="240x320,480x640")
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--levers", default=DEFAULT_LEVERS)
    p.add_argument("--calib", type=int, default=64)
    p.add_argument("--accuracy-images", type=int, default=0)
    p.add_argument("--out", default="logs/bench_int8_cpu.json")
    add_ledger_flag(p)
    args = p.parse_args()
    net, info, dataset = resolve_student(None if args.ckpt == "null" else args.ckpt, "logs")
    dataset = dataset or default_dataset()
    machine = {
        **device.describe(),
        "native_int8_dot": device.native_int8_dot(),
        "torch_threads": torch.get_num_threads(),
    }
    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    print(json.dumps({"command": command, "machine": machine, "student": info.checkpoint or "untrained"}))
    levers, rows = args.levers.split(","), []
    work = Path(tempfile.mkdtemp(prefix="bench_int8_cpu_"))
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    for h, w in sizes:
        calib = calibration_batch(dataset, args.calib, h, w, split="train")
        x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
        built: dict[str, Backend] = {}
        for lever in levers:
            tic = time.perf_counter()
            try:
                built[lever] = build(lever, net, info, calib, h, w, work)
                rows.append({"lever": lever, "resolution": f"{w}x{h}", "build_s": time.perf_counter() - tic})
            except Exception as err:  # a lever that does not build here: record why
                rows.append(
                    {"lever": lever, "resolution": f"{w}x{h}", "error": f"{type(err).__name__}: {err}"[:300]}
                )
                print(json.dumps(rows[-1]), flush=True)
        passes: dict[str, list[float]] = {k: [] for k in built}
        for _ in range(args.repeats):  # interleaved: a burst of load from elsewhere hits every lever
            for lever, be in built.items():
                passes[lever].append(fps_stats(time_backend(be, x, 5, args.runs))["mean"])
        for row in rows:
            if row["resolution"] == f"{w}x{h}" and row["lever"] in passes:
                f = passes[row["lever"]]
                row.update(fps_passes=f, fps_mean=float(np.mean(f)), fps_min=min(f), fps_max=max(f))
                row["note"] = built[row["lever"]].note
                print(json.dumps(row), flush=True)
        del built
    if args.accuracy_images > 0:
        score_accuracy(rows, levers, net, info, dataset, args, work)
    student = info.checkpoint or "untrained"
    report = {"command": command, "machine": machine, "student": student, "runs": args.runs, "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2))
    to_ledger(args.ledger, report)
    print(f"{command}\n{machine['cpu']} ({machine['cores']} cores, {' '.join(machine['isa'])})")
    print(f"{'lever':45s} {'size':8s} fps mean (min, max) over {args.repeats} passes of {args.runs}")
    for r in rows:
        got = (
            f"{r['fps_mean']:6.1f} ({r['fps_min']:.1f}, {r['fps_max']:.1f})"
            if "fps_mean" in r
            else r["error"]
        )
        d1 = f"  delta1 {r['delta1_change_pp']:+.2f} pp" if "delta1_change_pp" in r else ""
        print(f"{r['lever']:45s} {r['resolution']:8s} {got}{d1}")


def score_accuracy(rows: list, levers: list, net, info, dataset: dict, args, work: Path) -> None:
    dm = build_datamodule(OmegaConf.create(dataset))
    dm.prepare_data()
    dm.setup()
    ds = dm.datasets["test"]
    samples = [ds[i] for i in range(min(len(ds), args.accuracy_images))]
    h, w = samples[0]["image"].shape[-2:]
    calib = calibration_batch(dataset, args.calib, h, w, split="train")
    scores = {}
    for lever in levers:
        try:
            scores[lever] = accuracy(build(lever, net, info, calib, h, w, work), samples, dm)
        except Exception as err:
            print(f"accuracy of {lever}: {type(err).__name__}: {err}"[:300], flush=True)
    ref = scores.get("torch_fp32")
    for r in rows:
        if r["lever"] in scores and ref is not None:
            r["delta1"], r["delta1_change_pp"] = scores[r["lever"]], 100 * (scores[r["lever"]] - ref)
            r["accuracy_at"] = f"{w}x{h}, {len(samples)} test images"


if __name__ == "__main__":
    main()
