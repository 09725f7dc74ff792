"""Levers for the unpruned Table I network on this CPU (issue 16): PyTorch's x86 int8 path and Apache TVM,
against the OpenVINO backends bench.py already has, at batch 1.

    python benchmarks/bench_levers.py [--ckpt PATH] [--sizes 240x320,480x640] [--runs 50] [--tvm-trials 0]
        [--out logs/bench_levers.json]

- pt2e_x86_int8: torch.export, PT2E quantisation with torchao's X86InductorQuantizer (static, per-channel
  weights, calibrated on 32 training images), then torch.compile (Inductor, weights frozen): oneDNN int8.
- inductor_bf16: the same compile in bf16 autocast (AMX-bf16), for reference.
- tvm_llvm: the exported program through TVM Relax at -mcpu of this CPU; --tvm-trials N > 0 also tunes it
  with MetaSchedule for N trials (the static_shape_tuning pipeline).
- openvino_int8 / openvino_int8_stream: cream's backends (bench.py), timed the same way.
Each row: mean fps over --runs timed runs after 10 warm-ups (min/max), and delta1 change vs torch fp32 on
the first 64 test images. Needs torchao (pip install torchao) and apache-tvm (pip install apache-tvm) for
their rows; a lever that cannot build is recorded with its error.
"""

from __future__ import annotations

import argparse
import json
import time
import traceback
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from cream.data import build_datamodule
from cream.export.calibration import calibration_batch
from cream.export.cpu_graph import cpu_graph
from cream.export.fold import fold_batchnorm
from cream.metrics import DepthMetrics
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.runtime.backends import Backend
from cream.runtime.checkpoint import load_trained, resolve_ckpt
from cream.runtime.predictor import predictor_for
from cream.runtime.timing import fps_stats, time_backend


def pt2e_int8(net: torch.nn.Module, x: torch.Tensor, calib: np.ndarray):
    from torchao.quantization.pt2e.quantize_pt2e import convert_pt2e, prepare_pt2e
    from torchao.quantization.pt2e.quantizer import x86_inductor_quantizer as xiq

    quantizer = xiq.X86InductorQuantizer()
    quantizer.set_global(xiq.get_default_x86_inductor_quantization_config())
    with torch.no_grad():
        model = torch.export.export(net, (x,)).module()
        model = prepare_pt2e(model, quantizer)
        for i in range(len(calib)):
            model(torch.from_numpy(calib[i : i + 1]))
        model = convert_pt2e(model)
        torch._inductor.config.freezing = True
        compiled = torch.compile(model)
        compiled(x)
    return compiled


def inductor_bf16(net: torch.nn.Module, x: torch.Tensor):
    torch._inductor.config.freezing = True
    compiled = torch.compile(net)

    def run(t: torch.Tensor) -> torch.Tensor:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return compiled(t).float()

    with torch.no_grad():
        run(x)
    return run


def tvm_build(net: torch.nn.Module, x: torch.Tensor, trials: int, work: Path):
    import tvm
    from tvm import relax
    from tvm.relax.frontend.torch import from_exported_program

    with torch.no_grad():
        mod = from_exported_program(torch.export.export(net, (x,)), keep_params_as_input=False)
    target = tvm.target.Target({"kind": "llvm", "mcpu": tvm_cpu(), "num-cores": torch.get_num_threads()})
    if trials > 0:
        pipeline = relax.get_pipeline(
            "static_shape_tuning", target=target, work_dir=str(work), total_trials=trials
        )
        mod = pipeline(mod)
    ex = tvm.compile(mod, target)
    vm = relax.VirtualMachine(ex, tvm.cpu())
    return lambda t: torch.from_numpy(vm["main"](tvm.runtime.tensor(t.numpy()))[0].numpy())


def tvm_cpu() -> str:
    flags = open("/proc/cpuinfo").read()
    return "sapphirerapids" if "amx_int8" in flags else "skylake-avx512" if "avx512f" in flags else "x86-64"


def calib_for(run, x: torch.Tensor) -> np.ndarray:
    return calibration_batch(run.config["dataset"], 32, *x.shape[-2:], split="train")


def torch_backend(name: str, fn, precision: str) -> Backend:
    def run(a: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return fn(torch.from_numpy(a)).numpy()

    return Backend(name=name, precision=precision, run=run)


def accuracy(be: Backend, samples: list, dm) -> float:
    metrics = DepthMetrics(**dm.metric_kwargs)
    for s in samples:
        pred = torch.from_numpy(be.run(s["image"][None].numpy().astype(np.float32))).float()
        metrics.update(pred, s["depth"][None], s["valid"][None])
    return float(metrics.compute()["delta1"])


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--ckpt", default="latest")
    p.add_argument("--sizes", default="240x320,480x640")
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--tvm-trials", type=int, default=0)
    p.add_argument(
        "--levers", default="pt2e_x86_int8,inductor_bf16,tvm_llvm,openvino_int8,openvino_int8_stream"
    )
    p.add_argument("--out", default="logs/bench_levers.json")
    add_ledger_flag(p)
    args = p.parse_args()
    run = load_trained(resolve_ckpt(args.ckpt, "logs", untrained=False))
    dm = build_datamodule(OmegaConf.create(run.config["dataset"]))
    dm.prepare_data()
    dm.setup()
    samples = [dm.datasets["test"][i] for i in range(min(64, len(dm.datasets["test"])))]
    h0, w0 = samples[0]["image"].shape[-2:]
    plain = fold_batchnorm(run.net.eval()).eval()  # Table I as TensorRT gets it (TVM lacks amax)
    folded = cpu_graph(plain).eval()
    rows = []
    for size in args.sizes.split(","):
        h, w = (int(v) for v in size.split("x"))
        x = torch.rand(1, 3, h, w)
        for lever in [*args.levers.split(","), "torch_fp32"]:
            row = {"lever": lever, "resolution": f"{w}x{h}"}
            tic = time.perf_counter()
            try:
                if lever.startswith("openvino"):
                    pred = predictor_for(run, lever, Path("logs/bench_levers_onnx"))
                    be = pred.backend_for(h, w)
                    score_be = predictor_for(run, lever, Path("logs/bench_levers_onnx")).backend_for(h0, w0)
                elif lever == "torch_fp32":
                    be = score_be = torch_backend(lever, folded, "fp32")
                else:
                    make = {
                        "pt2e_x86_int8": lambda xx: pt2e_int8(folded, xx, calib_for(run, xx)),
                        "inductor_bf16": lambda xx: inductor_bf16(folded, xx),
                        "tvm_llvm": lambda xx: tvm_build(plain, xx, args.tvm_trials, Path("logs/tvm_work")),
                    }[lever]
                    be = torch_backend(lever, make(x), "int8")
                    score_be = torch_backend(lever, make(torch.rand(1, 3, h0, w0)), "int8")
                row["build_s"] = time.perf_counter() - tic
                row["fps"] = fps_stats(time_backend(be, x.numpy(), 10, args.runs))
                row["delta1"] = accuracy(score_be, samples, dm)
            except Exception as err:  # a lever that does not build here: record why
                row["error"] = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"[:300]
                row["trace"] = traceback.format_exc()[-800:]
            print(json.dumps({k: v for k, v in row.items() if k != "trace"}), flush=True)
            rows.append(row)
    ref = {r["resolution"]: r.get("delta1") for r in rows if r["lever"] == "torch_fp32"}
    for r in rows:
        if "delta1" in r and ref.get(r["resolution"]) is not None:
            r["delta1_change_pp"] = 100 * (r["delta1"] - ref[r["resolution"]])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(
        json.dumps({"ckpt": str(run.path), "threads": torch.get_num_threads(), "rows": rows}, indent=2)
    )
    to_ledger(args.ledger, {"ckpt": str(run.path), "threads": torch.get_num_threads(), "rows": rows})


if __name__ == "__main__":
    main()
