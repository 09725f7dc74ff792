"""The prune task: `python prune.py ckpt=PATH backend=NAME resolution=[H,W] target_fps=N` (NetAdapt-style).

Each step asks for `prune.step_fraction` of the unpruned latency less. Every block proposes the widest inner
width that saves that much by the latency table (timed on the backend, or read from latency_table=); each
proposal is pruned (cream.models.pruning), fine-tuned for prune.proposal_steps and scored on prune.val_images
validation frames; the one that loses the least abs_rel per millisecond saved is kept, fine-tuned for
prune.finetune_steps, timed whole on the backend (as bench.py times) and scored on the validation split. The
loop stops at the target; the last network gets prune.final_steps more and is scored on test too. Written to
the run folder: pruned.ckpt (loadable by every command), latency_table.csv, pareto.json/.md/.png.
"""

from __future__ import annotations

import copy
import itertools
import logging
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn
from torch.utils.data import DataLoader, Subset

from cream.config import to_dict
from cream.data import build_datamodule
from cream.data.datamodule import collate
from cream.errors import CreamError
from cream.evaluation import score
from cream.export.block_timing import block_shapes, measure_in_network
from cream.export.latency_table import LatencyTable, TableError, read_table, write_table
from cream.export.onnx_export import resolution_label
from cream.figures.pareto import plot_pareto
from cream.io import atomic_write_bytes, atomic_write_json
from cream.losses import TensorLoss, build_depth_loss
from cream.metrics import DepthMetrics
from cream.models.pruning import prune_block
from cream.models.student import Student
from cream.runtime.backends import BACKENDS
from cream.runtime.checkpoint import TrainedRun, load_trained, resolve_ckpt, write_trained
from cream.runtime.predictor import DepthPredictor
from cream.runtime.teachers import load_any_teacher
from cream.runtime.timing import fps_stats, machine, time_backend
from cream.validate import check_writable

log = logging.getLogger(__name__)
LOSSES = ("depth", "tensor")
SCORED = ("delta1", "abs_rel", "rmse")


def target_ms(cfg: DictConfig) -> float:
    """The latency target in ms from exactly one of target_fps / target_ms."""
    fps, ms = cfg.target_fps, cfg.target_ms
    if (fps is None) == (ms is None):
        raise CreamError("give exactly one of target_fps=<frames/s> or target_ms=<milliseconds per frame>")
    key = "target_fps" if ms is None else "target_ms"
    try:
        value = float(fps if ms is None else ms)
    except (TypeError, ValueError):
        raise CreamError(
            f"{key} must be a positive number, got {fps if ms is None else ms!r} (e.g. {key}=30)"
        ) from None
    if not value > 0 or math.isinf(value):
        raise CreamError(f"{key} must be a positive number, got {value} (e.g. {key}=30)")
    return 1000.0 / value if ms is None else value


def check_config(cfg: DictConfig) -> tuple[int, int]:
    if cfg.latency_table is None and cfg.backend not in BACKENDS:
        raise CreamError(f"unknown backend '{cfg.backend}' (valid: {', '.join(BACKENDS)})")
    res = to_dict(cfg.resolution)
    if not (isinstance(res, list) and len(res) == 2 and all(isinstance(v, int) and v >= 8 for v in res)):
        raise CreamError(f"resolution must be [H, W] in pixels (e.g. [240, 320]), got {res}")
    if res[0] % 8 or res[1] % 8:
        raise CreamError(f"resolution {res}: H and W must be multiples of 8 (the encoder's stride)")
    p = cfg.prune
    if p.loss not in LOSSES:
        raise CreamError(f"unknown prune.loss '{p.loss}' (valid: {', '.join(LOSSES)})")
    if not 0 < float(p.step_fraction) < 1:
        raise CreamError(f"prune.step_fraction must be in (0, 1), got {p.step_fraction}")
    if int(p.granularity) < 1:
        raise CreamError(f"prune.granularity must be at least 1 channel, got {p.granularity}")
    return int(res[0]), int(res[1])


class Search:
    """One checkpoint's data, losses and timing, shared by every step of the search."""

    def __init__(self, cfg: DictConfig, run: TrainedRun, out: Path) -> None:
        self.cfg, self.run, self.out = cfg, run, out
        self.h, self.w = check_config(cfg)
        self.dataset = dict(run.config["dataset"])
        self.dm = build_datamodule(OmegaConf.create(self.dataset))
        self.dm.seed = int(cfg.prune.seed)
        self.dm.prepare_data()
        self.dm.setup()
        self.batches = itertools.cycle(self.dm.train_dataloader())  # the fine-tune stream, never reset
        val = self.dm.datasets["val"]
        n = len(val) if cfg.prune.val_images is None else min(len(val), int(cfg.prune.val_images))
        self.quick_val = DataLoader(
            Subset(val, range(n)), batch_size=int(self.dataset["eval_batch_size"]), collate_fn=collate
        )
        loss = dict(run.config.get("loss") or {"name": "l1"})
        self.depth_loss = build_depth_loss(loss.pop("name"), **loss)
        self.teacher = None
        if cfg.prune.loss == "tensor":
            self.teacher, _ = load_any_teacher(
                "auto", run, "prune.loss=tensor", "prune with prune.loss=depth (the default)"
            )
            self.teacher.eval()
        self.calib: dict = {}  # int8 calibration batches, shared by every network timed

    # ----- accuracy ---------------------------------------------------------------------------------
    def scores(self, net: nn.Module, loader: DataLoader | None = None, split: str = "val") -> dict:
        loader = loader or getattr(self.dm, f"{split}_dataloader")()
        result = score(net.eval(), loader, DepthMetrics(**self.dm.metric_kwargs))
        return {k: result["metrics"][k] for k in SCORED}

    def finetune(self, net: Student, steps: int) -> Student:
        """`steps` Adam steps with the depth loss (or the tensor loss against the checkpoint's teacher)."""
        if steps <= 0:
            return net
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=float(self.cfg.prune.lr))
        tensor = TensorLoss()
        for _ in range(steps):
            batch = next(self.batches)
            if self.teacher is None:
                loss = self.depth_loss(net(batch["image"]), batch["depth"], batch["valid"])
            else:
                with torch.no_grad():
                    target = self.teacher.features(batch["image"]).float()
                loss = tensor(net.features(batch["image"]), target)
            if not torch.isfinite(loss):
                raise CreamError(
                    f"non-finite fine-tune loss {loss.item()}: lower prune.lr (now {self.cfg.prune.lr})"
                )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        return net.eval()

    # ----- latency ----------------------------------------------------------------------------------
    def timer(self, net: Student) -> Callable[[], float]:
        """The whole network built on the backend once; each call times it at batch 1 as bench.py does
        (warmup, then runs frames) and returns the mean ms per frame."""
        d = self.dataset
        with tempfile.TemporaryDirectory(prefix="cream_prune_") as tmp:  # ONNX read at build time only
            predictor = DepthPredictor(
                copy.deepcopy(net).eval(), None, None, float(d["min_depth"]), float(d["max_depth"]),
                "pruning candidate", self.cfg.backend, work_dir=Path(tmp), dataset=d,
                calib_images=int(self.cfg.calib_images), threads=int(self.cfg.threads),
                calib_cache=self.calib,
            )  # fmt: skip
            be = predictor.backend_for(self.h, self.w)
        if be.run is None:
            raise CreamError(f"backend={self.cfg.backend}: {be.note.removeprefix('skipped: ')}")
        x = np.random.default_rng(0).random((1, 3, self.h, self.w), dtype=np.float32)
        return lambda: fps_stats(time_backend(be, x, int(self.cfg.warmup), int(self.cfg.runs)))["mean_ms"]

    def measure(self, net: Student) -> dict[str, Any]:
        """prune.repeats timings of the network: fps of their median, with the spread (min, max)."""
        time_once = self.timer(net)
        ms = sorted(time_once() for _ in range(int(self.cfg.prune.repeats)))
        mid = float(np.median(ms))
        return {"mean": 1000.0 / mid, "min": 1000.0 / ms[-1], "max": 1000.0 / ms[0], "mean_ms": mid, "ms": ms}


def load_table(cfg: DictConfig, search: Search, net: Student) -> LatencyTable:
    """latency_table=<file>, checked against the resolution; else every needed entry timed on the backend."""
    if cfg.latency_table is not None:
        try:
            table = read_table(str(cfg.latency_table))
        except TableError as err:
            raise CreamError(str(err)) from None
        if table.resolution != (search.h, search.w):
            th, tw = table.resolution
            raise CreamError(
                f"latency table {cfg.latency_table} is for {resolution_label(th, tw)}, not resolution="
                f"[{search.h},{search.w}]: pass resolution=[{th},{tw}] or time the blocks at this size"
            )
        return table
    table = measure_in_network(
        net, block_shapes(net, search.h, search.w), int(cfg.prune.granularity),
        search.timer, int(cfg.prune.repeats), (search.h, search.w), cfg.backend, _cpu_name(),
    )  # fmt: skip
    write_table(str(search.out / "latency_table.csv"), table)
    return table


def _cpu_name() -> str:
    m = machine()
    return f"{m['cpu']} ({m['cores']} cores)"


def proposals(net: Student, shapes: list[str], table: LatencyTable, want_ms: float, g: int) -> list[dict]:
    """Per block: the widest width (a multiple of g) that saves want_ms by the table. Where no block can
    save that much, the request halves (to a sixty-fourth), then every block offers one step of g."""
    options = {i: [w for w in range(mid - 1, 0, -1) if w % g == 0] for i, mid in enumerate(net.widths)}

    def offer(i: int, w: int, meets: bool) -> dict:
        now = table.ms(shapes[i], net.widths[i])
        saved = now - table.ms(shapes[i], w)
        return {
            "block": i,
            "shape": shapes[i],
            "from": net.widths[i],
            "to": w,
            "saved_ms": saved,
            "meets": meets,
        }

    for halving in range(7):
        want = want_ms / 2**halving
        found = []
        for i, widths in options.items():
            now = table.ms(shapes[i], net.widths[i])
            w = next((w for w in widths if now - table.ms(shapes[i], w) >= want), None)
            if w is not None:
                found.append(offer(i, w, True) | {"asked_ms": want})
        if found:
            return found
    return [p for p in (offer(i, ws[0], False) for i, ws in options.items() if ws) if p["saved_ms"] > 0]


def _point(step: int, net: Student, ms: dict | None, predicted: float, val: dict, extra: dict) -> dict:
    fps = None if ms is None else ms["mean"]
    return {
        "step": step,
        "widths": list(net.widths),
        "measured": ms,
        "predicted_ms": predicted,
        "fps": fps if fps is not None else 1000.0 / predicted,
        "val": val,
        **extra,
    }


def save_pruned(path: Path, net: Student, run: TrainedRun, record: dict[str, Any]) -> None:
    """A train.py-format checkpoint of the pruned student (weights and run config only)."""
    config = copy.deepcopy(run.config)
    config["arch"] = {**config["arch"], "widths": list(net.widths)}
    if isinstance(config.get("model"), dict):
        config["model"]["widths"] = list(net.widths)
    config["pruning"] = record
    write_trained(path, net, run.regime, config)


def to_markdown(report: dict[str, Any]) -> str:
    t = report["target"]
    lines = [
        f"# Pruning {report['checkpoint']}",
        "",
        f"latency on {report['latency_source']} at {report['resolution']}, batch 1; "
        f"target {t['fps']:.1f} fps ({t['ms']:.3f} ms); {report['status']}",
        "accuracy on the validation split (torch fp32); the final point also on test",
        "",
        "| step | pruned block | widths | fps (measured mean) | predicted ms | val delta1 | val abs_rel |",
        "|---:|---|---|---:|---:|---:|---:|",
    ]
    for p in report["points"]:
        c = p.get("choice")
        what = f"{c['block']}: {c['from']} -> {c['to']} (-{c['saved_ms']:.3f} ms)" if c else "-"
        fps = f"{p['measured']['mean']:.1f}" if p["measured"] else f"{p['fps']:.1f} (table)"
        lines.append(
            f"| {p['step']} | {what} | {p['widths']} | {fps} | {p['predicted_ms']:.3f} "
            f"| {p['val']['delta1']:.4f} | {p['val']['abs_rel']:.4f} |"
        )
    final, first = report["final"], report["points"][0]
    if "test" in final:
        lines += [
            "",
            f"final: {final['fps']:.1f} fps, widths {final['widths']}; "
            f"test delta1 {final['test']['delta1']:.4f} "
            f"(unpruned {first['test']['delta1']:.4f}), abs_rel {final['test']['abs_rel']:.4f} "
            f"(unpruned {first['test']['abs_rel']:.4f})",
            f"retrain this shape with transfer: python train.py regime=tr 'model.widths={widths_arg(final)}'",
        ]
    return "\n".join(lines) + "\n"


def widths_arg(point: dict) -> str:
    """[64,56,...]: the widths as one shell word for model.widths= (no spaces)."""
    return "[" + ",".join(str(w) for w in point["widths"]) + "]"


def write_outputs(out: Path, report: dict[str, Any]) -> None:
    atomic_write_json(out / "pareto.json", report)
    atomic_write_bytes(out / "pareto.md", to_markdown(report).encode())
    plot_pareto(report["points"], out / "pareto.png", f"{report['resolution']}, {report['latency_source']}")


def prune(cfg: DictConfig) -> dict[str, Any]:
    try:
        return _prune(cfg)
    except TableError as err:  # a table without the network's block rows, found mid-search: one line
        raise CreamError(str(err)) from None


def _prune(cfg: DictConfig) -> dict[str, Any]:
    started = time.time()
    if int(cfg.threads) > 0:
        torch.set_num_threads(int(cfg.threads))
    torch.manual_seed(int(cfg.prune.seed))
    goal = target_ms(cfg)
    check_config(cfg)
    out = check_writable(cfg.paths.output_dir, "paths.log_dir")
    run = load_trained(resolve_ckpt(cfg.ckpt, cfg.paths.log_dir, untrained=False))
    if not isinstance(run.net, Student):
        raise CreamError(f"ckpt {run.path} is a {run.arch.get('arch')} network: prune.py prunes students")
    search = Search(cfg, run, out)
    net, g = run.net.eval(), int(cfg.prune.granularity)
    local = cfg.latency_table is None
    measured = search.measure(net) if local else None
    table = load_table(cfg, search, net)
    shapes = block_shapes(net, search.h, search.w)
    start = list(net.widths)  # predictions add the table's differences to the starting network's time

    def ms_of(m: dict | None, widths: list[int]) -> float:
        return m["mean_ms"] if m is not None else table.predict(shapes, start, widths)

    def point_of(step: int, net: Student, measured: dict | None, extra: dict) -> dict:
        predicted = table.predict(shapes, start, net.widths)
        return _point(step, net, measured, predicted, search.scores(net), extra)

    first = point_of(0, net, measured, {})
    first["test"] = search.scores(net, split="test")
    points = [first]
    report: dict[str, Any] = {
        "checkpoint": str(run.path),
        "resolution": resolution_label(search.h, search.w),
        "latency_source": cfg.backend if local else f"latency table {cfg.latency_table} ({table.backend})",
        "target": {"ms": goal, "fps": 1000.0 / goal},
        "config": to_dict(cfg.prune),
        "table": {"noise_ms": table.noise_ms, "raw": table.raw, "used": table.blocks} if local else None,
        "points": points,
    }
    if ms_of(measured, net.widths) <= goal:
        report |= {"status": "target already met by the unpruned student", "final": first}
        write_outputs(out, report)
        raise CreamError(
            f"nothing to prune: the unpruned student already runs at {first['fps']:.1f} fps "
            f">= the target {1000 / goal:.1f} fps on {report['latency_source']}; wrote {out / 'pareto.json'}"
        )
    step_ms = float(cfg.prune.step_fraction) * ms_of(measured, net.widths)
    status = None
    for step in range(1, int(cfg.prune.max_steps) + 1):
        options = proposals(net, shapes, table, step_ms, g)
        if not options:
            at_min = all(w <= g for w in net.widths)
            status = "stopped: " + (
                "every block is at its minimum width" if at_min
                else "the latency table shows no saving for any block that can still be pruned"
            )  # fmt: skip
            break
        base = search.scores(net, search.quick_val)["abs_rel"]
        for p in options:
            trial, _ = prune_block(net, p["block"], p["from"] - p["to"])
            p["abs_rel"] = search.scores(
                search.finetune(trial, int(cfg.prune.proposal_steps)), search.quick_val
            )["abs_rel"]
            p["loss_per_ms"] = (p["abs_rel"] - base) / max(p["saved_ms"], 1e-6)
        choice = min(options, key=lambda p: p["loss_per_ms"])
        net, _ = prune_block(net, choice["block"], choice["from"] - choice["to"])
        net = search.finetune(net, int(cfg.prune.finetune_steps))
        measured = search.measure(net) if local else None
        point = point_of(step, net, measured, {"choice": choice, "proposals": options})
        points.append(point)
        write_outputs(out, report | {"status": f"running: step {step}", "final": point})  # a stop keeps them
        log.info(
            "step %d: block %d %d -> %d, %.1f fps, val delta1 %.4f",
            step,
            choice["block"],
            choice["from"],
            choice["to"],
            point["fps"],
            point["val"]["delta1"],
        )
        if ms_of(measured, net.widths) <= goal:
            status = "target met"
            break
    else:
        status = f"stopped after prune.max_steps={cfg.prune.max_steps} steps"
    net = search.finetune(net, int(cfg.prune.final_steps))
    measured = search.measure(net) if local else None
    final = point_of(len(points), net, measured, {"final_steps": int(cfg.prune.final_steps)})
    final["test"] = search.scores(net, split="test")
    met = ms_of(measured, net.widths) <= goal
    report |= {
        "status": status if met else f"{status}; target not met",
        "final": final,
        "seconds": time.time() - started,
    }
    record = {
        "from": str(run.path),
        "target": report["target"],
        "latency_source": report["latency_source"],
        "resolution": report["resolution"],
        "fps": final["fps"],
    }
    save_pruned(out / "pruned.ckpt", net, run, record)
    write_outputs(out, report)
    table_file = ", latency_table.csv" if local else ""
    print(
        to_markdown(report) + f"\nfolder: {out} (pruned.ckpt, pareto.json/.md/.png{table_file})", flush=True
    )
    if not met:
        raise CreamError(
            f"target {1000 / goal:.1f} fps not reached: {status}; the last point runs at "
            f"{final['fps']:.1f} fps (from {first['fps']:.1f}), widths {final['widths']}; "
            f"wrote {out / 'pruned.ckpt'} and pareto.json"
        )
    return report
