"""The training task: compose the DataModule, networks and regime module, fit, test, publish, report."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig

from cream import device
from cream.data import build_datamodule
from cream.data.datamodule import DepthDataModule, collate
from cream.errors import CreamError
from cream.evaluation import constant_baseline, metrics_table, starting_depth
from cream.io import atomic_write_bytes, atomic_write_json
from cream.lineage import finish_wandb, log_lineage, wandb_id
from cream.models.pretrained import source_facts
from cream.regimes import DepthModule
from cream.regimes.factory import build_module, checkpoint_selection, init_solver_bias
from cream.reporting.wandb_online import check_logger
from cream.runs import mark_failed, resolve_resume, write_record
from cream.runtime.checkpoint import check_resume_fits, load_weights
from cream.runtime.checkpoint_io import AtomicCheckpointIO
from cream.runtime.teachers import save_teacher
from cream.runtime.trainer_setup import build_loggers, trainer_callbacks
from cream.settings.nodes import to_dict
from cream.settings.run_keys import sweep_key as cream_sweep
from cream.settings.training import TrainSettings, arch_of, teacher_run_config, train_settings
from cream.transfer.teacher_cache import teacher_tensors
from cream.transfer.teacher_supply import check_teacher_supply, teacher_expect, teacher_for, teacher_record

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
    s = train_settings(cfg)  # every key checked, precision resolved: one line per mistake
    check_logger(s.logger)  # W&B online without a key: one line before any work
    out = Path(s.output_dir)
    check_teacher_supply(s.teacher, s.cache_teacher, s.dataset)  # before a teacher is trained or loaded
    train_teacher = lambda run: train(teacher_run_config(cfg, run))  # noqa: E731  (a teacher's own run)
    teacher, trained_s = teacher_for(s.teacher, train_teacher)  # first: a missing teacher stops the run now
    if s.trainer.get("accelerator") == "cpu":
        device.warn_if_shared_cpu()
    L.seed_everything(s.seed, workers=True)
    dm, prior = _datamodule(s)
    targets = _teacher_targets(s, teacher, dm)
    selection = checkpoint_selection(s.callbacks, dm.val_split)
    module = build_module(s, metric_kwargs=dm.metric_kwargs, teacher=teacher, selection=selection, **targets)
    if s.solver_bias_init == "median" and not s.spec.transplant:
        init_solver_bias(module.net, prior)
    resume_from, previous = resolve_resume(s, out)
    if resume_from:  # another regime's or network's checkpoint: one line, not a size-mismatch traceback
        check_resume_fits(resume_from, module, auto=s.resume == "auto")
    loggers = build_loggers(s.logger, previous)  # a resumed run continues its W&B run
    opened.extend(loggers)
    pools = {module.frames_for(e) for e in range(module.total_epochs)}
    reload = dm.has_unlabelled and len(pools) > 1 and not dm.steps_per_epoch  # the epoch length changes
    trainer = L.Trainer(
        **s.trainer,
        **({"reload_dataloaders_every_n_epochs": 1} if reload else {}),
        max_epochs=module.total_epochs,
        logger=loggers or False,
        callbacks=trainer_callbacks(s.callbacks, s.trainer, loggers),
        plugins=[AtomicCheckpointIO()],
        default_root_dir=str(out),
    )
    record: dict[str, Any] = {}
    if trainer.is_global_zero:
        record = write_record(
            out,
            {"key": s.key, "started": started},
            status="running",
            wandb_id=wandb_id(loggers),
            resumed_from=str(resume_from) if resume_from else None,
            teacher=teacher_record(s.teacher) if teacher is not None else None,
            precision=s.precision,
        )
    trainer.fit(module, datamodule=dm, ckpt_path=str(resume_from) if resume_from else None)
    result = _result(s, module, trainer, dm, teacher, resume_from, selection, prior)
    if teacher is not None and trained_s:  # this job trained the pool teacher first (its own run)
        result["teacher"]["trained_here_s"] = trained_s
    if s.spec.is_teacher and trainer.is_global_zero:
        result["published_teacher"] = _publish_teacher(s, module.net, trainer, out)
    result["duration_s"] = round(time.time() - started - trained_s, 1)  # the pool teacher's is its own
    result["cpu_s"] = round(time.process_time() - cpu_started, 1)  # all threads of this process
    if trainer.is_global_zero:
        _write(s, out, result, loggers, record)
    return result


def _datamodule(s: TrainSettings) -> tuple[DepthDataModule, float]:
    """The DataModule built with the run's seed and the regime's frames, set up; the median training depth
    (for the solver's bias and the constant baseline: read on the labelled frames, whatever the regime)."""
    dm = build_datamodule(
        s.dataset,
        seed=s.seed,
        frames_for=s.epoch_frames,
        reveal_labels=s.spec.all_labels,
        steps_per_epoch=s.steps_per_epoch,
        windows=s.video.offsets if s.video else None,
        given_poses=bool(s.video and s.video.poses == "given"),
    )
    dm.prepare_data()
    dm.setup("fit")
    frames, batch = len(dm.datasets["train"]), int(s.dataset.batch_size)
    if frames < batch:  # the last partial batch is dropped: there would be nothing to train on
        raise CreamError(
            f"the {s.dataset.name} training split has {frames} frame(s), fewer than "
            f"dataset.batch_size={batch}: lower dataset.batch_size, or check the split (limit, val_scenes)"
        )
    return dm, starting_depth(dm, float(s.dataset.max_depth))


def _teacher_targets(s: TrainSettings, teacher: Any, dm: DepthDataModule) -> dict[str, Any]:
    """teacher.cache=true: the teacher's tensors (or kd's depth) per training frame, for the module."""
    if not s.cache_teacher:  # a tensor or distillation stage always has a teacher
        return {}
    kind = "features" if s.spec.tensor_stage else "depth"
    cache = teacher_tensors(
        teacher,
        s.teacher.checkpoint,
        to_dict(s.dataset),
        dm.datasets["train"],
        Path(s.teacher_dir) / "cache",
        int(s.dataset.eval_batch_size),
        collate,
        kind,
    )
    return {"teacher_tensors" if kind == "features" else "teacher_depth": cache}


def _result(
    s: TrainSettings, module: DepthModule, trainer: L.Trainer, dm: DepthDataModule,
    teacher: Any, resume_from: Path | None, selection: dict[str, Any], prior: float,
) -> dict[str, Any]:  # fmt: skip
    """What the fit measured, on the best checkpoint's weights, and the test split's scores."""
    best = _load_best(module, trainer)
    result: dict[str, Any] = {
        "regime": s.regime,
        "dataset": s.dataset.name,
        "seed": s.seed,
        "experiment": s.experiment,
        "network": module.net.__class__.__name__,
        "precision": s.precision,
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
            averaging=s.averaging, images=len(dm.datasets["test"]) if s.test_after_fit else None
        ).to_json(),
    }
    if facts := source_facts(module.net) or source_facts(teacher):
        result["pretrained_source"] = facts
    if teacher is not None:
        result["teacher"] = teacher_record(s.teacher)
    if s.test_after_fit:
        tested = trainer.test(module, datamodule=dm, verbose=False)
        result["test"] = {k.removeprefix("test/"): v for k, v in tested[0].items() if k != "test/loss"}
        if trainer.is_global_zero:
            baseline = constant_baseline(dm.test_dataloader(), prior, dm.metric_kwargs, s.averaging)
            result["constant_baseline"] = {"depth_m": prior, "test": baseline}
    return result | module.record()  # the regime's own: kd's distillation, the video regimes' scale


def _write(s: TrainSettings, out: Path, result: dict[str, Any], loggers: list, record: dict) -> None:
    """metrics.json, metrics.md, the finished run.json and the lineage, then the summary."""
    name = f"{s.regime}-{s.dataset.name}-{s.experiment}-{cream_sweep()}-s{s.seed}"
    result["artifacts"] = log_lineage(loggers, result, result.get("teacher", {}).get("path"), out, name)
    atomic_write_json(out / "metrics.json", result)
    write_record(out, record, status="finished")
    if "test" in result:
        rows = {s.regime: result["test"]}
        if "constant_baseline" in result:
            rows["constant depth"] = result["constant_baseline"]["test"]
        atomic_write_bytes(out / "metrics.md", metrics_table(rows).encode())
    print_summary(result, out)


def _publish_teacher(s: TrainSettings, net: Any, trainer: L.Trainer, out: Path) -> str:
    score = getattr(trainer.checkpoint_callback, "best_model_score", None)
    info = {
        **teacher_expect(s.teacher),
        "run": str(out),
        "val_delta1": float(score) if score is not None else None,
    }
    info.update({"seed": s.seed, **getattr(net, "record", {})})  # a pretrained teacher: its source and hash
    path = save_teacher(s.teacher.checkpoint, net, arch_of(s.teacher.node), info)
    log.info("published teacher weights to %s", path)
    return str(path)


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
    if "test_median_scaled" in result:  # per image (a video regime records its scale in "scale_source")
        lines.append(
            "test, median-scaled: "
            + ", ".join(f"{k}={v:.4f}" for k, v in result["test_median_scaled"].items())
        )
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
