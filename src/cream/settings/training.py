"""train.py's settings: the composed config checked and turned, once, into one frozen object the run reads.

train_settings(cfg) is the training task's first line: it types and checks every node (composed.validate),
the trainer against this machine, and resolves trainer.precision=auto (printed, and recorded in
metrics.json, run.json and the checkpoint's config). Below the task, the regime's module, its trainer and
its DataModule are built from these values.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

from cream.device import training_precision
from cream.errors import CreamError
from cream.regime_table import REGIMES, EpochFrames, RegimeSpec
from cream.settings.checks import check_trainer
from cream.settings.composed import stage_optims, validate
from cream.settings.nodes import FrozenNode, frozen, missing_keys, to_dict
from cream.settings.video_keys import VideoSettings, check_video

TEACHER_ONLY_KEYS = ("name", "checkpoint", "wait_min", "head_epochs", "cache", "pool")  # not arch kwargs


def arch_of(node: Any) -> dict[str, Any]:
    """The constructor arguments of a model or teacher config node (what a teacher file records)."""
    return {k: v for k, v in to_dict(node).items() if k not in TEACHER_ONLY_KEYS}


def trainer_precision(trainer: Mapping[str, Any]) -> dict[str, str]:
    """trainer.precision=auto becomes what the hardware runs natively (cream.device); printed at the start."""
    value, why = training_precision(trainer.get("precision", "32-true"), trainer.get("accelerator", "auto"))
    print(f"precision: {value} ({why})", flush=True)
    return {"trainer": value, "why": why}


@dataclass(frozen=True, kw_only=True)
class TeacherSettings:
    """The teacher group, and what the teacher supply (cream.transfer.teacher_supply) reads of the run."""

    name: str | None
    arch: str | None
    checkpoint: str | None
    node: dict[str, Any]  # the teacher group, plain: its arch keywords (arch_of) and pretrained source
    wait_min: Any  # checked (teacher.wait_min >= 0) where it is read
    head_epochs: Any
    pool: FrozenNode | None  # teacher.pool: a teacher trained once on its own pool of frames
    regime: str | None
    dataset: str | None
    height: int | None
    width: int | None
    experiment: str
    seed: int
    output_dir: str | None
    teacher_dir: str | None


@dataclass(frozen=True, kw_only=True)
class TeacherRun:
    """A teacher trained inside a student's job (the pool teacher, a pretrained teacher's fitted head): how
    its run differs from the student's config (cream.tasks.train turns it into that run's config)."""

    regime: dict[str, Any]  # the whole regime node
    output_dir: str
    dataset: dict[str, Any] | None = None  # merged into the dataset node (teacher.pool.dataset)
    top: dict[str, Any] = field(default_factory=dict)  # top-level keys set (seed, steps_per_epoch)


def teacher_settings(cfg: DictConfig) -> TeacherSettings:
    """The teacher supply's settings (each key read where the config has it); a teacher group key left at
    ??? is one line naming it, before anything that interpolates it is read."""
    teacher, dataset, paths = cfg.get("teacher") or {}, cfg.get("dataset") or {}, cfg.get("paths") or {}
    unset = missing_keys(teacher, "teacher.") if isinstance(teacher, DictConfig) else []
    if unset:
        name = teacher.get("name")
        raise CreamError(
            f"teacher={name} needs {', '.join(f'{k}=<...>' for k in unset)} "
            f"(conf/teacher/{name}.yaml leaves {'it' if len(unset) == 1 else 'them'} unset)"
        )
    pool = teacher.get("pool")
    return TeacherSettings(
        name=teacher.get("name"),
        arch=teacher.get("arch"),
        checkpoint=str(teacher.checkpoint) if teacher.get("checkpoint") is not None else None,
        node=dict(to_dict(teacher) or {}),
        wait_min=teacher.get("wait_min", 0),
        head_epochs=teacher.get("head_epochs"),
        pool=frozen(pool) if pool else None,
        regime=(cfg.get("regime") or {}).get("name"),
        dataset=dataset.get("name"),
        height=int(dataset.height) if dataset.get("height") is not None else None,
        width=int(dataset.width) if dataset.get("width") is not None else None,
        experiment=cfg.get("experiment_name", "default"),
        seed=int(cfg.get("seed", 42)),
        output_dir=paths.get("output_dir"),
        teacher_dir=paths.get("teacher_dir"),
    )


def teacher_run_config(cfg: DictConfig, run: TeacherRun) -> DictConfig:
    """The config of a teacher's run inside a student's job: a new config (the student's is not changed)."""
    t = copy.deepcopy(cfg)
    with open_dict(t):
        t.regime = run.regime
        if run.dataset is not None:
            t.dataset = OmegaConf.merge(cfg.dataset, run.dataset)
        for key, value in run.top.items():
            t[key] = value
        t.paths.output_dir = run.output_dir
        t.resume = None
    return t


@dataclass(frozen=True, kw_only=True)
class TrainSettings:
    """What one training run is: its regime, network, loss, optimiser, trainer and recording choices."""

    regime: str
    epochs: int  # the depth (or distillation) stage's
    tensor_epochs: int
    tensor_loss_weight: float
    distil_weight: float
    distil_align: str
    stage_optims: tuple[dict[str, Any], ...]
    network: dict[str, Any]  # the trained network's arch (model, or teacher for a teacher regime)
    model_name: str
    loss_name: str
    loss_kwargs: dict[str, Any]
    optim: dict[str, Any]
    trainer: dict[str, Any]  # Lightning's keywords, precision resolved
    precision: dict[str, str]  # {"trainer": value, "why": reason}
    callbacks: dict[str, Any]
    logger: dict[str, Any]
    seed: int
    steps_per_epoch: int | None
    channels_last: bool
    averaging: str  # metrics_averaging
    solver_bias_init: str | None
    test_after_fit: bool
    experiment: str
    output_dir: str
    teacher_dir: str
    cache_teacher: bool  # teacher.cache, for a regime with a tensor or distillation stage
    resume: str | None  # null/never, auto, or a checkpoint
    runs_dir: str  # where resume=auto looks for this experiment's runs (paths.log_dir/task_name)
    key: dict[str, Any]  # the experiment a run.json names: experiment, dataset, regime, network, seed
    teacher: TeacherSettings
    dataset: FrozenNode = field(repr=False)  # the typed dataset node, frozen (the DataModule's settings)
    run_config: dict[str, Any] = field(repr=False, default_factory=dict)  # the whole config, plain
    video: VideoSettings | None = None  # regime.video (video and video_kd)

    @property
    def spec(self) -> RegimeSpec:
        return REGIMES[self.regime]

    @property
    def epoch_frames(self) -> EpochFrames:
        return EpochFrames(self.regime, self.epochs, self.tensor_epochs)


def train_settings(cfg: DictConfig) -> TrainSettings:
    """Check the composed config (one line per mistake) and freeze what the run reads."""
    cfg = validate(cfg)
    check_trainer(cfg)  # a GPU trainer on a machine without one: one line before anything is built
    precision = trainer_precision(cfg.trainer)
    trainer = {**to_dict(cfg.trainer), "precision": precision["trainer"]}
    spec, regime = REGIMES[cfg.regime.name], cfg.regime
    loss = to_dict(cfg.loss)
    return TrainSettings(
        regime=regime.name,
        epochs=int(regime.epochs),
        tensor_epochs=int(regime.tensor_epochs),
        tensor_loss_weight=regime.tensor_loss_weight,
        distil_weight=regime.distil_weight,
        distil_align=regime.distil_align,
        stage_optims=tuple(stage_optims(regime)),
        network=arch_of(cfg[spec.network]),
        model_name=cfg.model.name,
        loss_name=cfg.loss.name,
        loss_kwargs={k: v for k, v in loss.items() if k != "name"},
        optim=to_dict(cfg.optim),
        trainer=trainer,
        precision=precision,
        callbacks=to_dict(cfg.get("callbacks")) or {},
        logger=to_dict(cfg.get("logger")) or {},
        seed=int(cfg.seed),
        steps_per_epoch=cfg.get("steps_per_epoch"),
        channels_last=cfg.channels_last,
        averaging=cfg.metrics_averaging,
        solver_bias_init=cfg.solver_bias_init,
        test_after_fit=bool(cfg.test_after_fit),
        experiment=cfg.experiment_name,
        output_dir=str(cfg.paths.output_dir),
        teacher_dir=str(cfg.paths.teacher_dir),
        cache_teacher=bool(cfg.teacher.get("cache")) and (spec.tensor_stage or spec.reads_teacher_depth),
        resume=cfg.resume,
        runs_dir=str(Path(cfg.paths.log_dir) / cfg.task_name),
        key={
            "experiment": cfg.experiment_name,
            "dataset": cfg.dataset.name,
            "regime": regime.name,
            "network": cfg[spec.network].name,
            "seed": int(cfg.seed),
        },
        teacher=teacher_settings(cfg),
        dataset=frozen(cfg.dataset),
        run_config={**to_dict(cfg), "trainer": trainer},
        video=check_video(regime, cfg.dataset),
    )
