"""Atomic writes and safe checkpoint loading: nothing is ever half-written or unpickled with code."""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import tempfile
from pathlib import Path
from typing import Any

import torch

from cream.errors import CreamError, cannot_write


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write to a temporary file in the same folder, fsync, then rename over the target.

    A failed write (full disk, read-only folder) leaves no partial file and is one CreamError naming the path.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise cannot_write(path, err) from err
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise cannot_write(path, err) from err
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
