"""The settings of the commands that run a trained network: predict.py, bench.py and export.py, checked once
before any input is opened, network loaded or file written (one line each, a CreamError) and frozen."""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig

from cream.errors import CreamError
from cream.settings.hardware import check_resolutions, load_profile
from cream.settings.nodes import frozen_map, to_dict
from cream.typed import require_int, require_number


def _tuples(value: Any) -> Any:
    """Lists as tuples, at every depth (a frozen copy of a YAML list)."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list | tuple) else value


def _out(cfg: DictConfig) -> tuple[str, str]:
    """The folder a command writes and the key that names it: out_dir, or this run's folder."""
    return (str(cfg.out_dir), "out_dir") if cfg.out_dir else (str(cfg.paths.output_dir), "paths.log_dir")


# ----- predict.py -------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class PredictSettings:
    ckpt: str | None
    log_dir: str
    input: str  # an image, a folder, a video file, a camera index or a bag
    out: str  # output, or this run's folder
    output: str | None  # as given (a bag input: the bag to write; None: depth.mcap in this run's folder)
    run_dir: str  # this run's folder (predict.json of a bag input)
    bag_topic: str | None  # a bag input's colour topic; None: the bag's one colour topic
    depth_topic: str  # a bag output's topics
    camera_info_topic: str
    backend: str
    depth_scale: float | None  # None: the largest of 5000, 2000, ... that fits the depth cap
    max_frames: int | None
    video_fps: float | None  # None: the input's
    jet_max: float | None  # None: the network's depth cap
    max_image_pixels: int | None  # None: no cap
    pixel_cap_given: bool  # False: the config has no max_image_pixels key (the readers' default applies)
    pipeline: bool  # decode, the network and writing on threads of their own (cream.runtime.stream)
    realtime: bool  # a live source: drop frames rather than fall behind (null resolved: on for a camera)


def predict_settings(cfg: DictConfig) -> PredictSettings:
    """predict's own numbers, before any input is opened or a network loaded; null keeps each default."""
    if cfg.depth_scale is not None:  # 0 is not "choose one" (null is): a scale is a finite number > 0
        fix = "PNG value / depth_scale = metres; null: the largest of 5000, 2000, ... that fits the depth cap"
        require_number(cfg.depth_scale, "depth_scale", gt=0, hint=fix)
    for key, example in (("jet_max", "jet_max=10"), ("video_fps", "video_fps=30")):
        if cfg.get(key) is not None:
            require_number(cfg[key], key, gt=0, example=example)
    if cfg.get("max_frames") is not None:
        require_int(cfg.max_frames, "max_frames", 1, "300")
    if cfg.get("max_image_pixels") is not None:
        require_int(cfg.max_image_pixels, "max_image_pixels", 1, "50000000")
    for key in ("bag_topic", "depth_topic", "camera_info_topic"):
        topic = cfg.get(key)
        if (topic is not None or key != "bag_topic") and (not isinstance(topic, str) or topic[:1] != "/"):
            null = " (null: the bag's one colour topic)" if key == "bag_topic" else ""
            raise CreamError(f"{key} must be a topic name starting with '/', got {topic!r}{null}")
    if cfg.depth_topic == cfg.camera_info_topic:
        raise CreamError(f"depth_topic and camera_info_topic are both {cfg.depth_topic}: give them two names")
    pipeline, realtime = cfg.get("pipeline", True), cfg.get("realtime")
    if not isinstance(pipeline, bool):
        raise CreamError(f"pipeline must be true or false, got {pipeline!r}")
    if realtime is not None and not isinstance(realtime, bool):
        raise CreamError(f"realtime must be true, false or null (null: on for a camera), got {realtime!r}")
    if realtime and not pipeline:
        raise CreamError(
            "realtime=true drops the frames the network cannot keep up with, which only the pipeline does: "
            "set pipeline=true, or realtime=false"
        )
    if realtime is None:  # a camera is live; a file is read as fast as the network goes, every frame kept
        realtime = pipeline and str(cfg.input).isdigit()
    return PredictSettings(
        ckpt=cfg.ckpt,
        log_dir=str(cfg.paths.log_dir),
        input=str(cfg.input),
        out=str(cfg.output or cfg.paths.output_dir),
        output=None if cfg.output is None else str(cfg.output),
        run_dir=str(cfg.paths.output_dir),
        bag_topic=cfg.get("bag_topic"),
        depth_topic=str(cfg.depth_topic),
        camera_info_topic=str(cfg.camera_info_topic),
        backend=str(cfg.backend),
        depth_scale=None if cfg.depth_scale is None else float(cfg.depth_scale),
        max_frames=int(cfg.max_frames) if cfg.get("max_frames") else None,
        video_fps=float(cfg.video_fps) if cfg.get("video_fps") else None,
        jet_max=float(cfg.jet_max) if cfg.get("jet_max") else None,
        max_image_pixels=cfg.get("max_image_pixels"),
        pixel_cap_given="max_image_pixels" in cfg,
        pipeline=pipeline,
        realtime=realtime,
    )


# ----- bench.py ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class BenchSettings:
    ckpt: str | None
    log_dir: str
    out: str  # out_dir, or this run's folder
    out_key: str  # the key that names it (for the writable-folder check)
    models: tuple[str | None, ...]  # peer names and checkpoints; (None,): `ckpt` alone
    backends: tuple[str, ...]
    sizes: tuple[tuple[int, int], ...]  # (H, W) to time
    runs: int
    warmup: int
    threads: int  # 0: each library's default
    calib_images: int
    opset: int
    roofline_size: int
    roofline_repeats: int
    accuracy: bool
    accuracy_images: int | None  # None: the whole test split
    wandb: bool
    dataset: Mapping[str, Any]  # an untrained student's dataset (accuracy split, calibration)
    config: Mapping[str, Any]  # the whole config, for the W&B run


def models_of(cfg: Any, *, peers: Collection[str]) -> list[str | None]:
    """The networks to time: `models` (peer names and checkpoints, checked), or [None]: `ckpt` alone."""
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
            valid = ", ".join(sorted(peers))
            raise CreamError(f"unknown peer {m!r} in models (valid: {valid}, or a train.py checkpoint path)")
        same = m if m in peers or m == "latest" else os.path.realpath(m)  # ./a.ckpt is a.ckpt
        if same in seen:  # two equal networks give one peers table column twice (and each ratio 1.00x)
            twice = m if seen[same] == m else f"{seen[same]} and {m} (the same file)"
            raise CreamError(
                f"models lists {twice} twice: name each network once, e.g. models=[student,fastdepth]"
            )
        seen[same] = m
    return list(models)


def sizes_of(cfg: Any) -> list[tuple[int, int]]:
    """The (H, W) sizes to time: `resolutions`, or the hardware profile's when it is null."""
    if cfg.get("resolutions") is None:
        return check_resolutions(load_profile(cfg.hardware).resolutions, "hardware.resolutions")
    return check_resolutions(to_dict(cfg.resolutions), "resolutions")


def bench_settings(cfg: DictConfig, *, backends: Collection[str], peers: Collection[str]) -> BenchSettings:
    """bench's own keys (types and ranges), one line each; `backends` and `peers` are the names it may
    time. The dataset keys are cream.settings.checks.check_values'."""
    given = to_dict(cfg.get("backends"))
    valid = ", ".join(sorted(backends))
    if not isinstance(given, list) or not given:
        raise CreamError(f"backends must be a non-empty list of backends, got {given!r} (valid: {valid})")
    for i, name in enumerate(given):
        if name not in backends:
            raise CreamError(f"unknown backend '{name}' in backends (valid: {valid})")
        if name in given[:i]:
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
    checked = tuple(sizes_of(cfg))
    out, out_key = _out(cfg)
    return BenchSettings(
        ckpt=cfg.ckpt,
        log_dir=str(cfg.paths.log_dir),
        out=out,
        out_key=out_key,
        models=tuple(models_of(cfg, peers=peers)),
        backends=tuple(given),
        sizes=checked,
        runs=int(cfg.runs),
        warmup=int(cfg.warmup),
        threads=int(cfg.threads),
        calib_images=int(cfg.calib_images),
        opset=int(cfg.opset),
        roofline_size=int(cfg.roofline_size),
        roofline_repeats=int(cfg.roofline_repeats),
        accuracy=bool(cfg.accuracy),
        accuracy_images=None if cfg.accuracy_images is None else int(cfg.accuracy_images),
        wandb=bool(cfg.wandb),
        dataset=frozen_map(cfg.dataset),
        config=frozen_map(cfg),
    )


# ----- export.py --------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class ExportSettings:
    ckpt: str | None
    log_dir: str
    out: str  # out_dir, or this run's folder
    out_key: str
    resolutions: tuple | None  # as given ([H, W] pairs, checked by cream.export); None: the profile's
    opset: int | None  # None: the profile's
    dynamo: bool
    parity_tol: float | None  # None: no parity check
    calib_images: int
    bundle: bool
    latency_table: bool  # also the block files prune.py's Jetson tables are timed from
    latency_granularity: int
    dataset: Mapping[str, Any]  # an untrained student's calibration images


def export_settings(cfg: DictConfig) -> ExportSettings:
    """export.py's keys; the resolutions and opset are checked against the profile by cream.export."""
    out, out_key = _out(cfg)
    return ExportSettings(
        ckpt=cfg.ckpt,
        log_dir=str(cfg.paths.log_dir),
        out=out,
        out_key=out_key,
        resolutions=_tuples(to_dict(cfg.resolutions)),
        opset=cfg.opset,
        dynamo=bool(cfg.dynamo),
        parity_tol=cfg.parity_tol,
        calib_images=int(cfg.calib_images),
        bundle=bool(cfg.bundle),
        latency_table=bool(cfg.latency_table),
        latency_granularity=int(cfg.latency_granularity),
        dataset=frozen_map(cfg.dataset),
    )
