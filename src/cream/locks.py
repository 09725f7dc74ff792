"""Locks that name their holder, and whether that holder still runs: cream's one lock (resume.lock and the
pool teacher's lock), written whole with an atomic link, never empty. A lock is stale when its holder is gone:
a dead pid on this host (a reused pid told apart by its start time), an empty or unparsable lock past a few
seconds' grace, or another host's lock whose heartbeat stopped (a pid there cannot be asked)."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cream.errors import CreamError
from cream.io import dumps_json

log = logging.getLogger(__name__)
LOCK_GRACE_S = 5.0  # an empty or unparsable lock younger than this may be a holder between create and write


# ------------------------------------------------------------------------------------- who runs what
def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state, start time in clock ticks since boot) of a process, from Linux's /proc; None elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return fields[0], int(fields[19])
    except (OSError, IndexError, ValueError):
        return None


def this_process() -> dict[str, Any]:
    stat = _proc_stat(os.getpid())
    return {"pid": os.getpid(), "host": socket.gethostname(), "proc_start": stat[1] if stat else None}


def alive(proc: dict[str, Any]) -> bool | None:
    """Whether the process a record or lock names still runs: True/False on this host (a reused pid, told
    by its start time, or a zombie is not it), None for another host (it cannot be told from here)."""
    if proc.get("host") != socket.gethostname():
        return None
    pid = proc.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # someone else's process, but alive
    stat = _proc_stat(pid)
    if stat is not None and (stat[0] == "Z" or proc.get("proc_start") not in (None, stat[1])):
        return False
    return True


# -------------------------------------------------------------------------------------------- locks
def read_lock(lock: Path) -> dict[str, Any] | None:
    try:
        owner = json.loads(lock.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}  # unreadable: no live owner can be named, so it is stale
    return owner if isinstance(owner, dict) else {}


@contextlib.contextmanager
def _guard(folder: Path):
    """An exclusive flock on the run folder while a claim is checked and taken (where flock works; the
    lock file itself is created with an atomic link either way)."""
    try:
        import fcntl

        fd = os.open(folder, os.O_RDONLY)
    except (ImportError, OSError):
        yield
        return
    try:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing drops the flock


def holder_gone(lock: Path, owner: dict[str, Any], stale_after_s: float | None = None) -> bool | None:
    """Whether the holder of `lock` (its record `owner`) is gone: a dead pid on this host; an empty or
    unparsable lock older than LOCK_GRACE_S (killed between creating and writing it); with `stale_after_s`,
    a lock not refreshed that long (another host's holder: only its heartbeat can be read). False: it
    lives; None: it cannot be told."""
    try:
        age = time.time() - lock.stat().st_mtime
    except OSError:
        return True  # released meanwhile
    if not owner:
        return age > LOCK_GRACE_S
    state = alive(owner)
    if state is None and stale_after_s is not None:
        return age > stale_after_s
    return None if state is None else not state


def take_lock(
    lock: Path, record: dict[str, Any], stale_after_s: float | None = None
) -> dict[str, Any] | None:
    """Create `lock` holding `record`, atomically (a whole file linked in place: never an empty one); a lock
    whose holder is gone (holder_gone) is taken over with one warning. None when taken, else the record of
    the holder that lives or cannot be told ({} for an unparsable lock still in its grace period).
    OSError: the folder cannot be written."""
    tmp = lock.with_name(f".{lock.name}.{os.getpid()}.{time.time_ns()}")
    tmp.write_text(dumps_json(record, indent=2, sort_keys=True) + "\n")
    try:
        with _guard(lock.parent):
            for _ in range(3):
                try:
                    os.link(tmp, lock)  # atomic, whole file or nothing, and fails if a lock exists
                    return None
                except FileExistsError:
                    pass
                owner = read_lock(lock)
                if owner is None:
                    continue  # released meanwhile: try again
                if not holder_gone(lock, owner, stale_after_s):
                    return owner
                why = f"pid {owner.get('pid')} is gone" if owner else "empty or unreadable (its holder died)"
                log.warning("%s: %s: taking it over", lock, why)
                lock.unlink(missing_ok=True)
            raise CreamError(f"cannot take {lock} (it keeps changing): try again")
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def heartbeat(lock: Path, every_s: float) -> Iterator[None]:
    """While the block runs, refresh `lock`'s modification time every `every_s` (a daemon thread): another
    host, which cannot ask whether the holder lives, reads its age instead (take_lock's stale_after_s)."""
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(every_s):
            with contextlib.suppress(OSError):
                os.utime(lock)

    thread = threading.Thread(target=beat, name=f"heartbeat {lock.name}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def holds(lock: Path) -> bool:
    """Whether `lock` names this process (before it removes it: a lock taken over is the new holder's)."""
    owner, me = read_lock(lock) or {}, this_process()
    return owner.get("pid") == me["pid"] and owner.get("host") == me["host"]
