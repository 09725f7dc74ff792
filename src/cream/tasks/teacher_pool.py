"""teacher.pool: a teacher trained once, on its own larger pool of labelled frames, for every student.

The stand-in for a pretrained network (experiment=few_labels): the first student that needs the teacher file
and finds none trains it (regime=teacher on the dataset with `teacher.pool.dataset` merged in, at
`teacher.pool.seed`) into `<teacher file>-run/`, under a lock beside the file; a student that finds the lock
held waits up to `teacher.wait_min` minutes for the file. Its cost is its own run's (metrics.json there),
reported apart by report.py.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

from cream.errors import CreamError
from cream.io import dumps_json
from cream.runs import alive, this_process

log = logging.getLogger(__name__)


def run_folder(checkpoint: str | Path) -> Path:
    """Where the pool teacher's own run writes (its metrics.json, checkpoints)."""
    path = Path(checkpoint)
    return path.with_name(path.stem + "-run")


def pool_config(cfg: DictConfig) -> DictConfig:
    """The student's config turned into the pool teacher's run."""
    pool = cfg.teacher.pool
    overrides = pool.get("dataset") or {}
    if "train_split" in overrides and cfg.dataset.name != "synthetic":
        raise CreamError(
            f"teacher.pool.dataset.train_split names a split of the synthetic world; for dataset="
            f"{cfg.dataset.name} set teacher.pool.dataset to the teacher's labelled frames (e.g. "
            "'teacher.pool.dataset={root: <folder>}'), or name a trained teacher: teacher.checkpoint=<file>"
        )
    t = copy.deepcopy(cfg)
    with open_dict(t):
        t.regime = {
            "name": "teacher",
            "epochs": int(pool.epochs),
            "tensor_epochs": 0,
            "tensor_loss_weight": 1.0,
            "stage1": {},
            "stage2": None,
        }
        t.dataset = OmegaConf.merge(cfg.dataset, overrides)
        t.seed = int(pool.seed)
        t.steps_per_epoch = pool.get("steps_per_epoch")
        t.paths.output_dir = str(run_folder(cfg.teacher.checkpoint))
        t.resume = None
    return t


def _take_lock(lock: Path) -> bool:
    """Create `lock` naming this process; False if a live process holds it (a dead holder's is taken over)."""
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                owner = json.loads(lock.read_text())
            except (OSError, ValueError):
                owner = {}
            if owner and alive(owner) is False:
                log.warning("removing the stale teacher lock %s (process %s is gone)", lock, owner.get("pid"))
                lock.unlink(missing_ok=True)
                continue
            return False
        with os.fdopen(fd, "w") as f:
            f.write(dumps_json(this_process()))
        return True
    return False


def ensure_pool_teacher(cfg: DictConfig, train: Callable[[DictConfig], dict[str, Any]]) -> float:
    """Train the pool teacher if its file is missing (or wait for the process that trains it); returns the
    seconds this process spent training it (0 when it was there or another process trained it)."""
    path = Path(cfg.teacher.checkpoint)
    if path.exists():
        return 0.0
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = path.with_name(path.name + ".training")
    if not _take_lock(lock):
        minutes = float(cfg.teacher.get("wait_min", 0))
        log.info("another process trains the teacher %s (%s): waiting up to %.0f min", path, lock, minutes)
        deadline = time.time() + 60 * minutes
        while not path.exists() and time.time() < deadline:
            time.sleep(5)
        if not path.exists():
            raise CreamError(
                f"the teacher {path} is being trained by another process ({lock}) and did not appear within "
                f"teacher.wait_min={minutes:g} minutes: raise teacher.wait_min, or delete {lock} if that "
                "process is gone"
            )
        return 0.0
    started = time.time()
    try:
        pool = cfg.teacher.pool
        log.info(
            "no teacher at %s: training it once on its pool (%s, %d epochs, seed %d) for every student",
            path,
            dict(pool.get("dataset") or {}),
            int(pool.epochs),
            int(pool.seed),
        )
        train(pool_config(cfg))
    finally:
        lock.unlink(missing_ok=True)
    return round(time.time() - started, 1)
