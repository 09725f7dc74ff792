"""Atomic writes and safe checkpoint loading: nothing is ever half-written or unpickled with code."""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

import torch

from cream.errors import CreamError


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


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write to a temporary file in the same folder, fsync, then rename over the target."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = temp_beside(path)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n").encode())


def atomic_torch_save(obj: Any, path: str | Path) -> Path:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


def safe_load(path: str | Path, what: str = "checkpoint", hint: str = "") -> dict:
    """torch.load with weights_only=True and one-line errors for missing, corrupt or unsafe files."""
    path = Path(path)
    suffix = f"; {hint}" if hint else ""
    if not path.is_file():
        raise CreamError(f"{what} not found: {path}{suffix}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        found = re.search(r"Unsupported global: GLOBAL [\w.]+", str(err))
        if found is None:
            raise CreamError(f"{what} {path} is corrupt ({type(err).__name__}){suffix}") from None
        raise CreamError(
            f"{what} {path} needs arbitrary unpickling ({found.group(0)}), which cream refuses: "
            "only weights load (weights_only=True)"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CreamError(f"{what} {path} is corrupt or not a torch file ({first}){suffix}") from None
    if not isinstance(obj, dict):
        raise CreamError(f"{what} {path} holds a {type(obj).__name__}, expected a dict of tensors")
    return obj
