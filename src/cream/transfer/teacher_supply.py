"""Where a student's teacher comes from: a published file, a head fitted first on a pretrained source, or
teacher.pool, a teacher trained once, on its own larger pool of labelled frames, for every student.

teacher.pool is the stand-in for a pretrained network (experiment=few_labels): the first student that needs
the teacher file and finds none trains it (regime=teacher on the dataset with `teacher.pool.dataset` merged
in, at `teacher.pool.seed`) into `<teacher file>-run/`, under a lock beside the file; a student that finds
the lock held waits up to `teacher.wait_min` minutes for the file, and takes the lock over (and trains the
teacher) as soon as its holder is gone (cream.locks.take_lock). Its cost is its own run's (metrics.json
there), reported apart by report.py.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from torch import nn

from cream.errors import CreamError, cannot_write
from cream.io import file_hash
from cream.locks import heartbeat, holds, read_lock, take_lock, this_process
from cream.models import PRETRAINED_ARCHS
from cream.models.pretrained import source_of
from cream.regime_table import REGIMES
from cream.runtime.teachers import load_teacher, make_hint, pool_hint
from cream.settings.checks import check_writable, require_number
from cream.settings.nodes import to_dict
from cream.settings.training import TeacherRun, TeacherSettings, arch_of
from cream.transfer.teacher_cache import check_cacheable

log = logging.getLogger(__name__)
POLL_S = 5.0  # a waiting student looks for the teacher file, and at its lock's holder, this often
LOCK_HEARTBEAT_S = 60.0  # the process training the pool teacher refreshes its lock this often
LOCK_STALE_S = 600.0  # another host's lock unrefreshed this long: its holder is gone (clock skew allowed)


def run_folder(checkpoint: str | Path) -> Path:
    """Where the pool teacher's own run writes (its metrics.json, checkpoints)."""
    path = Path(checkpoint)
    return path.with_name(path.stem + "-run")


def pool_run(t: TeacherSettings) -> TeacherRun:
    """The student's run turned into the pool teacher's."""
    pool = t.pool
    overrides = to_dict(pool.get("dataset")) or {}
    if "train_split" in overrides and t.dataset != "synthetic":
        raise CreamError(
            f"teacher.pool.dataset.train_split names a split of the synthetic world; for dataset="
            f"{t.dataset} set teacher.pool.dataset to the teacher's labelled frames (e.g. "
            "'teacher.pool.dataset={root: <folder>}'), or name a trained teacher: teacher.checkpoint=<file>"
        )
    regime = {"name": "teacher", "epochs": int(pool.epochs), "tensor_epochs": 0, "tensor_loss_weight": 1.0}
    return TeacherRun(
        regime={**regime, "stage1": {}, "stage2": None},
        output_dir=str(run_folder(t.checkpoint)),
        dataset=overrides,
        top={"seed": int(pool.seed), "steps_per_epoch": pool.get("steps_per_epoch")},
    )


def _take_lock(lock: Path) -> bool:
    """Take `lock` naming this process; False while its holder lives. A gone holder's lock is taken over:
    a dead pid on this host, an empty or unparsable lock past its few seconds of grace, or another host's
    lock whose heartbeat stopped LOCK_STALE_S ago (a pid on another host cannot be asked)."""
    try:
        return take_lock(lock, this_process(), stale_after_s=LOCK_STALE_S) is None
    except OSError as err:
        raise cannot_write(lock, err, "set paths.teacher_dir=<a writable folder>") from err


def _wait_for_holder(path: Path, lock: Path, minutes: float) -> bool:
    """Wait up to `minutes` for the process holding `lock` to publish `path`, checking at every poll that it
    still lives: True when the file appeared, False when its holder went away and this process took the
    lock over (it then trains the teacher itself)."""
    log.info("another process trains the teacher %s (%s): waiting up to %.0f min", path, lock, minutes)
    deadline = time.time() + 60 * minutes
    while time.time() < deadline:
        time.sleep(min(POLL_S, max(0.0, deadline - time.time())))
        if path.exists():
            return True
        if _take_lock(lock):
            return False
    if path.exists():
        return True
    owner = read_lock(lock) or {}
    raise CreamError(
        f"the teacher {path} is being trained by another process (pid {owner.get('pid')} on "
        f"{owner.get('host')}, {lock}) and did not appear within teacher.wait_min={minutes:g} minutes: "
        f"raise teacher.wait_min, or delete {lock} if that process is gone"
    )


def ensure_pool_teacher(t: TeacherSettings, train: Callable[[TeacherRun], Any]) -> float:
    """Train the pool teacher if its file is missing (or wait for the process that trains it, or take over
    from one that died); returns the seconds this process spent training it (0 when it was there or another
    process trained it)."""
    path = Path(t.checkpoint)
    if path.exists():
        return 0.0
    check_writable(path.parent, "paths.teacher_dir")  # before a teacher trains for nothing
    lock = path.with_name(path.name + ".training")
    if not _take_lock(lock) and _wait_for_holder(path, lock, wait_minutes(t)):
        return 0.0
    started = time.time()
    try:
        if path.exists():  # published, and its lock released, since the first look
            return 0.0
        pool = t.pool
        log.info(
            "no teacher at %s: training it once on its pool (%s, %d epochs, seed %d) for every student",
            path,
            to_dict(pool.get("dataset")) or {},
            int(pool.epochs),
            int(pool.seed),
        )
        with heartbeat(lock, LOCK_HEARTBEAT_S):
            train(pool_run(t))
    finally:
        if holds(lock):  # a lock taken over meanwhile is its new holder's
            lock.unlink(missing_ok=True)
    return round(time.time() - started, 1)


def check_teacher_supply(t: TeacherSettings, cached: bool, dataset: Any) -> None:
    """Before a teacher is trained, fitted or loaded: the teacher group's choice, a cacheable dataset where
    the teacher's tensors are cached (`cached`), and the teacher folders writable."""
    check_teacher_choice(t)
    if cached:
        check_cacheable(to_dict(dataset))
    check_teacher_dirs(t, cached)  # before a teacher trains only to find it cannot be published


def check_teacher_dirs(t: TeacherSettings, cached: bool) -> None:
    """The folders this run writes teacher files into can be written, before anything trains: where a
    teacher regime publishes its file, and the teacher cache (a pool teacher's: ensure_pool_teacher)."""
    if REGIMES[t.regime].is_teacher:
        check_writable(Path(t.checkpoint).parent, "paths.teacher_dir")
    if cached:
        check_writable(Path(t.teacher_dir) / "cache", "paths.teacher_dir")


def wait_minutes(t: TeacherSettings) -> float:
    """teacher.wait_min, a finite number >= 0 (checked first by cream.settings.checks; float() read 'abc')."""
    return require_number(t.wait_min, "teacher.wait_min", ge=0, hint="0: do not wait")


def teacher_for(t: TeacherSettings, train: Callable[[TeacherRun], Any]) -> tuple[nn.Module | None, float]:
    """The frozen teacher a regime reads, and the seconds spent training it here (teacher.pool); a
    pretrained teacher's head is fitted first where it is missing (by `train`, train.py's task, handed in:
    this package sits below the tasks)."""
    if not REGIMES[t.regime].needs_teacher:
        return None, 0.0
    given = (("experiment_name", t.experiment, "default"), ("seed", t.seed, 42))
    extra = "".join(f" {k}={v}" for k, v, default in given if v != default)
    pretrained = t.arch in PRETRAINED_ARCHS
    if pretrained:
        key = "path" if t.arch == "hf" else "target"
        extra += f" teacher.{key}={t.node[key]}"
    regime = "teacher_head" if pretrained else "teacher"
    hint = make_hint(t.dataset, t.name, extra, regime)
    if t.pool and not pretrained:  # the first student that finds no file trains it
        hint = pool_hint(t.checkpoint)
    path = Path(t.checkpoint)
    trained_s = ensure_pool_teacher(t, train) if t.pool and not pretrained else 0.0
    wait_for_file(path, wait_minutes(t))
    if not path.exists() and pretrained:
        fit_head(t, train)
    return load_teacher(path, hint=hint, expect=teacher_expect(t), arch=arch_of(t.node)), trained_s


def check_teacher_choice(t: TeacherSettings) -> None:
    """regime=teacher trains cream's own teacher, teacher_head a pretrained one's head (the teacher group's
    required keys: cream.settings.training.teacher_settings)."""
    pretrained = t.arch in PRETRAINED_ARCHS
    if t.regime == "teacher" and pretrained:
        raise CreamError(
            f"teacher={t.name} is pretrained: fit its head with regime=teacher_head "
            "(regime=teacher trains cream's own teacher, teacher=small or resnet50)"
        )
    if t.regime == "teacher_head" and not pretrained:
        raise CreamError(
            "regime=teacher_head fits the head of a pretrained teacher: add teacher=hf teacher.path=<folder> "
            "or teacher=module teacher.target=<class> (regime=teacher trains cream's own teacher)"
        )


def fit_head(t: TeacherSettings, train: Callable[[TeacherRun], Any]) -> None:
    """regime=teacher_head for teacher.head_epochs in <run>/teacher_head, before the student that needs it."""
    regime = {"name": "teacher_head", "epochs": int(t.head_epochs), "tensor_epochs": 0}
    head = TeacherRun(
        regime={**regime, "tensor_loss_weight": 1.0, "stage1": {}},
        output_dir=str(Path(t.output_dir) / "teacher_head"),
    )
    log.info("no fitted head at %s: fitting it first (%d epochs)", t.checkpoint, t.head_epochs)
    train(head)


def teacher_expect(t: TeacherSettings) -> dict[str, Any]:
    """What a teacher file records about its training data (and a fitted head about its pretrained source),
    and must share with its students."""
    out = {"dataset": t.dataset, "height": t.height, "width": t.width}
    source = source_of(t.node)
    return {**out, "source": source} if source else out


def teacher_record(t: TeacherSettings) -> dict[str, str]:
    """The teacher file a student used: path and sha256 (metrics.json, run.json)."""
    return {"path": str(t.checkpoint), "sha256": file_hash(t.checkpoint, digits=64)}


def wait_for_file(path: Path, minutes: float, poll_s: float = 30.0) -> None:
    """In a sweep where the teacher trains beside its students, wait for its weights to be published."""
    deadline = time.time() + 60 * minutes
    if not path.exists() and minutes > 0:
        log.info("waiting up to %.0f min for the teacher file %s", minutes, path)
    while not path.exists() and time.time() < deadline:
        time.sleep(min(poll_s, max(0.0, deadline - time.time())))
