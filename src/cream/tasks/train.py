"""The training task: compose the DataModule, networks and regime module, fit, test, publish, report."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig, open_dict

from cream import device
from cream.data import build_datamodule
from cream.data.datamodule import collate
from cream.errors import CreamError
from cream.evaluation import constant_baseline, median_depth, metrics_table
from cream.io import atomic_write_bytes, atomic_write_json
from cream.lineage import finish_wandb, log_lineage, wandb_id
from cream.models.pretrained import source_facts
from cream.regimes import REGIMES, DepthModule
from cream.reporting.wandb_online import check_logger
from cream.runs import mark_failed, resolve_resume, run_key, write_record
from cream.runtime.checkpoint import check_resume_fits, load_weights
from cream.runtime.checkpoint_io import AtomicCheckpointIO
from cream.runtime.teachers import save_teacher
from cream.settings.checks import check_trainer
from cream.settings.composed import validate
from cream.settings.nodes import to_dict
from cream.settings.resolvers import sweep_key as cream_sweep
from cream.settings.targets import instantiate_group
from cream.tasks.teacher_supply import (
    arch_of,
    check_teacher_choice,
    check_teacher_dirs,
    teacher_expect,
    teacher_for,
    teacher_record,
)
from cream.tasks.train_parts import (
    build_module,
    checkpoint_selection,
    init_solver_bias,
    resolve_trainer_precision,
    trainer_callbacks,
)
from cream.transfer.teacher_cache import check_cacheable, teacher_tensors

log = logging.getLogger(__name__)


def _load_best(module: DepthModule, trainer: L.Trainer) -> str | None:
    best = getattr(trainer.checkpoint_callback, "best_model_path", "") or None
    if best:
        load_weights(module, best)
    return best


def train(cfg: DictConfig) -> dict[str, Any]:
    """Train one regime on one dataset; returns (and writes to metrics.json) what the run measured. A W&B run
    it opened is finished whether training ends or fails (as lightning-hydra-template's task_wrapper does)."""
    opened: list = []
    try:
        return _train(cfg, opened)
    except BaseException as err:  # run.json "running" would claim a run that goes on
        mark_failed(Path(cfg.paths.output_dir), err)
        raise
    finally:
        finish_wandb(opened)


def _train(cfg: DictConfig, opened: list) -> dict[str, Any]:
    started, cpu_started = time.time(), time.process_time()
    cfg = validate(cfg)
    check_trainer(cfg)  # a GPU trainer on a machine without one: one line before anything is built
    check_logger(cfg)  # W&B online without a key: one line before any work
    precision = resolve_trainer_precision(cfg)
    out = Path(cfg.paths.output_dir)
    check_teacher_choice(cfg)
    spec = REGIMES[cfg.regime.name]
    cached = bool(cfg.teacher.get("cache")) and (spec.tensor_stage or "distil" in spec.stages)
    if cached:
        check_cacheable(to_dict(cfg.dataset))  # before a head is fitted or a teacher loaded
    check_teacher_dirs(cfg, cached)  # before a teacher trains only to find it cannot be published
    teacher, trained_s = teacher_for(cfg, train)  # first, so a missing teacher stops the run before any work
    if cfg.trainer.get("accelerator") == "cpu":
        device.warn_if_shared_cpu()
    L.seed_everything(cfg.seed, workers=True)
    dm = build_datamodule(cfg.dataset)
    dm.seed = int(cfg.seed)
    dm.reveal_labels = spec.all_labels
    dm.steps_per_epoch = cfg.get("steps_per_epoch")
    dm.prepare_data()
    dm.setup("fit")
    frames, batch = len(dm.datasets["train"]), int(cfg.dataset.batch_size)
    if frames < batch:  # the last partial batch is dropped: there would be nothing to train on
        raise CreamError(
            f"the {cfg.dataset.name} training split has {frames} frame(s), fewer than "
            f"dataset.batch_size={batch}: lower dataset.batch_size, or check the split (limit, val_scenes)"
        )
    prior = median_depth(dm.train_dataloader())  # for the solver's bias and the constant baseline
    selection = checkpoint_selection(cfg, dm.val_split)
    module = build_module(cfg, dm.metric_kwargs, teacher, selection)
    dm.frames_for = module.frames_for  # the median above read the labelled frames, whatever the regime
    if cached:  # a tensor or distillation stage always has a teacher
        kind = "features" if spec.tensor_stage else "depth"
        cache = teacher_tensors(
            teacher,
            cfg.teacher.checkpoint,
            to_dict(cfg.dataset),
            dm.datasets["train"],
            Path(cfg.paths.teacher_dir) / "cache",
            int(cfg.dataset.eval_batch_size),
            collate,
            kind,
        )
        setattr(module, "teacher_tensors" if kind == "features" else "teacher_depth", cache)
    if cfg.solver_bias_init == "median" and not REGIMES[cfg.regime.name].transplant:
        init_solver_bias(module.net, prior)
    resume_from, previous = resolve_resume(cfg, out)
    if resume_from:  # another regime's or network's checkpoint: one line, not a size-mismatch traceback
        check_resume_fits(resume_from, module, auto=cfg.resume == "auto")
    if previous and previous.get("wandb_id") and "wandb" in (cfg.get("logger") or {}):
        with open_dict(cfg):  # the resumed run continues its W&B run
            cfg.logger.wandb.id, cfg.logger.wandb.resume = previous["wandb_id"], "allow"
    loggers = instantiate_group(cfg, "logger")
    opened.extend(loggers)
    pools = {module.frames_for(e) for e in range(module.total_epochs)}
    reload = dm.has_unlabelled and len(pools) > 1 and not dm.steps_per_epoch  # the epoch length changes
    trainer = L.Trainer(
        **to_dict(cfg.trainer),
        **({"reload_dataloaders_every_n_epochs": 1} if reload else {}),
        max_epochs=module.total_epochs,
        logger=loggers or False,
        callbacks=trainer_callbacks(cfg, loggers),
        plugins=[AtomicCheckpointIO()],
        default_root_dir=str(out),
    )
    record: dict[str, Any] = {}
    if trainer.is_global_zero:
        record = write_record(
            out,
            {"key": run_key(cfg), "started": started},
            status="running",
            wandb_id=wandb_id(loggers),
            resumed_from=str(resume_from) if resume_from else None,
            teacher=teacher_record(cfg) if teacher is not None else None,
            precision=precision,
        )
    trainer.fit(module, datamodule=dm, ckpt_path=str(resume_from) if resume_from else None)
    best = _load_best(module, trainer)
    result: dict[str, Any] = {
        "regime": cfg.regime.name,
        "dataset": cfg.dataset.name,
        "seed": int(cfg.seed),
        "experiment": cfg.experiment_name,
        "network": module.net.__class__.__name__,
        "precision": precision,
        "machine": device.describe(),
        "epochs": module.total_epochs,
        "stages": module.stages(),
        "best_checkpoint": best,
        "global_step": trainer.global_step,
        "frames": {**dm.frame_counts(), "steps_per_epoch": dm.steps_per_epoch},
        "resumed_from": {"checkpoint": str(resume_from), "global_step": module.start_step}
        if resume_from
        else None,
        "val_history": module.val_history,
        "checkpoint_selection": selection,
        "protocol": dm.protocol(
            averaging=cfg.metrics_averaging,
            images=len(dm.datasets["test"]) if cfg.test_after_fit else None,
        ).to_json(),
    }
    if facts := source_facts(module.net) or source_facts(teacher):
        result["pretrained_source"] = facts
    if teacher is not None:
        result["teacher"] = teacher_record(cfg)
        if trained_s:  # this job trained the pool teacher first (its own run, reported apart)
            result["teacher"]["trained_here_s"] = trained_s
    if "distil" in spec.stages:
        result["distillation"] = {
            "target": "the teacher's depth on every training frame, plus the depth loss on labelled ones",
            "align": cfg.regime.distil_align,
            "weight": cfg.regime.distil_weight,
        }
    if cfg.test_after_fit:
        tested = trainer.test(module, datamodule=dm, verbose=False)
        result["test"] = {k.removeprefix("test/"): v for k, v in tested[0].items() if k != "test/loss"}
        if trainer.is_global_zero:
            result["constant_baseline"] = {
                "depth_m": prior,
                "test": constant_baseline(
                    dm.test_dataloader(), prior, dm.metric_kwargs, cfg.metrics_averaging
                ),
            }
    if REGIMES[cfg.regime.name].is_teacher and trainer.is_global_zero:
        info = {**teacher_expect(cfg), "run": str(out), "val_delta1": _best_score(trainer), "seed": cfg.seed}
        info.update(getattr(module.net, "record", {}))  # a pretrained teacher: its source and hash
        path = save_teacher(cfg.teacher.checkpoint, module.net, arch_of(cfg.teacher), info)
        result["published_teacher"] = str(path)
        log.info("published teacher weights to %s", path)
    result["duration_s"] = round(time.time() - started - trained_s, 1)  # the pool teacher's is its own
    result["cpu_s"] = round(time.process_time() - cpu_started, 1)  # all threads of this process
    if trainer.is_global_zero:
        name = f"{cfg.regime.name}-{cfg.dataset.name}-{cfg.experiment_name}-{cream_sweep()}-s{cfg.seed}"
        result["artifacts"] = log_lineage(loggers, result, result.get("teacher", {}).get("path"), out, name)
        atomic_write_json(out / "metrics.json", result)
        write_record(out, record, status="finished")
        if "test" in result:
            rows = {cfg.regime.name: result["test"]}
            if "constant_baseline" in result:
                rows["constant depth"] = result["constant_baseline"]["test"]
            atomic_write_bytes(out / "metrics.md", metrics_table(rows).encode())
        print_summary(result, out)
    return result


def _best_score(trainer: L.Trainer) -> float | None:
    score = getattr(trainer.checkpoint_callback, "best_model_score", None)
    return float(score) if score is not None else None


def print_summary(result: dict[str, Any], out: Path) -> None:
    lines = [
        f"\n{result['regime']} on {result['dataset']}: {result['epochs']} epochs in {result['duration_s']} s"
    ]
    hist = result["val_history"]
    if hist:
        lines.append(
            f"val/delta1 after epoch 1: {hist[0]['val/delta1']:.3f}; at the end: {hist[-1]['val/delta1']:.3f}"
        )
    if "test" in result:
        lines.append("test: " + ", ".join(f"{k}={v:.4f}" for k, v in result["test"].items()))
    if "constant_baseline" in result:
        base = result["constant_baseline"]
        lines.append(
            f"constant-depth baseline ({base['depth_m']:.2f} m): delta1={base['test']['delta1']:.4f}, "
            f"abs_rel={base['test']['abs_rel']:.4f}, rmse={base['test']['rmse']:.4f}"
        )
    if "published_teacher" in result:
        lines.append(f"teacher published to {result['published_teacher']}")
    lines.append(f"run folder: {out} (metrics.json, checkpoints/)")
    print("\n".join(lines), flush=True)
