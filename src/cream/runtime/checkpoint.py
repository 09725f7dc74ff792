"""Reading cream's own checkpoints back: the network, its architecture and the run config that trained it.

`ckpt` means the same in every command: a path, `latest` (the best checkpoint of the newest train.py run
under logs/train) or null (an untrained Student, where a command can use one): resolve_ckpt.

Every file is untrusted: it loads weights only (safe_load) and its header is checked here, in one place, so a
text file, a foreign checkpoint or a crafted dict stops with one line naming the file and what is wrong.
Nothing read from a checkpoint or teacher file is ever instantiated: the network is built from ARCHS by name.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from cream.errors import CreamError
from cream.export.onnx_export import ExportInfo
from cream.io import atomic_torch_save, file_hash, safe_load
from cream.metrics import AVERAGING
from cream.models import STUDENT_ARCHS, Student, build_network
from cream.regime_table import is_teacher
from cream.settings.ranges import check_caps

NOT_CREAM = "was not written by cream's train.py"
NET_PREFIX = "net."  # the network's weights inside a train.py checkpoint (DepthModule.net)


@dataclass(kw_only=True)
class TrainedRun:
    net: nn.Module  # eval mode, on the CPU
    regime: str  # teacher, r, t, tr, t_tr
    arch: dict[str, Any]  # build_network() arguments
    config: dict[str, Any]  # the resolved run config (dataset, model, teacher, regime, loss, ...)
    path: Path


def _kind(value: Any) -> str:
    return type(value).__name__


def _dict(value: Any) -> dict:
    return value if isinstance(value, dict) else {}


def check_state_dict(state: Any, path: str | Path, what: str = "checkpoint", key: str = "state_dict") -> dict:
    """`state` if it is a dict of parameter names to tensors; else a CreamError naming the file."""
    if not isinstance(state, dict):
        raise CreamError(f"{what} {path}: {key} is a {_kind(state)}, expected a dict of tensors")
    for name, value in state.items():
        if not isinstance(name, str):
            raise CreamError(f"{what} {path}: {key} has a {_kind(name)} key {name!r}, expected names")
        if not isinstance(value, torch.Tensor):
            raise CreamError(f"{what} {path}: {key}[{name!r}] is a {_kind(value)}, expected a tensor")
    return state


def check_arch(arch: Any, path: str | Path, what: str = "checkpoint", key: str = "arch") -> dict[str, Any]:
    """`arch` if it is a build_network() dict like {'arch': 'student', ...}; else a CreamError."""
    if not isinstance(arch, dict):
        raise CreamError(
            f"{what} {path}: {key} is a {_kind(arch)}, expected a dict like {{'arch': 'student'}}"
        )
    if not isinstance(arch.get("arch"), str) or not all(isinstance(k, str) for k in arch):
        raise CreamError(f"{what} {path}: {key} {arch!r} names no network ('arch': 'student' or 'teacher')")
    return dict(arch)


# arch -> (its key naming a pretrained source's weights file, the builder's key for what the file holds, the
# file in the messages): cream's teacher's torchvision ResNet, a module teacher's state_dict
FOREIGN_WEIGHTS = {
    "teacher": ("encoder_weights", "encoder_state", "encoder weights file"),
    "module": ("weights", "weights_state", "teacher.weights"),
}


def build_from_files(arch: dict[str, Any]) -> nn.Module:
    """build_network(arch), with the pretrained-source weights file that arch names read here, weights only
    (each file once; the arch dict, as recorded, keeps its path)."""
    kwargs = dict(arch)
    key, into, what = FOREIGN_WEIGHTS.get(kwargs.get("arch"), (None, None, None))
    if key and kwargs.get(key) is not None:
        kwargs[into] = safe_load(kwargs[key], what=what)
    return build_network(kwargs)


def build_checked(arch: dict[str, Any], path: str | Path, what: str = "checkpoint") -> nn.Module:
    """build_from_files(arch), with a bad architecture reported as one line naming the file."""
    try:
        return build_from_files(arch)
    except (CreamError, TypeError, ValueError, RuntimeError, IndexError, KeyError) as err:
        first = (str(err).strip().splitlines() or [_kind(err)])[0]
        raise CreamError(f"{what} {path}: architecture {arch} does not build ({first})") from None


def read_header(ckpt: dict, path: str | Path) -> tuple[str, dict[str, Any], dict[str, Any], dict]:
    """(regime, arch, run config, state_dict) of a train.py checkpoint, each checked; CreamError otherwise."""
    hp = ckpt.get("hyper_parameters")
    if "state_dict" not in ckpt or hp is None:
        raise CreamError(f"checkpoint {path} {NOT_CREAM} (no run config inside)")
    if not isinstance(hp, dict):
        raise CreamError(
            f"checkpoint {path}: hyper_parameters is a {_kind(hp)}, expected a dict ({NOT_CREAM}?)"
        )
    config = hp.get("config")
    if not isinstance(config, dict):
        raise CreamError(f"checkpoint {path}: hyper_parameters.config is a {_kind(config)}, expected a dict")
    if "arch" not in config:
        raise CreamError(f"checkpoint {path} {NOT_CREAM} (no run config inside)")
    arch = check_arch(config["arch"], path, key="config.arch")
    for key in ("dataset", "regime"):
        if not isinstance(config.get(key), dict):
            raise CreamError(
                f"checkpoint {path}: config.{key} is a {_kind(config.get(key))}, expected a dict"
            )
    check_recorded_caps(config["dataset"], path)
    teacher = config.get("teacher")
    if not isinstance(teacher, dict | None) or not isinstance(_dict(teacher).get("checkpoint"), str | None):
        raise CreamError(f"checkpoint {path}: config.teacher {teacher!r} is not a teacher config")
    if config.get("metrics_averaging") not in (None, *AVERAGING):
        raise CreamError(
            f"checkpoint {path}: config.metrics_averaging {config['metrics_averaging']!r} is not one of "
            f"{', '.join(AVERAGING)}"
        )
    regime = hp.get("regime", "?")
    if not isinstance(regime, str):
        raise CreamError(f"checkpoint {path}: hyper_parameters.regime is a {_kind(regime)}, expected a name")
    return regime, arch, config, check_state_dict(ckpt["state_dict"], path)


def check_recorded_caps(dataset: dict, path: str | Path) -> None:
    """The depth caps a checkpoint records (config.dataset.min_depth, max_depth): they clip every depth it
    predicts and mask every pixel it is scored on, so NaN or inf would give empty metrics, not an error."""
    try:
        check_caps(dataset.get("min_depth"), dataset.get("max_depth"), "config.dataset", examples=False)
    except CreamError as err:
        raise CreamError(f"checkpoint {path}: {err}; retrain it, or pass another checkpoint") from None


def load_trained(path: str | Path) -> TrainedRun:
    """Load a Lightning checkpoint written by `python train.py` (weights only, never code)."""
    path = Path(path)
    ckpt = safe_load(path, what="checkpoint", hint="pass ckpt=<run>/checkpoints/best-*.ckpt or last.ckpt")
    regime, arch, config, state_dict = read_header(ckpt, path)
    state = {k.removeprefix(NET_PREFIX): v for k, v in state_dict.items() if k.startswith(NET_PREFIX)}
    net = build_checked(arch, path)
    try:
        net.load_state_dict(state)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise CreamError(f"checkpoint {path} does not fit architecture {arch}: {first}") from None
    return TrainedRun(net=net.eval(), regime=regime, arch=arch, config=config, path=path)


def find_latest_checkpoint(log_dir: str | Path) -> Path:
    """The best checkpoint of the newest train.py run under log_dir/train."""
    found = sorted(
        Path(log_dir).glob("train/*runs/**/checkpoints/best-*.ckpt"), key=lambda p: p.stat().st_mtime
    )
    if not found:
        raise CreamError(f"no train.py checkpoint under {log_dir}/train; pass ckpt=PATH, or ckpt=null")
    return found[-1]


def resolve_ckpt(ckpt: str | Path | None, log_dir: str | Path, untrained: bool = True) -> Path | None:
    """`ckpt` as every command reads it: a path, `latest`, or None (an untrained network; untrained=False:
    the command needs a trained one)."""
    if ckpt is None:
        if not untrained:
            raise CreamError(
                "ckpt=null: this command scores a trained network; pass ckpt=PATH or ckpt=latest"
            )
        return None
    return find_latest_checkpoint(log_dir) if str(ckpt) == "latest" else Path(ckpt)


def resolve_student(ckpt: str | None, log_dir: str | Path) -> tuple[nn.Module, ExportInfo, dict | None]:
    """(net, info, run dataset config or None) for ckpt = PATH | 'latest' | None (an untrained Student)."""
    path = resolve_ckpt(ckpt, log_dir)
    if path is None:
        return Student().eval(), ExportInfo(regime="untrained"), None
    run: TrainedRun = load_trained(path)
    if is_teacher(run.regime) or run.arch.get("arch") not in STUDENT_ARCHS:
        raise CreamError(f"{path} holds a {run.arch.get('arch')} ({run.regime} regime); export a student")
    data = run.config.get("dataset") or {}
    info = ExportInfo(
        regime=run.regime,
        dataset=data.get("name"),
        checkpoint=str(path),
        checkpoint_sha256=file_hash(path),
        min_depth=data.get("min_depth"),
        max_depth=data.get("max_depth"),
    )
    return run.net, info, data or None


@functools.lru_cache(maxsize=8)
def peek(path: str) -> dict[str, str | None]:
    """A file's format, regime and dataset name without reading its weights (mmap), each None where the file
    lacks it or cannot be read (the command that loads it reports the real problem in one line)."""
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except Exception:  # a folder name, a text file: no error here
        return {"format": None, "regime": None, "dataset": None}
    hp = _dict(_dict(obj).get("hyper_parameters"))
    return {
        "format": folder_name(_dict(obj).get("format")),
        "regime": folder_name(hp.get("regime")),
        "dataset": folder_name(_dict(_dict(hp.get("config")).get("dataset")).get("name")),
    }


def folder_name(value: Any) -> str | None:
    """A recorded name safe for a folder name, else None."""
    return re.sub(r"[^\w.+-]", "_", value)[:64] if isinstance(value, str) and value else None


def load_weights(module: nn.Module, path: str | Path) -> None:
    """A train.py checkpoint's weights into its own LightningModule (the best one after fit), checked."""
    module.load_state_dict(check_state_dict(safe_load(path).get("state_dict"), path))


def write_trained(path: str | Path, net: nn.Module, regime: str, config: dict[str, Any]) -> Path:
    """A train.py-format checkpoint of `net` (its weights under NET_PREFIX and the run config), atomically:
    every command reads it like one train.py wrote."""
    ckpt = {
        "state_dict": {f"{NET_PREFIX}{k}": v for k, v in net.state_dict().items()},
        "hyper_parameters": {"regime": regime, "config": config},
    }
    return atomic_torch_save(ckpt, path)


def describe_network(arch: Any) -> str:
    """`teacher(layers=[1, 1, 1, 1], width=16)` from a recorded arch dict."""
    if not isinstance(arch, dict) or "arch" not in arch:
        return "an unrecorded network"
    args = ", ".join(f"{k}={v}" for k, v in arch.items() if k != "arch" and v is not None)
    return f"{arch['arch']}({args})"


def _shape_difference(recorded: dict[str, Any], expected: dict[str, Any]) -> str | None:
    """The first weight whose name or shape differs, in words; None if every net.* weight fits."""
    ours = {k: tuple(v.shape) for k, v in expected.items() if k.startswith(NET_PREFIX)}
    theirs = {k: tuple(getattr(v, "shape", ())) for k, v in recorded.items() if k.startswith(NET_PREFIX)}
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
