"""The ONNX files cream exports once and opens again: DepthPredictor's work_dir/onnx (predict.py's, eval.py's,
bench.py's and slam.py's output folders). A file is reused only when its sidecar records this network's
export key (cream.export.onnx_export.export_key: the weights, the checkpoint file, the settings) and the
file's own sha256; anything else (no sidecar, another checkpoint or other settings, changed bytes, a planted
file) is exported again, atomically, with one warning naming the file and why."""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

from torch import nn

from cream.errors import CreamError
from cream.export.onnx_export import ExportInfo, export_key, export_student, sidecar_file, weights_sha256
from cream.io import read_regular

log = logging.getLogger(__name__)
SIDECAR_MAX_BYTES = 1 << 20  # cream's sidecars hold a few KB: a larger one is not cream's


def _short(value: Any) -> str:
    """A recorded value for the warning line: escaped (one line), hashes cut to 12 hex digits."""
    text = repr(value)[1:-1] if isinstance(value, str) else repr(value)
    return text if len(text) <= 20 else f"{text[:12]}..."


def _mismatch(found: dict, key: dict[str, Any]) -> str:
    changed = [k for k in key if found.get(k) != key[k]] or sorted(set(found) - set(key))
    source = {"weights_sha256", "checkpoint_sha256"} & set(changed)
    detail = "; ".join(f"{k} {_short(found.get(k))}, now {_short(key.get(k))}" for k in changed)
    return f"was exported from {'another checkpoint' if source else 'other settings'} ({detail})"


def recorded_bytes(path: Path, key: dict[str, Any]) -> tuple[bytes | None, str]:
    """(the file's bytes, "") when `path` is what its sidecar records for `key`, else (None, why not); why is
    "" where there is no file at all. The ONNX file is read only once its sidecar matches."""
    if not path.exists() and not path.is_symlink():
        return None, ""
    if path.is_symlink() or not path.is_file():
        return None, "is not a regular file cream wrote"
    side = sidecar_file(path)
    if side.is_symlink() or not side.is_file():
        return None, f"has no sidecar {side.name} recording its checkpoint"
    try:
        if side.stat().st_size > SIDECAR_MAX_BYTES:
            raise ValueError("too large")
        meta = json.loads(read_regular(side).decode())
    except (OSError, CreamError, ValueError, RecursionError) as err:  # UnicodeDecodeError is a ValueError
        return None, f"has an unreadable sidecar {side.name} ({type(err).__name__}: {_short(str(err))})"
    if not isinstance(meta, dict) or not isinstance(meta.get("export_key"), dict):
        return None, f"has a sidecar {side.name} without an export key (an older cream's, or not cream's)"
    if meta["export_key"] != key:
        return None, _mismatch(meta["export_key"], key)
    try:
        data = read_regular(path)
    except (OSError, CreamError) as err:
        return None, f"cannot be read ({_short(str(err))})"
    if hashlib.sha256(data).hexdigest() != meta.get("onnx_sha256"):
        return None, f"is not the file its sidecar {side.name} records (its sha256 differs)"
    return data, ""


def exported_onnx(
    net: nn.Module,
    height: int,
    width: int,
    path: Path,
    opset: int,
    info: ExportInfo,
    graph: str,
    parity_tol: float | None = 1e-4,
    weights: str | None = None,
) -> bytes:
    """The bytes of `path`, the ONNX export of `net` (weights: its weights_sha256, if known) at height x width
    for `graph`: the file as it is where its sidecar records this key and its sha256, else exported again.
    The bytes returned are the ones checked: open them, not the path, so a file changed since is never run."""
    weights = weights or weights_sha256(net)
    key = export_key(weights, height, width, opset, graph, False, info)
    data, why = recorded_bytes(path, key)
    if data is not None:
        return data
    if why:
        log.warning("%s %s: exporting again", path, why)
    export_student(net, height, width, path, opset, info, parity_tol=parity_tol, graph=graph, weights=weights)
    data, why = recorded_bytes(path, key)
    if data is None:
        raise CreamError(
            f"{path} changed while cream exported it ({why}): is another run writing {path.parent}? "
            "Give each run its own output folder"
        )
    return data
