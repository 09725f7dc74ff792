"""The training task: compose the DataModule, networks and regime module, fit, test, publish, report."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig, open_dict
from torch import nn

from cream import device
from cream.config import instantiate_group, missing_keys, stage_optims, to_dict, validate
from cream.config import sweep_key as cream_sweep
from cream.data import build_datamodule
from cream.data.datamodule import collate
from cream.device import training_precision
from cream.errors import CreamError
from cream.evaluation import constant_baseline, median_depth, metrics_table
from cream.io import atomic_write_bytes, atomic_write_json, file_hash
from cream.lineage import log_lineage
from cream.losses import build_depth_loss
from cream.models import PRETRAINED_ARCHS, build_network
from cream.models.pretrained import source_facts, source_of
from cream.regimes import REGIME_MODULES, REGIMES, DepthModule
from cream.runs import resolve_resume, run_key, write_record
from cream.runtime.checkpoint import check_resume_fits, load_weights
from cream.runtime.checkpoint_io import AtomicCheckpointIO
from cream.runtime.teachers import NON_ARCH_KEYS, load_teacher, make_hint, save_teacher
from cream.tasks.teacher_pool import ensure_pool_teacher
from cream.transfer.teacher_cache import check_cacheable, teacher_tensors
from cream.validate import check_trainer

log = logging.getLogger(__name__)


def arch_of(node: DictConfig) -> dict[str, Any]:
    """The constructor arguments of a model or teacher config node (what a teacher file records)."""
    return {k: v for k, v in to_dict(node).items() if k not in NON_ARCH_KEYS}


def teacher_for(cfg: DictConfig) -> tuple[nn.Module | None, float]:
    """The frozen teacher a regime reads, and the seconds spent training it here (teacher.pool); a
    pretrained teacher's head is fitted first where it is missing."""
    if not REGIMES[cfg.regime.name].needs_teacher:
        return None, 0.0
    extra = "".join(
        f" {k}={cfg[k]}" for k, default in (("experiment_name", "default"), ("seed", 42)) if cfg[k] != default
    )
    pretrained = cfg.teacher.arch in PRETRAINED_ARCHS
    if pretrained:
        key = "path" if cfg.teacher.arch == "hf" else "target"
        extra += f" teacher.{key}={cfg.teacher[key]}"
    regime = "teacher_head" if pretrained else "teacher"
    hint = make_hint(cfg.dataset.name, cfg.teacher.name, extra, regime)
    path = Path(cfg.teacher.checkpoint)
    trained_s = ensure_pool_teacher(cfg, train) if cfg.teacher.get("pool") and not pretrained else 0.0
    wait_for_file(path, float(cfg.teacher.get("wait_min", 0)))
    if not path.exists() and pretrained:
        fit_head(cfg)
    return load_teacher(path, hint=hint, expect=teacher_expect(cfg), arch=arch_of(cfg.teacher)), trained_s


def check_teacher_choice(cfg: DictConfig) -> None:
    """The teacher group's required keys are set; regime=teacher trains cream's own teacher, teacher_head
    a pretrained one's head."""
    unset = missing_keys(cfg.teacher, "teacher.")
    if unset:
        raise CreamError(
            f"teacher={cfg.teacher.name} needs {', '.join(f'{k}=<...>' for k in unset)} "
            f"(conf/teacher/{cfg.teacher.name}.yaml leaves {'it' if len(unset) == 1 else 'them'} unset)"
        )
    pretrained = cfg.teacher.arch in PRETRAINED_ARCHS
    if cfg.regime.name == "teacher" and pretrained:
        raise CreamError(
            f"teacher={cfg.teacher.name} is pretrained: fit its head with regime=teacher_head "
            "(regime=teacher trains cream's own teacher, teacher=small or resnet50)"
        )
    if cfg.regime.name == "teacher_head" and not pretrained:
        raise CreamError(
            "regime=teacher_head fits the head of a pretrained teacher: add teacher=hf teacher.path=<folder> "
            "or teacher=module teacher.target=<class> (regime=teacher trains cream's own teacher)"
        )


def fit_head(cfg: DictConfig) -> None:
    """regime=teacher_head for teacher.head_epochs in <run>/teacher_head, before the student that needs it."""
    head = cfg.copy()
    with open_dict(head):
        head.regime = {
            "name": "teacher_head",
            "epochs": int(cfg.teacher.head_epochs),
            "tensor_epochs": 0,
            "tensor_loss_weight": 1.0,
            "stage1": {},
        }
        head.paths.output_dir = str(Path(cfg.paths.output_dir) / "teacher_head")
        head.resume = None
    log.info(
        "no fitted head at %s: fitting it first (%d epochs)", cfg.teacher.checkpoint, cfg.teacher.head_epochs
    )
    train(head)


def teacher_expect(cfg: DictConfig) -> dict[str, Any]:
    """What a teacher file records about its training data (and a fitted head about its pretrained source),
    and must share with its students."""
    out = {"dataset": cfg.dataset.name, "height": int(cfg.dataset.height), "width": int(cfg.dataset.width)}
    source = source_of(cfg.teacher)
    return {**out, "source": source} if source else out


def teacher_record(cfg: DictConfig) -> dict[str, str]:
    """The teacher file a student used: path and sha256 (metrics.json, run.json)."""
    return {"path": str(cfg.teacher.checkpoint), "sha256": file_hash(cfg.teacher.checkpoint, digits=64)}


def wait_for_file(path: Path, minutes: float, poll_s: float = 30.0) -> None:
    """In a sweep where the teacher trains beside its students, wait for its weights to be published."""
    deadline = time.time() + 60 * minutes
    if not path.exists() and minutes > 0:
        log.info("waiting up to %.0f min for the teacher file %s", minutes, path)
    while not path.exists() and time.time() < deadline:
        time.sleep(min(poll_s, max(0.0, deadline - time.time())))


def build_module(
    cfg: DictConfig,
    metric_kwargs: dict[str, Any],
    teacher: nn.Module | None,
    selection: dict[str, Any] | None = None,
) -> DepthModule:
    arch = arch_of(cfg[REGIMES[cfg.regime.name].network])
    loss_kwargs = {k: v for k, v in to_dict(cfg.loss).items() if k != "name"}
    try:
        net = build_network(arch)
        depth_loss = build_depth_loss(cfg.loss.name, **loss_kwargs)
    except (ValueError, TypeError) as err:
        raise CreamError(str(err)) from None
    return REGIME_MODULES[cfg.regime.name](
        net=net,
        depth_loss=depth_loss,
        optim=to_dict(cfg.optim),
        metric_kwargs=metric_kwargs,
        epochs=cfg.regime.epochs,
        tensor_epochs=cfg.regime.tensor_epochs,
        tensor_loss_weight=cfg.regime.tensor_loss_weight,
        teacher=teacher,
        distil_weight=cfg.regime.distil_weight,
        distil_align=cfg.regime.distil_align,
        stage_optims=stage_optims(cfg.regime),
        channels_last=cfg.channels_last,
        averaging=cfg.metrics_averaging,
        run_config={"arch": arch, **to_dict(cfg), "checkpoint_selection": selection},
    )


def busy_elsewhere(seconds: float = 0.3) -> float:
    """Cores kept busy by other processes over a short window (Linux /proc/stat); 0 where unknown."""

    def jiffies() -> tuple[int, int]:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
        return sum(fields) - fields[3] - fields[4], sum(fields)  # busy (all but idle, iowait), all

    try:
        (busy0, all0), own0 = jiffies(), time.process_time()
        time.sleep(seconds)
        (busy1, all1), own1 = jiffies(), time.process_time()
    except (OSError, ValueError, IndexError):
        return 0.0
    cores = (busy1 - busy0) / max(all1 - all0, 1) * (os.cpu_count() or 1)
    return max(0.0, cores - (own1 - own0) / seconds)


def warn_if_shared_cpu() -> None:
    """torch's threads wait for one another at every layer: on a CPU another process keeps busy, training runs
    several times slower than its share of the cores (README, Measured), so say so at the start."""
    others = busy_elsewhere()
    if others > 0.5:
        log.warning(
            "other processes keep %.1f of %d CPU cores busy: training shares them and runs several times "
            "slower than alone; run one job per machine",
            others,
            os.cpu_count() or 1,
        )


def resolve_trainer_precision(cfg: DictConfig) -> dict[str, str]:
    """trainer.precision=auto becomes what the hardware runs natively (cream.device); printed at the start
    and recorded in metrics.json and run.json."""
    trainer = cfg.trainer
    value, why = training_precision(trainer.get("precision", "32-true"), trainer.get("accelerator", "auto"))
    with open_dict(cfg):
        trainer.precision = value
    print(f"precision: {value} ({why})", flush=True)
    return {"trainer": value, "why": why}


def checkpoint_selection(cfg: DictConfig, split: str) -> dict[str, Any]:
    """Which metric on which split chooses best-*.ckpt (stated in metrics.json and the checkpoint)."""
    ckpt = (cfg.get("callbacks") or {}).get("model_checkpoint") or {}
    if split == "test":
        log.warning(
            "the validation split is the test split: best-*.ckpt is chosen on test (stated in metrics.json)"
        )
    return {"split": split, "monitor": ckpt.get("monitor"), "mode": ckpt.get("mode")}


@torch.no_grad()
def init_solver_bias(net: nn.Module, depth: float) -> None:
    """Start the linear solver at the training set's median depth instead of 0 m (weights stay MSRA)."""
    net.solver.bias.fill_(depth)
    log.info("solver bias initialised to the median training depth, %.3f m", depth)


def trainer_callbacks(cfg: DictConfig, loggers: list) -> list:
    """The callbacks group, less those the rest of the config switches off.

    `debug=fast callbacks=default`: debug=fast turns off the progress bar and model summary
    (trainer.enable_*=false) and the logger (logger=none); Lightning then refuses a progress-bar callback
    and an LR monitor. The trainer flags and the logger choice win; the other callbacks (checkpoints,
    panels, export) stay.
    """
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelSummary, ProgressBar

    off: list[tuple[type, str]] = [
        (kind, f"trainer.{flag}=false")
        for flag, kind in (("enable_progress_bar", ProgressBar), ("enable_model_summary", ModelSummary))
        if cfg.trainer.get(flag) is False
    ]
    if not loggers:
        off.append((LearningRateMonitor, "no logger"))
    kept = []
    for cb in instantiate_group(cfg, "callbacks"):
        why = next((reason for kind, reason in off if isinstance(cb, kind)), None)
        if why is None:
            kept.append(cb)
        else:
            log.info("callbacks: leaving out %s (%s)", type(cb).__name__, why)
    return kept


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
    finally:
        _finish_wandb(opened)


def _train(cfg: DictConfig, opened: list) -> dict[str, Any]:
    started, cpu_started = time.time(), time.process_time()
    cfg = validate(cfg)
    check_trainer(cfg)  # a GPU trainer on a machine without one: one line before anything is built
    precision = resolve_trainer_precision(cfg)
    out = Path(cfg.paths.output_dir)
    check_teacher_choice(cfg)
    spec = REGIMES[cfg.regime.name]
    cached = bool(cfg.teacher.get("cache")) and (spec.tensor_stage or "distil" in spec.stages)
    if cached:
        check_cacheable(to_dict(cfg.dataset))  # before a head is fitted or a teacher loaded
    teacher, trained_s = teacher_for(cfg)  # first, so a missing teacher stops the run before any work
    if cfg.trainer.get("accelerator") == "cpu":
        warn_if_shared_cpu()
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
            wandb_id=_wandb_id(loggers),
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


def _wandb_id(loggers: list) -> str | None:
    from lightning.pytorch.loggers import WandbLogger

    ids = [lg.experiment.id for lg in loggers if isinstance(lg, WandbLogger)]
    return ids[0] if ids else None


def _finish_wandb(loggers: list) -> None:
    from lightning.pytorch.loggers import WandbLogger

    if any(isinstance(lg, WandbLogger) for lg in loggers):
        import wandb

        wandb.finish()  # a multirun starts a fresh W&B run per job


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
