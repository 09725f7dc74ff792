"""The evaluation task: score a train.py checkpoint on a split, state its protocol, draw its figures.

`python eval.py ckpt=PATH [dataset=NAME] [dataset.KEY=VALUE ...]`. The dataset rule: without `dataset=`, the
checkpoint's own dataset settings are used, with the `dataset.*` keys given on the command line applied on
top; with `dataset=NAME`, conf/dataset/NAME.yaml plus those keys is used instead.
"""

from __future__ import annotations

import functools
import io
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from cream.data import build_datamodule
from cream.data.datamodule import SPLITS
from cream.device import inference_precision
from cream.errors import CreamError
from cream.evaluation import median_scored, score
from cream.figures.eval_panels import diagnose, qualitative
from cream.io import atomic_write_bytes, atomic_write_json, file_hash
from cream.metrics import DepthMetrics, format_metrics
from cream.models.pretrained import source_facts
from cream.regime_table import label
from cream.reporting.rows import Run
from cream.reporting.tables import markdown_table, wandb_log
from cream.reporting.wandb_online import INIT_TIMEOUT_S, check_online
from cream.resolvers import dataset_overrides
from cream.runtime.backends import FRAME_BACKENDS
from cream.runtime.checkpoint import TrainedRun, load_trained, peek, resolve_ckpt
from cream.runtime.predictor import DepthPredictor, predictor_for, torch_predictor
from cream.runtime.teachers import FORMAT as TEACHER_FORMAT
from cream.runtime.teachers import load_any_teacher
from cream.settings.checks import check_values
from cream.settings.composed import validate
from cream.settings.nodes import FrozenNode, to_dict
from cream.settings.scoring import check_positions, eval_settings

log = logging.getLogger(__name__)


# ----- the dataset rule (its command-line part: cream.resolvers.dataset_overrides) --------------------
def resolve_dataset(cfg: DictConfig, run: TrainedRun, overrides: list[str]) -> DictConfig:
    """The dataset config this evaluation uses (see the module docstring), validated by its schema."""
    group, keys = dataset_overrides(overrides)
    if group is not None:  # the composed group already holds the user's keys
        dataset = OmegaConf.create(to_dict(cfg.dataset))
    else:
        dataset = OmegaConf.create(run.config["dataset"])
        for ov in keys:
            sub = ov.key_or_group.removeprefix("dataset.")
            if ov.is_delete():
                parent, _, leaf = sub.rpartition(".")
                node = OmegaConf.select(dataset, parent) if parent else dataset
                if node is not None and leaf in node:
                    del node[leaf]
            else:  # the same merge Hydra applies to a composed config
                OmegaConf.update(dataset, sub, ov.value(), merge=True, force_add=True)
    return validate(OmegaConf.create({"regime": run.config["regime"], "dataset": dataset})).dataset


def _task_overrides(overrides: list[str] | None) -> list[str]:
    if overrides is not None:
        return list(overrides)
    return list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []


# ----- loading -------------------------------------------------------------------------------------------
def load_checkpoint(path: str | Path) -> TrainedRun:
    """load_trained, with the fix named when a published teacher file is passed instead."""
    if peek(str(path)).get("format") == TEACHER_FORMAT:
        raise CreamError(
            f"ckpt {path} is a published teacher file ({TEACHER_FORMAT}), not a train.py checkpoint: pass "
            "the teacher run's checkpoints/best-*.ckpt, or use the file as diagnostics.teacher"
        )
    return load_trained(path)


def split_loader(dataset_cfg: Any, split: str, batch_size: int | None):
    """The DataModule and the loader of one split; only that split is built (a test set may stand alone)."""
    if split not in SPLITS:
        raise CreamError(f"unknown split '{split}' (valid: {', '.join(SPLITS)})")
    changes = {"eval_batch_size": int(batch_size)} if batch_size is not None else {}
    dataset_cfg = FrozenNode({**to_dict(dataset_cfg), **changes})  # the DataModule's settings
    dm = build_datamodule(dataset_cfg)
    try:
        dm.datasets[split] = dm.make_dataset(split)
    except (KeyError, ValueError, FileNotFoundError, IndexError) as err:
        raise CreamError(
            f"dataset '{dataset_cfg.name}' has no {split} split ({err}); check dataset.root or pass split=val"
        ) from None
    if len(dm.datasets[split]) == 0:
        raise CreamError(
            f"dataset '{dataset_cfg.name}' has no {split} split (0 images under {dataset_cfg.root}); "
            "check dataset.root and its split files, or pass split=val"
        )
    return dm, getattr(dm, f"{split}_dataloader")()


# ----- the task ------------------------------------------------------------------------------------------


def backend_predict(run: TrainedRun, backend: str, out: Path, teacher: Any) -> DepthPredictor:
    """backend=<a bench.py backend>: the checkpoint exported and run there (its accuracy, not PyTorch's)."""
    FRAME_BACKENDS.lookup(backend, also=("torch",))  # torch: eval's own path, not this one
    if teacher is not None:
        raise CreamError("diagnostics.teacher reads the penultimate tensors in PyTorch: use backend=torch")
    return predictor_for(run, backend, out, at_own_size=False)


def _npz(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def evaluate(cfg: DictConfig, overrides: list[str] | None = None) -> dict[str, Any]:
    """Score `cfg.ckpt`; writes metrics.json, metrics.md and the figures into cfg.paths.output_dir.

    `overrides` are the command-line overrides for the dataset rule (default: Hydra's, when run by eval.py).
    """
    check_values(cfg)  # batch_size and the dataset.* values given (the dataset used is validated below)
    s = eval_settings(cfg)  # eval's own keys, one line each: before the checkpoint is read
    if s.wandb.enabled:  # W&B online without a key: one line now, not after scoring
        check_online(s.wandb.offline, s.wandb.get("init_timeout", INIT_TIMEOUT_S), "wandb")
    out, device = Path(s.output_dir), s.device
    run = load_checkpoint(resolve_ckpt(s.ckpt, s.log_dir, untrained=False))
    dataset = resolve_dataset(cfg, run, _task_overrides(overrides))
    teacher = load_any_teacher(str(s.diagnostics.teacher), run) if s.diagnostics.teacher else None
    averaging = s.metrics_averaging or run.config.get("metrics_averaging", "image")
    precision = inference_precision(s.precision, device)
    backend = s.backend
    if backend == "torch":
        predictor = torch_predictor(run.net, device, precision, s.channels_last, str(run.path))
    else:  # the exported network on another runtime, image by image, through cream.runtime
        predictor = backend_predict(run, backend, out, teacher)
        precision, device = backend, torch.device("cpu")
    predict = functools.partial(predictor.batch, flip=s.flip_tta)
    dm, loader = split_loader(dataset, s.split, s.batch_size)
    check_positions(s, len(dm.datasets[s.split]))
    median_scaling = s.median_scaling
    metrics = DepthMetrics(**dm.metric_kwargs, averaging=averaging, median_scaling=median_scaling).to(device)
    log.info("scoring %s (%s) on %s/%s in %s", run.path, run.regime, dataset.name, s.split, precision)
    also = None  # a video regime's scores median-scaled too (its depth may have no metric scale)
    if median_scored(run.regime) and not median_scaling:
        also = DepthMetrics(**dm.metric_kwargs, averaging=averaging, median_scaling=True).to(device)
    scored = score(predict, loader, metrics, keep=s.save_predictions, also=also)
    result: dict[str, Any] = {
        **scored["metrics"],
        "regime": run.regime,
        "dataset": dataset.name,
        "seed": run.config.get("seed"),
        "experiment": run.config.get("experiment_name"),
        # recorded by train.py since the checkpoint's validation split is stated; older ones: unknown
        "checkpoint_selection": run.config.get("checkpoint_selection") or {"split": "unknown"},
        "protocol": dm.protocol(
            s.split,
            images=scored["images"],
            averaging=averaging,
            flip_tta=s.flip_tta,
            median_scaling=median_scaling,
        ).to_json()
        | ({"pretrained_source": facts} if (facts := source_facts(run.net)) else {}),
        "checkpoint": {"path": str(run.path), "sha256": file_hash(run.path), "arch": run.arch},
        "precision": precision,
        "backend": backend,
        "device": str(device),
        "seconds": round(scored["seconds"], 3),
        "images_per_s": round(scored["images"] / max(scored["seconds"], 1e-9), 2),
        "dataset_config": to_dict(dataset),
    }
    if also is not None:  # beside the metric scores, never instead of them
        result["median_scaled"] = scored["also"]
    figures: dict[str, Path] = {}
    if s.save_predictions:
        atomic_write_bytes(out / "predictions.npz", _npz(pred=scored["pred"], index=scored["index"]))
        result["predictions"] = str(out / "predictions.npz")
    split_set = dm.datasets[s.split]
    if s.figure_indices:
        figures["qualitative"] = qualitative(
            predict, split_set, list(s.figure_indices), dm.metric_kwargs, out
        )
    if teacher is not None:
        teacher_predict = torch_predictor(teacher[0], device, precision, s.channels_last)
        diag = diagnose(predictor, teacher_predict, split_set, s.diagnostics, dm.metric_kwargs, out)
        result["diagnostics"] = {"teacher": teacher[1], **diag["summary"]}
        figures.update(diag["figures"])
    result["figures"] = {k: str(v) for k, v in figures.items()}
    row = f"{label(run.regime)} ({run.path.name})"
    table = markdown_table([Run.from_result(row, result, out)])
    atomic_write_json(out / "metrics.json", result)
    atomic_write_bytes(out / "metrics.md", table.encode())
    if s.wandb.enabled:
        diag = {f"diagnostics/{k}": v for k, v in (result.get("diagnostics") or {}).items()}
        name = f"eval-{run.regime}-{dataset.name}"
        wandb_log(s.wandb, out, name, "eval", table, figures, {**scored["metrics"], **diag})
    print(f"\n{table}\n{format_metrics(scored['metrics'])}\nwritten to {out}", flush=True)
    return result
