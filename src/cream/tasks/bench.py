"""The bench task: Table V on this machine for every available backend, with roofline and accuracy deltas."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from cream.config import to_dict
from cream.data import build_datamodule
from cream.errors import CreamError
from cream.export.onnx_export import resolution_label
from cream.export.profiles import check_resolutions, load_profile
from cream.io import atomic_write_bytes, atomic_write_json
from cream.metrics import DepthMetrics
from cream.models.stats import count_macs
from cream.runtime.backends import BACKENDS, GRAPH, Backend
from cream.runtime.checkpoint import resolve_student
from cream.runtime.predictor import DepthPredictor
from cream.runtime.timing import fps_stats, machine, matmul_roofline, time_backend
from cream.validate import check_values, check_writable

log = logging.getLogger(__name__)


class Bench:
    """Everything one `python bench.py` measures, backend by backend and resolution by resolution."""

    def __init__(self, cfg: DictConfig) -> None:
        self.cfg = cfg
        for name in cfg.backends:
            if name not in BACKENDS:
                raise CreamError(f"unknown backend '{name}' in backends (valid: {', '.join(BACKENDS)})")
        check_values(cfg)  # the dataset.* keys give the accuracy split of an untrained student (ckpt=null)
        self.out = check_writable(
            cfg.out_dir or cfg.paths.output_dir, "out_dir" if cfg.out_dir else "paths.log_dir"
        )
        self.net, self.info, run_ds = resolve_student(cfg.ckpt, cfg.paths.log_dir)
        self.dataset = run_ds or to_dict(cfg.dataset)
        d = self.dataset
        one = DepthPredictor(
            self.net,
            None,
            None,
            float(d.get("min_depth", 1e-3)),
            float(d.get("max_depth", 10.0)),
            self.info.checkpoint or "untrained",
            work_dir=self.out,
            dataset=self.dataset,
            calib_images=int(cfg.calib_images),
            opset=int(cfg.opset),
            threads=int(cfg.threads),
            info=self.info,
        )
        self.predictors = [one.on(name) for name in cfg.backends]  # one int8 calibration batch per size

    def backends(self, h: int, w: int) -> list[Backend]:
        """Each backend at (h, w), built by the runtime's DepthPredictor: the same objects predict.py and
        slam.py run, timed here and scored by accuracy()."""
        return [p.backend_for(h, w) for p in self.predictors]

    def timings(self, roofline: dict) -> list[dict[str, Any]]:
        rows = []
        sizes = check_resolutions(
            to_dict(self.cfg.resolutions) or load_profile(self.cfg.hardware).resolutions
        )
        for h, w in sizes:
            gmacs = count_macs(self.net, h, w) / 1e9
            x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
            for be in self.backends(h, w):
                row: dict[str, Any] = {
                    "resolution": resolution_label(h, w),
                    "pixels": h * w,
                    "backend": be.name,
                    "precision": be.precision,
                    "graph": GRAPH[be.name],
                    "note": be.note,
                }
                if be.run is not None:
                    ms = time_backend(be, x, int(self.cfg.warmup), int(self.cfg.runs))
                    fps = fps_stats(ms)
                    gflops = 2 * gmacs / (fps["mean_ms"] / 1000.0)
                    peak = roofline.get(be.precision, {}).get("gflops")
                    row.update(
                        fps=fps,
                        runs=len(ms),
                        gmacs=gmacs,
                        gflops=gflops,
                        roofline_fraction=gflops / peak if peak else None,
                        mpix_per_s=fps["mean"] * h * w / 1e6,
                    )
                    log.info("%s %s: %.1f fps", row["resolution"], be.name, fps["mean"])
                rows.append(row)
        return rows

    def accuracy(self) -> dict[str, Any]:
        """delta1 and rmse of every backend on the test split, at the dataset's resolution."""
        dm = build_datamodule(OmegaConf.create(self.dataset))
        dm.prepare_data()
        dm.setup()
        ds = dm.datasets["test"]
        n = len(ds) if self.cfg.accuracy_images is None else min(len(ds), int(self.cfg.accuracy_images))
        samples = [ds[i] for i in range(n)]
        h, w = samples[0]["image"].shape[-2:]
        result: dict[str, Any] = {
            "split": "test",
            "images": n,
            "resolution": resolution_label(h, w),
            "backends": {},
        }
        for be in self.backends(h, w):
            if be.run is None:
                result["backends"][be.name] = {"note": be.note}
                continue
            metrics = DepthMetrics(**dm.metric_kwargs)
            for s in samples:
                pred = torch.from_numpy(be.run(s["image"][None].numpy().astype(np.float32))).float()
                metrics.update(pred, s["depth"][None], s["valid"][None])
            scores = {k: float(v) for k, v in metrics.compute().items()}
            result["backends"][be.name] = {"delta1": scores["delta1"], "rmse": scores["rmse"]}
        ref = result["backends"].get("torch_fp32", {})
        for entry in result["backends"].values():
            if "delta1" in entry and "delta1" in ref:
                entry["delta1_change_pp"] = 100.0 * (entry["delta1"] - ref["delta1"])
                entry["rmse_change_m"] = entry["rmse"] - ref["rmse"]
        return result


def _roofline_line(roofline: dict[str, dict]) -> str:
    parts = []
    for k, v in roofline.items():
        if v.get("emulated"):
            parts.append(f"{k} emulated, not measured")
        else:
            parts.append(f"{k} {'-' if v['gflops'] is None else round(v['gflops'])} ({v['how']})")
    return "; ".join(parts)


def to_markdown(report: dict[str, Any]) -> str:
    m, acc = report["machine"], report.get("accuracy") or {"backends": {}}
    isa = " ".join(m["isa"]) or "no ISA flags read"
    bf16, gpu = "yes" if m.get("native_bf16") else "no", m["gpu"] or "none"
    lines = [
        f"# Table V on {m['cpu']} ({m['cores']} cores, {isa}; native bf16: {bf16}; GPU: {gpu})",
        "",
        f"student {report['student']}; batch 1; {report['runs']} timed runs after {report['warmup']} warm-up",
        f"roofline GFLOP/s (int8: GOP/s), all cores, per precision: {_roofline_line(report['roofline'])}",
    ]
    for graph in ("cpu", "avx2"):
        names = sorted({r["backend"] for r in report["rows"] if r.get("graph") == graph})
        if names:
            what = "the network's CPU rewrite" + (", deconvs as phase convs" if graph == "avx2" else "")
            lines.append(f"{', '.join(names)}: {what} (cream.export.cpu_graph, same function)")
    if acc.get("images"):
        lines.append(
            f"accuracy: {acc['images']} {acc['split']} images at {acc['resolution']}, change vs torch_fp32"
        )
    lines += [
        "",
        "| resolution | backend | fps mean (min, max) | ms mean | GFLOP/s | % roofline (own precision) "
        "| Mpx/s "
        "| delta1 change (pp) | rmse change (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        a = acc["backends"].get(r["backend"], {})
        d1 = f"{a['delta1_change_pp']:+.2f}" if "delta1_change_pp" in a else "-"
        dr = f"{a['rmse_change_m']:+.4f}" if "rmse_change_m" in a else "-"
        if "fps" not in r:
            lines.append(f"| {r['resolution']} | {r['backend']} | {r['note']} | | | | | | |")
            continue
        f, frac = r["fps"], r["roofline_fraction"]
        name = f"{r['backend']} ({r['note']})" if r["note"] else r["backend"]
        lines.append(
            f"| {r['resolution']} | {name} | {f['mean']:.1f} ({f['min']:.1f}, {f['max']:.1f}) "
            f"| {f['mean_ms']:.2f} | {r['gflops']:.0f} | {'-' if frac is None else f'{100 * frac:.1f}'} "
            f"| {r['mpix_per_s']:.1f} | {d1} | {dr} |"
        )
    return "\n".join(lines) + "\n"


def _faster(a: dict[str, dict], b: dict[str, dict]) -> dict[str, dict]:
    """Per precision, the measurement with the higher rate (either where the other has none)."""
    return {k: max((a[k], b.get(k, a[k])), key=lambda v: v.get("gflops") or 0.0) for k in a}


def bench(cfg: DictConfig) -> dict[str, Any]:
    if int(cfg.threads) > 0:
        torch.set_num_threads(int(cfg.threads))
    b = Bench(cfg)
    roofline = matmul_roofline(int(cfg.roofline_size), int(cfg.roofline_repeats))
    rows = b.timings(roofline)
    # measured again after the rows, the faster kept: a burst of load elsewhere skews one measurement less
    roofline = _faster(roofline, matmul_roofline(int(cfg.roofline_size), int(cfg.roofline_repeats)))
    for row in rows:
        peak = roofline.get(row["precision"], {}).get("gflops")
        if "gflops" in row:
            row["roofline_fraction"] = row["gflops"] / peak if peak else None
    report: dict[str, Any] = {
        "machine": machine(),
        "student": f"{b.info.regime} ({b.info.checkpoint or 'untrained'})",
        "runs": int(cfg.runs),
        "warmup": int(cfg.warmup),
        "roofline": roofline,
        "rows": rows,
        "accuracy": b.accuracy() if cfg.accuracy else None,
    }
    atomic_write_json(b.out / "bench.json", report)
    md = to_markdown(report)
    atomic_write_bytes(b.out / "bench.md", md.encode())
    if cfg.wandb:
        _to_wandb(report, b.out, cfg)
    print(md + f"\nfolder: {b.out} (bench.json, bench.md)", flush=True)
    return report


def _to_wandb(report: dict[str, Any], out: Path, cfg: DictConfig) -> None:
    import wandb

    run = wandb.init(project="cream", job_type="bench", dir=str(out), mode="offline", config=to_dict(cfg))
    cols = [
        "resolution",
        "backend",
        "precision",
        "fps_mean",
        "fps_min",
        "fps_max",
        "gflops",
        "roofline_fraction",
    ]
    table = wandb.Table(columns=cols)
    for r in report["rows"]:
        f = r.get("fps", {})
        table.add_data(
            r["resolution"],
            r["backend"],
            r["precision"],
            f.get("mean"),
            f.get("min"),
            f.get("max"),
            r.get("gflops"),
            r.get("roofline_fraction"),
        )
    run.log({"bench/table_v": table})
    run.finish()
