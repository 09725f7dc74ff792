"""bench.py's own keys, checked before anything is built, exported, read or timed: each mistake is one line
naming the key and a valid example (a CreamError). The valid peer and backend names come from their
registries, handed in by the task (this floor sits below them)."""

from __future__ import annotations

import os
from collections.abc import Collection

from omegaconf import DictConfig

from cream.errors import CreamError
from cream.settings.hardware import check_resolutions, load_profile
from cream.settings.nodes import to_dict
from cream.typed import require_int


# ----- bench.py ---------------------------------------------------------------------------------------------
def models_of(cfg: DictConfig, *, peers: Collection[str]) -> list[str | None]:
    """The networks to time: `models` (peer names among `peers` and checkpoints, checked), or [None]: `ckpt`
    alone."""
    models = to_dict(cfg.get("models"))
    if models is None:
        return [None]
    if not (isinstance(models, list) and models and all(isinstance(m, str) for m in models)):
        raise CreamError(
            f"models must be a list of peer names or checkpoints, e.g. models=[student,fastdepth], "
            f"got {models!r}"
        )
    seen: dict[str, str] = {}
    for m in models:
        if m not in peers and m != "latest" and not m.endswith(".ckpt") and "/" not in m:
            raise CreamError(
                f"unknown peer {m!r} in models (valid: {', '.join(peers)}, or a train.py checkpoint path)"
            )
        same = m if m in peers or m == "latest" else os.path.realpath(m)  # ./a.ckpt is a.ckpt
        if same in seen:  # two equal networks give one peers table column twice (and each ratio 1.00x)
            twice = m if seen[same] == m else f"{seen[same]} and {m} (the same file)"
            raise CreamError(
                f"models lists {twice} twice: name each network once, e.g. models=[student,fastdepth]"
            )
        seen[same] = m
    return list(models)


def sizes_of(cfg: DictConfig) -> list[tuple[int, int]]:
    """The (H, W) sizes to time: `resolutions`, or the hardware profile's when it is null."""
    if cfg.get("resolutions") is None:
        return check_resolutions(load_profile(cfg.hardware).resolutions, "hardware.resolutions")
    return check_resolutions(to_dict(cfg.resolutions), "resolutions")


def check_settings(cfg: DictConfig, *, backends: Collection[str]) -> None:
    """bench's own keys (types and ranges; `backends`: the valid backend names), one line each; the dataset
    keys are check_values'."""
    valid = ", ".join(backends)
    known, backends = backends, to_dict(cfg.get("backends"))
    if not isinstance(backends, list) or not backends:
        raise CreamError(f"backends must be a non-empty list of backends, got {backends!r} (valid: {valid})")
    for i, name in enumerate(backends):
        if name not in known:
            raise CreamError(f"unknown backend '{name}' in backends (valid: {valid})")
        if name in backends[:i]:
            raise CreamError(f"backends lists {name} twice: name each backend once")
    require_int(cfg.runs, "runs", 1, "50")
    require_int(cfg.warmup, "warmup", 0, "10")
    if not isinstance(cfg.threads, int) or isinstance(cfg.threads, bool) or cfg.threads < 0:
        raise CreamError(
            f"threads must be an integer >= 0 (0: each library's default, all cores), got {cfg.threads!r}"
        )
    require_int(cfg.calib_images, "calib_images", 0, "64")
    require_int(cfg.opset, "opset", 7, "17")
    require_int(cfg.roofline_size, "roofline_size", 16, "2048")
    require_int(cfg.roofline_repeats, "roofline_repeats", 1, "5")
    if cfg.get("accuracy_images") is not None:
        require_int(cfg.accuracy_images, "accuracy_images", 1, "8")
    for key in ("accuracy", "wandb"):
        if not isinstance(cfg.get(key), bool):
            raise CreamError(f"{key} must be true or false, got {cfg.get(key)!r}")
    sizes_of(cfg)
