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

import logging
import time
from typing import Any

import torch
from omegaconf import DictConfig

from cream.errors import CreamError
from cream.export.onnx_export import resolution_label
from cream.models.pruning import PRUNABLE, Prunable, prune_block
from cream.netadapt.block_timing import block_shapes
from cream.netadapt.latency_table import TableError
from cream.netadapt.pareto_outputs import pareto_point, save_pruned, to_markdown, write_outputs
from cream.netadapt.search import Search, check_config, load_table, proposals, target_ms
from cream.runtime.checkpoint import load_trained, resolve_ckpt
from cream.settings.checks import check_writable
from cream.settings.nodes import to_dict

log = logging.getLogger(__name__)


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
    if not isinstance(run.net, PRUNABLE):
        raise CreamError(
            f"ckpt {run.path} is a {run.arch.get('arch')} network: prune.py prunes the students "
            "(model=student, model=fastdepth); train one with train.py"
        )
    search = Search(cfg, run, out)
    net, g = run.net.eval(), int(cfg.prune.granularity)
    local = cfg.latency_table is None
    measured = search.measure(net) if local else None
    shapes = block_shapes(net, search.h, search.w)
    table = load_table(cfg, search, net, shapes)
    start = list(net.widths)  # predictions add the table's differences to the starting network's time

    def ms_of(m: dict | None, widths: list[int]) -> float:
        return m["mean_ms"] if m is not None else table.predict(shapes, start, widths)

    def point_of(step: int, net: Prunable, measured: dict | None, extra: dict) -> dict:
        predicted = table.predict(shapes, start, net.widths)
        return pareto_point(step, net, measured, predicted, search.scores(net), extra)

    first = point_of(0, net, measured, {})
    first["test"] = search.scores(net, split="test")
    points = [first]
    report: dict[str, Any] = {
        "checkpoint": str(run.path),
        "resolution": resolution_label(search.h, search.w),
        "latency_source": cfg.backend if local else f"latency table {cfg.latency_table} ({table.backend})",
        "target": {"ms": goal, "fps": 1000.0 / goal},
        "config": to_dict(cfg.prune),
        "precision": search.precision,
        "model_arg": "" if run.arch.get("arch") == "student" else f"model={run.arch.get('arch')} ",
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
