"""Teacher files: what a teacher run publishes and what the students load (weights only, never code), and
the key of the teacher cache (what its tensors depend on)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from torch import nn

from cream.errors import CreamError
from cream.io import atomic_torch_save, safe_load
from cream.models import PRETRAINED_ARCHS
from cream.models.blocks import set_trainable
from cream.models.pretrained import source_of
from cream.regime_table import REGIMES
from cream.runtime.checkpoint import (
    TrainedRun,
    build_checked,
    check_arch,
    check_state_dict,
    load_trained,
    peek,
)
from cream.settings.training import TEACHER_ONLY_KEYS

# teacher keys that build nothing
NON_ARCH_KEYS = TEACHER_ONLY_KEYS  # a teacher node's keys that are no constructor argument

FORMAT = "cream-teacher-v1"
# dataset keys that do not change a training input (where and how fast it is read)
NOT_INPUT_KEYS = (
    "root",
    "batch_size",
    "eval_batch_size",
    "num_workers",
    "skip_corrupt",
    "limit",
    "labelled_fraction",  # which frames keep their depth, not what the teacher sees
    "max_image_pixels",  # which frames may be read at all; the frames themselves are stamped (teacher_cache)
)


def cache_key(teacher_sha256: str, dataset_cfg: dict[str, Any], frames: int, kind: str = "features") -> str:
    """What a cache's tensors depend on: the teacher file, the training inputs, the number of frames and what
    is cached (the features key is unchanged from caches written before kd existed)."""
    inputs = {k: v for k, v in dataset_cfg.items() if k not in NOT_INPUT_KEYS}
    key = {"teacher": teacher_sha256, "dataset": inputs, "frames": frames}
    return json.dumps(key if kind == "features" else {**key, "kind": kind}, sort_keys=True, default=str)


def save_teacher(path: str | Path, net: nn.Module, arch: dict[str, Any], info: dict[str, Any]) -> Path:
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    return atomic_torch_save({"format": FORMAT, "arch": arch, "state_dict": state, "info": info}, path)


TRAIN_IT = "train it with: "


def make_hint(dataset: str, teacher_name: str, extra: str = "", regime: str = "teacher") -> str:
    return f"{TRAIN_IT}python train.py regime={regime} dataset={dataset} teacher={teacher_name}{extra}"


def pool_hint(path: str | Path) -> str:
    """The fix for a teacher.pool file: no command trains it but a student that finds no file (on its pool,
    with its own settings), so the file is deleted, or another one named."""
    return (
        f"delete {path} and rerun: the first student that finds no file trains it again on teacher.pool "
        "(teacher.pool.epochs, teacher.pool.dataset), or set teacher.checkpoint=<a teacher file>"
    )


def _pretrained_arch(recorded: dict[str, Any], arch: dict[str, Any] | None, path, key: str) -> dict[str, Any]:
    """The architecture to build for a head file on a pretrained network: the one the user's config names,
    after the file's record was checked against it. A file never tells cream what folder to read or what
    module to import (a crafted head file would otherwise choose the code that runs)."""
    if arch is None:
        raise CreamError(
            f"{key}={path} holds a head on a pretrained {recorded['arch']} network, which cream builds only "
            "from the teacher a train.py config names (teacher=hf teacher.path=... or teacher=module "
            "teacher.target=...), never from the file's record; use it with train.py"
        )
    mine, theirs = (arch.get("arch"), source_of(arch)), (recorded.get("arch"), _source(recorded))
    if mine != theirs:
        raise CreamError(
            f"teacher file {path} holds a head fitted on {theirs[1]} ({theirs[0]}), but teacher= names "
            f"{mine[1]} ({mine[0]}): fit a head for it (regime=teacher_head) or name that teacher"
        )
    return dict(arch)


def _source(recorded: dict[str, Any]) -> str | None:
    try:
        return source_of(recorded)
    except (KeyError, TypeError, ValueError):
        return None


def load_teacher(
    path: str | Path,
    hint: str = "",
    expect: dict[str, Any] | None = None,
    arch: dict[str, Any] | None = None,
    key: str = "teacher.checkpoint",
) -> nn.Module:
    """Rebuild the teacher: cream's own from its recorded architecture, a pretrained one's head on the network
    `arch` (the user's teacher config) names, once the file's record agrees; eval mode, no gradients.

    `expect` ({"dataset", "height", "width"}) is checked against what the file records, where it does.
    """
    obj = safe_load(path, what="teacher checkpoint", hint=hint)
    if obj.get("format") != FORMAT or "state_dict" not in obj or "arch" not in obj:
        raise CreamError(f"{path} is not a cream teacher file (no '{FORMAT}' header); {hint}")
    info = obj.get("info") if isinstance(obj.get("info"), dict) else {}
    for key, want in (expect or {}).items():
        if info.get(key) is not None and info[key] != want:
            fix = (
                f"train a teacher for it ({hint.removeprefix(TRAIN_IT)}) or pass teacher.checkpoint=<a "
                "matching teacher file>"
                if hint.startswith(TRAIN_IT) or not hint
                else hint
            )
            raise CreamError(
                f"teacher file {path} was trained with {key}={info[key]}, but this student uses "
                f"{key}={want}; {fix}"
            )
    what = "teacher file"
    recorded = check_arch(obj["arch"], path, what)
    if recorded["arch"] in PRETRAINED_ARCHS:
        recorded = _pretrained_arch(recorded, arch, path, key)
    net = build_checked(recorded, path, what)
    state = check_state_dict(obj["state_dict"], path, what)
    try:
        missing, unexpected = net.load_state_dict(state, strict=False)
    except RuntimeError as err:  # a weight of the wrong shape
        first = str(err).strip().splitlines()[0]
        raise CreamError(
            f"teacher file {path} does not fit its architecture {obj['arch']}: {first}"
        ) from None
    if missing or unexpected:
        raise CreamError(
            f"teacher file {path} does not match its architecture: missing {missing[:3]}, "
            f"unexpected {unexpected[:3]}"
        )
    source = getattr(net, "record", {}).get("source_sha256")
    if info.get("source_sha256") and source != info["source_sha256"]:
        raise CreamError(
            f"teacher file {path} holds a head fitted on {info.get('source')} (sha256 "
            f"{info['source_sha256']}), but that teacher is now {source}: refit the head "
            "(python train.py regime=teacher_head ...) or delete the file so a student fits it"
        )
    net.eval()
    set_trainable(net, False)
    return net


def _named_teacher(run: TrainedRun) -> dict[str, Any] | None:
    """The pretrained teacher a student's train.py config named (a transformers folder only: a module
    teacher's class is imported only from a config the user writes, never from a checkpoint)."""
    teacher = run.config.get("teacher") if isinstance(run.config.get("teacher"), dict) else {}
    if teacher.get("arch") != "hf":
        return None
    return {k: v for k, v in teacher.items() if k not in NON_ARCH_KEYS}


def load_any_teacher(
    spec: str,
    run: TrainedRun,
    key: str = "diagnostics.teacher=auto",
    fix: str = "pass diagnostics.teacher=<teacher .pt or train.py checkpoint>",
) -> tuple[nn.Module, str]:
    """A published teacher file or a train.py checkpoint; `auto` = the teacher the student learnt from
    (`key` and `fix`: the setting that asked for it and what to do when there is none, for the one line)."""
    if spec == "auto":
        spec = (
            (run.config.get("teacher") or {}).get("checkpoint")
            if run.regime in REGIMES and REGIMES[run.regime].needs_teacher
            else None
        )
        if not spec:
            raise CreamError(f"{key}: the {run.regime} checkpoint {run.path} learnt from no teacher; {fix}")
    if peek(str(spec))["format"] == FORMAT:  # the header alone: the file is read once, by its loader
        return load_teacher(spec, arch=_named_teacher(run), key=key.split("=")[0]), str(spec)
    return load_trained(spec).net, str(spec)


def teacher_info(path: str | Path) -> dict[str, Any]:
    """What a published teacher file records about its training (run folder, dataset, size, source)."""
    info = safe_load(path, what="teacher file").get("info")
    return info if isinstance(info, dict) else {}
