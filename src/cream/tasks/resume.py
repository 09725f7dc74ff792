"""Run records and `resume=auto`: continue the latest unfinished run of the same experiment.

Every training run writes `run.json` into its folder: the experiment key (experiment name, dataset, regime,
network, seed), its status and its W&B run id. `resume=auto` picks the newest run with the same key; if that
run finished, a fresh run starts. A resumed run writes into a new folder of its own (the old one keeps its
checkpoints) and continues the same W&B run.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from cream.errors import CreamError
from cream.io import atomic_write_json

log = logging.getLogger(__name__)
RUN_FILE = "run.json"


def run_key(cfg: DictConfig) -> dict[str, Any]:
    network = cfg.teacher.name if cfg.regime.name == "teacher" else cfg.model.name
    return {
        "experiment": cfg.experiment_name,
        "dataset": cfg.dataset.name,
        "regime": cfg.regime.name,
        "network": network,
        "seed": int(cfg.seed),
    }


def write_record(out: Path, record: dict[str, Any], **changes: Any) -> dict[str, Any]:
    record = {**record, **changes, "updated": time.time()}
    atomic_write_json(out / RUN_FILE, record)
    return record


def newest_checkpoint(run_dir: Path) -> Path | None:
    ckpts = sorted((run_dir / "checkpoints").glob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    return ckpts[-1] if ckpts else None


def find_resumable(log_root: Path, key: dict[str, Any], exclude: Path) -> tuple[Path, dict] | None:
    """(checkpoint, record) of the newest unfinished run with this key, or None."""
    records = []
    for path in log_root.glob(f"**/{RUN_FILE}"):
        if path.parent.resolve() == exclude.resolve():
            continue
        try:
            rec = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue  # a foreign or damaged file is not a run of ours
        if rec.get("key") == key:
            records.append((rec.get("started", 0.0), path.parent, rec))
    for _, run_dir, rec in sorted(records, key=lambda r: r[0], reverse=True):
        if rec.get("status") == "finished":
            log.info("resume=auto: the latest run of this experiment (%s) finished; starting afresh", run_dir)
            return None
        ckpt = newest_checkpoint(run_dir)
        if ckpt is not None:
            return ckpt, rec
    return None


def resolve_resume(cfg: DictConfig, out: Path) -> tuple[Path | None, dict | None]:
    """The checkpoint to continue from (and the run record it belongs to) for cfg.resume."""
    if cfg.resume in (None, "", "never"):
        return None, None
    if cfg.resume == "auto":
        found = find_resumable(Path(cfg.paths.log_dir) / cfg.task_name, run_key(cfg), out)
        if found is None:
            log.info("resume=auto: no unfinished run of %s; starting afresh", run_key(cfg))
            return None, None
        log.info("resume=auto: continuing %s", found[0])
        return found
    path = Path(cfg.resume)
    if not path.is_file():
        raise CreamError(f"resume checkpoint not found: {path} (use resume=auto or a path to a .ckpt file)")
    return path, None


def describe_network(arch: Any) -> str:
    """`teacher(layers=[1, 1, 1, 1], width=16)` from a recorded arch dict."""
    if not isinstance(arch, dict) or "arch" not in arch:
        return "an unrecorded network"
    args = ", ".join(f"{k}={v}" for k, v in arch.items() if k != "arch" and v is not None)
    return f"{arch['arch']}({args})"


def _shape_difference(recorded: dict[str, Any], expected: dict[str, Any]) -> str | None:
    """The first weight whose name or shape differs, in words; None if every net.* weight fits."""
    ours = {k: tuple(v.shape) for k, v in expected.items() if k.startswith("net.")}
    theirs = {k: tuple(getattr(v, "shape", ())) for k, v in recorded.items() if k.startswith("net.")}
    for key, shape in ours.items():
        if key not in theirs:
            return f"it lacks {key}"
        if theirs[key] != shape:
            size = lambda s: "x".join(map(str, s)) or "scalar"  # noqa: E731
            return f"{key} is {size(theirs[key])} there, {size(shape)} here"
    extra = sorted(set(theirs) - set(ours))
    return f"it has {extra[0]}, which this network lacks" if extra else None


def check_resume_fits(path: Path, module: Any, auto: bool = False) -> None:
    """Before trainer.fit: the checkpoint must be of this regime and network (read weights-only)."""
    from cream.io import safe_load

    expected_arch = (module.hparams.get("config") or {}).get("arch")
    wanted = f"regime {module.regime}, network {describe_network(expected_arch)}"
    fix = (
        "set resume=null to start afresh"
        if auto
        else "use resume=auto, or a checkpoint of this regime and network"
    )
    ckpt = safe_load(path, what="resume checkpoint", hint=fix)
    hp = ckpt.get("hyper_parameters") or {}
    state = ckpt.get("state_dict")
    if not isinstance(state, dict):
        raise CreamError(f"resume checkpoint {path} holds no state_dict (not written by train.py); {fix}")
    recorded_regime = hp.get("regime") or (ckpt.get("cream") or {}).get("regime") or "unknown"
    recorded_arch = (hp.get("config") or {}).get("arch")
    problem = _shape_difference(state, module.state_dict())
    if recorded_regime not in ("unknown", module.regime):
        problem = problem or "another regime"
    elif problem is None and isinstance(recorded_arch, dict) and isinstance(expected_arch, dict):
        if recorded_arch.get("arch") != expected_arch.get("arch"):
            problem = "another network"
    if problem is not None:
        recorded = f"regime {recorded_regime}, network {describe_network(recorded_arch)}"
        raise CreamError(
            f"resume checkpoint {path} holds {recorded}; this run trains {wanted} ({problem}); {fix}"
        )
