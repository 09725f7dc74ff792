"""Atomic writes and safe checkpoint loading: nothing is ever half-written or unpickled with code."""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import pickle
import re
import stat
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import torch

from cream.errors import CreamError, cannot_write


def umask() -> int:
    """The process's umask, read without changing it where Linux shows it (/proc/self/status)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore at once
    os.umask(mask)
    return mask


def plain_mode(path: str | Path) -> int:
    """The mode a plain open(path, "w") leaves: an existing file's own, else 0o666 less the umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return 0o666 & ~umask()


def temp_beside(path: Path) -> tuple[int, str]:
    """mkstemp in the target's folder, with the mode the target would get from a plain write (mkstemp's
    0600 would otherwise survive the rename: checkpoints other users and groups could never read)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, plain_mode(path))
    except BaseException:
        os.close(fd)
        Path(tmp).unlink(missing_ok=True)
        raise
    return fd, tmp


@contextmanager
def atomic_file(path: str | Path) -> Iterator[str]:
    """A temporary file beside `path` to write by name; on success it is fsynced and renamed over `path`.

    A failed write (full disk, read-only folder) leaves no partial file and is one CreamError naming the path.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temp_beside(path)
        os.close(fd)
    except OSError as err:
        raise cannot_write(path, err) from err
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise cannot_write(path, err) from err
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """`data` written through atomic_file: the whole file or none of it."""
    with atomic_file(path) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


# ----- reading: regular files only (a FIFO blocks its reader, /dev/zero never ends) ------------------------
KINDS = {
    stat.S_IFIFO: "a FIFO",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a folder",
}


def _kind(mode: int) -> str:
    return KINDS.get(stat.S_IFMT(mode), "not a plain file")


def not_regular(path: str | Path, what: str = "") -> str | None:
    """The one line for a `path` that exists but is no regular file once links are followed (a FIFO, a device,
    a socket, a folder); None for a regular or a missing file (its reader says it is missing)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode):
        return None
    kind = _kind(mode)
    if os.path.islink(path):
        kind += f", through a link to {os.path.realpath(path)}"
    return (
        f"{what}{path} is not a regular file ({kind}): replace it with a regular file (cream never reads a "
        "FIFO or a device: its reader would block or never end)"
    )


def check_regular(path: str | Path, what: str = "") -> Path:
    """`path`, unless it exists and is no regular file: then the one line of not_regular (`what` prefixes
    it, e.g. "dataset.unlabelled="). Call it before a reader that would block (cv2.VideoCapture, h5py)."""
    problem = not_regular(path, what)
    if problem:
        raise CreamError(problem)
    return Path(path)


def open_regular(path: str | Path, what: str = "") -> BinaryIO:
    """`path` opened for reading in binary, only if it is a regular file (checked on the open file itself, so
    nothing swapped in after the check is read: a FIFO opens without blocking here and is refused)."""
    check_regular(path, what)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise CreamError(not_regular(path, what) or f"{what}{path} is not a regular file ({_kind(mode)})")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | Path, what: str = "") -> bytes:
    """The whole of a regular file (see open_regular)."""
    with open_regular(path, what) as f:
        return f.read()


def file_hash(path: str | Path, digits: int = 16) -> str:
    """sha256 of a file (the first `digits` hex digits)."""
    return hash_files([path], digits, names=False)


def hash_files(paths: Iterable[str | Path], digits: int = 16, names: bool = True) -> str:
    """sha256 over several regular files' bytes, read in 1 MiB chunks (names=True: each file's name too)."""
    h = hashlib.sha256()
    for path in paths:
        if names:
            h.update(Path(path).name.encode())
        with open_regular(path) as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()[:digits]


def file_stamps(paths: Iterable[str | Path], root: str | Path | None = None) -> list[tuple[str, int, int]]:
    """(name, size, modification time in ns) of each file, links followed (name: relative to `root` where it
    lies below it; a missing file: size and time -1): a cheap stamp of many files, one stat each, nothing
    read, that changes when a file is replaced, edited, added or removed."""
    base = os.path.abspath(root) if root is not None else None
    out = []
    for path in paths:
        name = os.path.abspath(path)
        if base is not None and name.startswith(base + os.sep):
            name = os.path.relpath(name, base)
        try:
            st = os.stat(path)
        except OSError:
            out.append((name, -1, -1))
            continue
        out.append((name, st.st_size, st.st_mtime_ns))
    return out


def strict_json(obj: Any) -> Any:
    """obj with every NaN and infinity (Python or numpy) as null and numpy scalars as Python numbers: JSON has
    no NaN/Infinity, and strict readers (jq, JavaScript, json.loads with parse_constant) refuse them."""
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict_json(v) for v in obj]
    kind = getattr(getattr(obj, "dtype", None), "kind", None) if getattr(obj, "ndim", None) == 0 else None
    if kind in ("i", "u"):
        return int(obj)
    if kind == "b":
        return bool(obj)
    if isinstance(obj, float) or kind == "f":
        return float(obj) if math.isfinite(float(obj)) else None
    return obj


def dumps_json(obj: Any, **kwargs: Any) -> str:
    """Strict JSON text (see strict_json); what every JSON file cream writes goes through."""
    return json.dumps(strict_json(obj), allow_nan=False, default=str, **kwargs)


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    return atomic_write_bytes(path, (dumps_json(obj, indent=2, sort_keys=True) + "\n").encode())


def atomic_torch_save(obj: Any, path: str | Path) -> Path:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


# How torch words a refused global across versions: "Unsupported global: GLOBAL x.y was not an allowed global"
# (2.4 to 2.12), "Trying to load unsupported GLOBAL x.y whose module x is blocked" (2.13), "Unsupported class
# x.y" (older).
REFUSED_GLOBAL = re.compile(r"unsupported\s+(?:global:?\s+)?(?:GLOBAL|class)\s+([A-Za-z_][\w.]*\w)", re.I)


def refused_global(message: str) -> str | None:
    """The `module.name` a weights-only load refused to unpickle, from torch's error message."""
    found = REFUSED_GLOBAL.search(message)
    return found.group(1) if found else None


def _not_torch(path: Path, err: BaseException) -> str:
    """Why torch.load failed on `path`, in words: empty, text, a zip of something else, or torch's reason."""
    with open(path, "rb") as f:
        head = f.read(64)
    if not head:
        return "the file is empty"
    if head[:1] not in (b"\x80", b"P"):  # torch files are zip archives, legacy ones start with a pickle PROTO
        return f"it starts with {head[:16]!r}"
    text = str(err).strip()
    detail = text.splitlines()[-1] if text else ""
    if "WeightsUnpickler error:" in text:
        detail = text.split("WeightsUnpickler error:", 1)[1].strip().splitlines()[0]
    detail = re.sub(r"^\[enforce fail at [^\]]*\][\s.]*", "", detail).split(". ")[0]
    if head.startswith(b"PK\x03\x04"):
        return f"a zip archive: {detail}"
    return f"{type(err).__name__}: {detail}" if detail else type(err).__name__


def safe_load(path: str | Path, what: str = "checkpoint", hint: str = "") -> dict:
    """torch.load with weights_only=True and one-line errors for missing, corrupt, foreign or unsafe files.

    Nothing in the file is ever run: an object that would need unpickling code is refused and named
    (`posix.system`, `mymodule.MyClass`).
    """
    path = Path(path)
    suffix = f"; {hint}" if hint else ""
    check_regular(path, f"{what} ")
    if not path.is_file():
        raise CreamError(f"{what} not found: {path}{suffix}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a crafted or foreign file may fail anywhere in the unpickler (KeyError, ...)
        name = refused_global(str(err)) if isinstance(err, pickle.UnpicklingError) else None
        if name is not None:
            raise CreamError(
                f"{what} {path} needs arbitrary unpickling (Unsupported global: GLOBAL {name}), which cream "
                "refuses: only weights load (weights_only=True)"
            ) from None
        try:
            reason = _not_torch(path, err)
        except OSError as read_err:
            reason = f"cannot be read: {read_err.strerror or read_err}"
        raise CreamError(f"{what} {path} is corrupt or not a torch file ({reason}){suffix}") from None
    if not isinstance(obj, dict):
        raise CreamError(f"{what} {path} holds a {type(obj).__name__}, expected a dict of tensors{suffix}")
    return obj
