"""The bench task: Table V on this machine for every available backend, with roofline and accuracy deltas."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from cream.data import build_datamodule
from cream.errors import CreamError
from cream.export.onnx_export import ExportInfo, resolution_label
from cream.io import atomic_write_bytes, atomic_write_json
from cream.metrics import DepthMetrics
from cream.models import STUDENT_ARCHS
from cream.models.peers import PEERS, build_peer, peer_name
from cream.models.stats import count_macs, count_parameters
from cream.runtime.backends import BACKENDS, GRAPH, PRECISION, Backend
from cream.runtime.bench_report import peer_table, to_markdown
from cream.runtime.checkpoint import resolve_student
from cream.runtime.predictor import DepthPredictor
from cream.runtime.timing import fps_stats, machine, matmul_roofline, time_backend
from cream.settings.checks import check_values, check_writable
from cream.settings.deploy import BenchSettings, bench_settings
from cream.settings.nodes import frozen

log = logging.getLogger(__name__)


class Bench:
    """Everything one `python bench.py` measures, backend by backend and resolution by resolution."""

    def __init__(self, settings: BenchSettings, *, entry: str | None, out: Path, sub: str | None) -> None:
        """entry: one of `models` (a peer name or a checkpoint; None: `ckpt`); out: the checked run folder;
        sub: the entry's own work folder in it."""
        s = self.settings = settings
        self.out = out
        work = self.out / sub if sub else self.out
        self.trained = True  # weights from a checkpoint, or the untrained student bench always scored
        if entry in PEERS:
            # cream's own students stay TensorRT-checked; another peer's graph is for the CPU backends only
            self.info = ExportInfo(regime="random weights", check_tensorrt=entry in STUDENT_ARCHS)
            self.net, run_ds = build_peer(entry), None
            self.name, self.trained = entry, False
        else:
            self.net, self.info, run_ds = resolve_student(entry or s.ckpt, s.log_dir)
            self.name = peer_name(self.net)
        self.dataset = run_ds or dict(s.dataset)
        d = self.dataset
        one = DepthPredictor(
            net=self.net,
            min_depth=float(d.get("min_depth", 1e-3)),
            max_depth=float(d.get("max_depth", 10.0)),
            label=self.info.checkpoint or "untrained",
            work_dir=work,
            dataset=self.dataset,
            calib_images=s.calib_images,
            opset=s.opset,
            threads=s.threads,
            info=self.info,
        )
        self.predictors = [one.on(name) for name in s.backends]  # one int8 calibration batch per size

    @property
    def label(self) -> str:
        """The network and where its weights come from, for the table."""
        return (
            f"{self.name} ({self.info.regime}{', ' + self.info.checkpoint if self.info.checkpoint else ''})"
        )

    def backends(self, h: int, w: int) -> list[Backend]:
        """Each backend at (h, w), built by the runtime's DepthPredictor: the same objects predict.py and
        slam.py run, timed here and scored by accuracy()."""
        return [self._backend(p, h, w) for p in self.predictors]

    def _backend(self, p: DepthPredictor, h: int, w: int) -> Backend:
        try:
            return p.backend_for(h, w)
        except CreamError as err:  # e.g. a peer's graph TensorRT cannot take: a row saying why, not a crash
            return Backend(name=p.backend, precision=PRECISION[p.backend], run=None, note=f"not built: {err}")

    def timings(self, roofline: dict) -> list[dict[str, Any]]:
        rows = []
        s = self.settings
        for h, w in s.sizes:
            gmacs = count_macs(self.net, h, w) / 1e9
            x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
            for be in self.backends(h, w):
                row: dict[str, Any] = {
                    "network": self.name,
                    "resolution": resolution_label(h, w),
                    "pixels": h * w,
                    "backend": be.name,
                    "precision": be.precision,
                    "graph": GRAPH[be.name],
                    "note": be.note,
                }
                if be.run is not None:
                    ms = time_backend(be, x, s.warmup, s.runs)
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
        dm = build_datamodule(frozen(self.dataset))
        dm.prepare_data()
        dm.setup()
        ds = dm.datasets["test"]
        n = len(ds) if self.settings.accuracy_images is None else min(len(ds), self.settings.accuracy_images)
        samples = [ds[i] for i in range(n)]
        h, w = samples[0]["image"].shape[-2:]
        result: dict[str, Any] = {
            "split": "test",
            "images": n,
            "resolution": resolution_label(h, w),
            "backends": {},
        }
        for p in self.predictors:  # the runtime's one batch entry, as eval.py's backend= runs it
            be = self._backend(p, h, w)
            if be.run is None:
                result["backends"][be.name] = {"note": be.note}
                continue
            metrics = DepthMetrics(**dm.metric_kwargs)
            for s in samples:
                metrics.update(p.batch(s["image"][None]), s["depth"][None], s["valid"][None])
            scores = {k: float(v) for k, v in metrics.compute().items()}
            result["backends"][be.name] = {"delta1": scores["delta1"], "rmse": scores["rmse"]}
        ref = result["backends"].get("torch_fp32", {})
        for entry in result["backends"].values():
            if "delta1" in entry and "delta1" in ref:
                entry["delta1_change_pp"] = 100.0 * (entry["delta1"] - ref["delta1"])
                entry["rmse_change_m"] = entry["rmse"] - ref["rmse"]
        return result


def _faster(a: dict[str, dict], b: dict[str, dict]) -> dict[str, dict]:
    """Per precision, the measurement with the higher rate (either where the other has none)."""
    return {k: max((a[k], b.get(k, a[k])), key=lambda v: v.get("gflops") or 0.0) for k in a}


def settings_of(cfg: DictConfig) -> BenchSettings:
    """bench.py's settings, checked: the backends and peers it may time, the sizes."""
    return bench_settings(cfg, backends=BACKENDS, peers=PEERS)


def bench(cfg: DictConfig) -> dict[str, Any]:
    s = settings_of(cfg)
    check_values(cfg)  # the dataset.* keys give the accuracy split of an untrained student (ckpt=null)
    if s.threads > 0:
        torch.set_num_threads(s.threads)
    out = check_writable(s.out, s.out_key)
    many = len(s.models) > 1
    benches = [Bench(s, entry=e, out=out, sub=f"net{i}" if many else None) for i, e in enumerate(s.models)]
    b = benches[0]
    roofline = matmul_roofline(s.roofline_size, s.roofline_repeats)
    rows = []
    for i, one in enumerate(benches):
        rows += [{**r, "network_index": i} for r in one.timings(roofline)]
    # measured again after the rows, the faster kept: a burst of load elsewhere skews one measurement less
    roofline = _faster(roofline, matmul_roofline(s.roofline_size, s.roofline_repeats))
    for row in rows:
        peak = roofline.get(row["precision"], {}).get("gflops")
        if "gflops" in row:
            row["roofline_fraction"] = row["gflops"] / peak if peak else None
    networks = [
        {
            "name": one.name,
            "label": one.label,
            "trained": one.trained,
            "params": count_parameters(one.net),
            "gmacs": {
                r["resolution"]: r["gmacs"] * 1e9 for r in rows if r["network_index"] == i and "gmacs" in r
            },
            "accuracy": one.accuracy() if s.accuracy and one.trained else None,
        }
        for i, one in enumerate(benches)
    ]
    report: dict[str, Any] = {
        "machine": machine(),
        "student": f"{b.info.regime} ({b.info.checkpoint or 'untrained'})",
        "runs": s.runs,
        "warmup": s.warmup,
        "roofline": roofline,
        "rows": rows,
        "accuracy": networks[0]["accuracy"],
        "networks": networks,
        "peers": peer_table(rows, networks) if many else None,
    }
    atomic_write_json(out / "bench.json", report)
    md = to_markdown(report)
    atomic_write_bytes(out / "bench.md", md.encode())
    if s.wandb:
        _to_wandb(report, out, dict(s.config))
    print(md + f"\nfolder: {out} (bench.json, bench.md)", flush=True)
    return report


def _to_wandb(report: dict[str, Any], out: Path, config: dict[str, Any]) -> None:
    import wandb

    run = wandb.init(project="cream", job_type="bench", dir=str(out), mode="offline", config=config)
    cols = ["network", "resolution", "backend", "precision", "fps_mean", "fps_min", "fps_max", "gflops",
            "roofline_fraction"]  # fmt: skip
    table = wandb.Table(columns=cols)
    for r in report["rows"]:
        f = r.get("fps", {})
        table.add_data(*(r.get(c) for c in cols[:4]), f.get("mean"), f.get("min"), f.get("max"),
                       r.get("gflops"), r.get("roofline_fraction"))  # fmt: skip
    run.log({"bench/table_v": table})
    run.finish()
