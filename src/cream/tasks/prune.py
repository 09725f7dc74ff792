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

import time
from typing import Any

import torch
from omegaconf import DictConfig

from cream.errors import CreamError
from cream.models.pruning import PRUNABLE
from cream.netadapt.latency_table import TableError
from cream.netadapt.pareto_outputs import save_pruned, to_markdown, write_outputs
from cream.netadapt.search import Search
from cream.netadapt.steps import Steps
from cream.runtime.backends import BACKENDS
from cream.runtime.checkpoint import load_trained, resolve_ckpt
from cream.settings.checks import check_writable
from cream.settings.prune_keys import prune_settings


def prune(cfg: DictConfig) -> dict[str, Any]:
    try:
        return _prune(cfg)
    except TableError as err:  # a table without the network's block rows, found mid-search: one line
        raise CreamError(str(err)) from None


def _prune(cfg: DictConfig) -> dict[str, Any]:
    started = time.time()
    s = prune_settings(cfg, backends=tuple(BACKENDS))
    if s.threads > 0:
        torch.set_num_threads(s.threads)
    torch.manual_seed(s.search.seed)
    out = check_writable(s.output_dir, "paths.log_dir")
    run = load_trained(resolve_ckpt(s.ckpt, s.log_dir, untrained=False))
    if not isinstance(run.net, PRUNABLE):
        raise CreamError(
            f"ckpt {run.path} is a {run.arch.get('arch')} network: prune.py prunes the students "
            "(model=student, model=fastdepth); train one with train.py"
        )
    net = run.net.eval()
    steps = Steps(Search(s, run, out), net)
    arch = run.arch.get("arch")
    report = steps.first(
        net, model_arg="" if arch == "student" else f"model={arch} ", checkpoint=str(run.path)
    )
    first = report["points"][0]
    if steps.ms_of(net.widths) <= s.goal_ms:
        report |= {"status": "target already met by the unpruned student", "final": first}
        write_outputs(out, report)
        raise CreamError(
            f"nothing to prune: the unpruned student already runs at {first['fps']:.1f} fps "
            f">= the target {1000 / s.goal_ms:.1f} fps on {report['latency_source']}; "
            f"wrote {out / 'pareto.json'}"
        )
    net, status = steps.walk(net, report)
    net, final, met = steps.last(net)
    report |= {"status": status if met else f"{status}; target not met", "final": final}
    report["seconds"] = time.time() - started
    keep = ("target", "latency_source", "resolution")
    save_pruned(
        out / "pruned.ckpt",
        net,
        run,
        {"from": str(run.path)} | {k: report[k] for k in keep} | {"fps": final["fps"]},
    )
    write_outputs(out, report)
    files = "pruned.ckpt, pareto.json/.md/.png" + (", latency_table.csv" if s.local else "")
    print(to_markdown(report) + f"\nfolder: {out} ({files})", flush=True)
    if not met:
        raise CreamError(
            f"target {1000 / s.goal_ms:.1f} fps not reached: {status}; the last point runs at "
            f"{final['fps']:.1f} fps (from {first['fps']:.1f}), widths {final['widths']}; "
            f"wrote {out / 'pruned.ckpt'} and pareto.json"
        )
    return report
