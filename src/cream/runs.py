"""Run records and `resume=auto`: continue the latest unfinished run of the same experiment.

Every training run writes `run.json` into its folder: the experiment key (experiment name, dataset, regime,
network, seed), its status (running, finished, or failed with the error's line) and its W&B run id.
`resume=auto` picks the newest run with the same key; if that run finished, a fresh run starts. A resumed run
writes into a new folder of its own (the old one keeps its checkpoints) and continues the same W&B run.

Never two at once: a run that continues another first claims it with `<old run>/resume.lock` (pid, host,
process start time, its own folder), created atomically; a second `resume=auto` that finds the claim held by
a live process, or the old run itself still running, stops with one line. A claim whose process is gone
(SIGKILL) is taken over; the claim is released when the claimant finishes or exits (cream.locks, the pool
teacher's lock too).
"""

from __future__ import annotations

import atexit
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

from cream.errors import CreamError, one_line
from cream.io import atomic_write_json
from cream.locks import alive, holds, take_lock, this_process
from cream.settings.training import TrainSettings

log = logging.getLogger(__name__)
RUN_FILE = "run.json"
LOCK_FILE = "resume.lock"
RANK_VARS = ("RANK", "LOCAL_RANK", "NODE_RANK", "GROUP_RANK", "SLURM_PROCID")
_claims: dict[Path, list[Path]] = {}  # this process's output folder -> the resume.lock files it holds


def write_record(out: Path, record: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """Write run.json (with the writing process, so a live run is never resumed under it); a finished run
    gives up its claims on the run it continued."""
    record = {**record, **changes, "updated": time.time(), "process": this_process()}
    atomic_write_json(out / RUN_FILE, record)
    if record.get("status") == "finished":
        release_claims(out)
    return record


def mark_failed(out: Path, err: BaseException) -> None:
    """run.json "running" (written by this process) becomes "failed" with the error's first line, not a run
    that seems to go on. Never raises: the error itself is what the user must see."""
    path = Path(out) / RUN_FILE
    if not path.is_file():
        return  # it stopped before its record was written
    try:
        record = json.loads(path.read_text())
        if record.get("status") == "running" and (record.get("process") or {}).get("pid") == os.getpid():
            write_record(Path(out), record, status="failed", error=one_line(err)[:500])
    except Exception as failure:  # noqa: BLE001 (a folder that cannot be written keeps its record)
        log.warning("could not mark %s as failed: %s", path, failure)


def is_rank_zero() -> bool:
    """Only global rank 0 claims: the other ranks of a DDP run follow it to the same checkpoint."""
    return all(os.environ.get(var, "0") in ("", "0") for var in RANK_VARS)


# ------------------------------------------------------------------------------------------- claims
def claim(run_dir: Path, out: Path) -> Path:
    """Claim `run_dir` for the run writing to `out`, or one line naming the live process that holds it."""
    lock = run_dir / LOCK_FILE
    me = {**this_process(), "output_dir": str(out), "claimed": time.time()}
    try:
        owner = take_lock(lock, me)
    except OSError as err:
        raise CreamError(
            f"cannot claim run {run_dir} for resume=auto ({err.strerror or err}): make its folder writable, "
            "or start fresh with resume=null"
        ) from None
    if owner is not None:
        here = alive(owner)
        where = "" if here else f" on host {owner.get('host')}"
        gone = "" if here else f" (if that process is gone, delete {lock})"
        raise CreamError(
            f"run {run_dir} is being resumed by pid {owner.get('pid')}{where} "
            f"({owner.get('output_dir')}); wait for it or start fresh with resume=null{gone}"
        )
    if not _claims:
        atexit.register(release_claims)
    _claims.setdefault(Path(out), []).append(lock)
    return lock


def release_claims(out: Path | None = None) -> None:
    """Remove the resume.lock files this process holds (for the run writing to `out`, or all)."""
    for folder in [Path(out)] if out is not None else list(_claims):
        for lock in _claims.pop(folder, []):
            if holds(lock):
                lock.unlink(missing_ok=True)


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


def resolve_resume(s: TrainSettings, out: Path) -> tuple[Path | None, dict | None]:
    """The checkpoint to continue from (and the run record it belongs to) for the run's `resume`."""
    if s.resume in (None, "", "never"):
        return None, None
    if s.resume == "auto":
        found = find_resumable(Path(s.runs_dir), s.key, out)
        if found is None:
            log.info("resume=auto: no unfinished run of %s; starting afresh", s.key)
            return None, None
        run_dir = found[0].parents[1]  # <run>/checkpoints/<name>.ckpt
        if is_rank_zero():
            proc = found[1].get("process") or {}
            if found[1].get("status") == "running" and alive(proc):
                raise CreamError(
                    f"run {run_dir} is still running (pid {proc.get('pid')}): wait for it to finish or "
                    "stop, or start fresh with resume=null"
                )
            claim(run_dir, out)
        log.info("resume=auto: continuing %s", found[0])
        return found
    path = Path(s.resume)
    if not path.is_file():
        raise CreamError(f"resume checkpoint not found: {path} (use resume=auto or a path to a .ckpt file)")
    return path, None
