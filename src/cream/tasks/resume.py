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
