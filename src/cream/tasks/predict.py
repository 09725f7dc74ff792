"""The depth demo: `python predict.py ckpt=PATH input=IMAGE|FOLDER|VIDEO|CAMERA_INDEX|BAG`.

Images (one, or a folder's) -> <stem>_depth.png (16-bit, metres x depth_scale; the scale is in
depth_scale.json) and <stem>_jet.png; a folder holding a.png and a.jpg is refused (one output name for
both). A video file or camera -> depth.mp4: RGB | jet depth side by side, with the network's frame rate
drawn on each frame (Fig. 1). A ROS bag (.bag, a ROS 2 bag folder, .db3, .mcap) -> a bag (output=file.mcap,
file.bag or a folder) of 32FC1 depth in metres and its CameraInfo (cream.runtime.bag_writer). Headless.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from omegaconf import DictConfig
from rich.progress import track

from cream.colour import colorize, encode_png
from cream.data.readers import DEFAULT_MAX_PIXELS, IMAGE_EXTS, read_rgb
from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json, not_regular
from cream.pose.orbslam import depth_factor, encode_depth_png
from cream.runtime.bag_writer import predict_bag
from cream.runtime.predictor import UNTRAINED, DepthPredictor, load_predictor
from cream.settings.deploy import PredictSettings, predict_settings

log = logging.getLogger(__name__)
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
BAG_EXTS = (".bag", ".db3", ".mcap")


def input_kind(value: Any) -> str:
    """camera, video, folder or image; a missing path fails with one line."""
    text = str(value)
    if text.isdigit():
        return "camera"
    path = Path(text)
    problem = not_regular(path, "input ")  # a FIFO or a device would block its reader, not be "not found"
    if problem and not path.is_dir():
        raise CreamError(problem)
    if path.is_dir():
        return "bag" if (path / "metadata.yaml").is_file() else "folder"
    if not path.is_file():
        raise CreamError(
            f"input not found: {path} (give an image, a folder of images, a video file or a camera index)"
        )
    if path.suffix.lower() in VIDEO_EXTS:
        return "video"
    if path.suffix.lower() in IMAGE_EXTS:
        return "image"
    if path.suffix in BAG_EXTS:
        return "bag"
    raise CreamError(
        f"input {path}: unknown file type '{path.suffix}' "
        f"(images: {', '.join(IMAGE_EXTS)}; videos: {', '.join(VIDEO_EXTS)}; bags: {', '.join(BAG_EXTS)})"
    )


def open_capture(value: Any, kind: str) -> cv2.VideoCapture:
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # our one line, not OpenCV's warnings
    try:
        cap = cv2.VideoCapture(int(value)) if kind == "camera" else cv2.VideoCapture(str(value))
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not cap.isOpened():
        cap.release()
        if kind == "camera":
            raise CreamError(
                f"camera {value} does not open: check that it is connected and free, or try another index"
            )
        raise CreamError(f"video {value} cannot be opened or decoded (is it a video file OpenCV can read?)")
    return cap


def frames_of(cap: cv2.VideoCapture, limit: int | None) -> Iterator[np.ndarray]:
    n = 0
    while limit is None or n < limit:
        ok, bgr = cap.read()
        if not ok:
            return
        n += 1
        yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def folder_images(folder: Path) -> list[Path]:
    """The folder's image files, sorted; two whose stems match (a.png, a.jpg) would write one a_depth.png, so
    they are refused in one line rather than one silently overwriting the other."""
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file())
    if not paths:
        raise CreamError(f"folder {folder} holds no images ({', '.join(IMAGE_EXTS)})")
    by_stem: dict[str, list[Path]] = {}
    for path in paths:  # casefolded: A.png and a.jpg collide on macOS's and Windows' file systems
        by_stem.setdefault(path.stem.casefold(), []).append(path)
    clashes = [group for group in by_stem.values() if len(group) > 1]
    if clashes:
        names, stem = " and ".join(p.name for p in clashes[0]), clashes[0][0].stem
        more = f" ({len(clashes) - 1} more such groups)" if len(clashes) > 1 else ""
        raise CreamError(
            f"folder {folder}: {names} would both write {stem}_depth.png and {stem}_jet.png{more}; "
            "move one of them to another folder (or rename it) and run again"
        )
    return paths


def predict_images(
    paths: list[Path],
    *,
    out: Path,
    predictor: DepthPredictor,
    scale: float,
    jet_max: float,
    max_pixels: int | None,
) -> int:
    for path in track(paths, description="predicting depth", transient=True, disable=len(paths) < 2):
        depth = predictor(read_rgb(path, max_pixels))
        atomic_write_bytes(out / f"{path.stem}_depth.png", encode_depth_png(depth, scale))
        atomic_write_bytes(out / f"{path.stem}_jet.png", encode_png(colorize(depth, 0.0, jet_max)))
    return len(paths)


def side_by_side(rgb: np.ndarray, depth: np.ndarray, jet_max: float, fps: float) -> np.ndarray:
    """BGR frame: RGB | jet depth, with the network's frame rate written in the corner."""
    panel = np.concatenate([rgb, colorize(depth, 0.0, jet_max)], axis=1)[..., ::-1].copy()
    scale = max(0.4, rgb.shape[0] / 480)
    cv2.putText(
        panel, f"{fps:.1f} fps", (8, int(24 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 2
    )
    return panel


def predict_video(
    cap: cv2.VideoCapture, *, settings: PredictSettings, out: Path, predictor: DepthPredictor, jet_max: float
) -> dict:
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    limit = settings.max_frames
    total = min(total, limit) if total and limit else (total or limit)
    fps_in = float(settings.video_fps or cap.get(cv2.CAP_PROP_FPS) or 30.0)
    target = out / "depth.mp4"
    partial = out / f".depth.partial{os.getpid()}.mp4"  # renamed when complete: never a half-written video
    writer, n, spent = None, 0, 0.0
    try:
        for rgb in track(frames_of(cap, limit), total=total, description="predicting depth", transient=True):
            if n == 0:
                predictor(rgb)  # builds the backend for this size (export, compile) outside the timing
            tic = time.perf_counter()
            depth = predictor(rgb)
            spent += time.perf_counter() - tic
            n += 1
            frame = side_by_side(rgb, depth, jet_max, n / spent)
            if writer is None:
                out.mkdir(parents=True, exist_ok=True)
                size = (frame.shape[1], frame.shape[0])
                writer = cv2.VideoWriter(str(partial), cv2.VideoWriter_fourcc(*"mp4v"), fps_in, size)
                if not writer.isOpened():
                    raise CreamError(
                        f"cannot write video {partial} (mp4v codec not available in this OpenCV)"
                    )
            writer.write(frame)
    finally:
        cap.release()
        if writer is not None:
            writer.release()
    if n == 0:
        partial.unlink(missing_ok=True)
        raise CreamError(f"input {settings.input} gave no frames")
    os.replace(partial, target)
    return {"video": str(target), "frames": n, "network_fps": n / spent, "video_fps": fps_in}


def predict(cfg: DictConfig) -> dict[str, Any]:
    s = predict_settings(cfg)
    kind = input_kind(s.input)
    out = Path(s.run_dir if kind == "bag" else s.out)  # a bag input: output names the bag, not a folder
    cap = open_capture(s.input, kind) if kind in ("camera", "video") else None  # fail before loading
    paths = folder_images(Path(s.input)) if kind == "folder" else [Path(s.input)]
    target = Path(s.output) if s.output else out / "depth.mcap"  # a bag input's output bag
    if kind == "bag" and target.exists():  # before the network loads
        raise CreamError(
            f"output {target} exists: remove it or name another output (bags are not overwritten)"
        )
    predictor = load_predictor(s.ckpt, backend=s.backend, work_dir=out, log_dir=s.log_dir)
    scale = depth_factor(predictor.max_depth) if s.depth_scale is None else s.depth_scale
    if predictor.max_depth * scale > 65535:
        raise CreamError(
            f"depth_scale={scale:g} overflows 16 bits at the depth cap {predictor.max_depth:g} m: "
            f"use at most {65535 / predictor.max_depth:.0f}"
        )
    jet_max = float(s.jet_max or predictor.max_depth)
    info: dict[str, Any] = {
        "input": s.input,
        "kind": kind,
        "network": predictor.label,
        "backend": predictor.backend,
    }
    if kind == "bag":
        topics = (s.bag_topic, s.depth_topic, s.camera_info_topic)
        info |= predict_bag(
            source=s.input, target=target, predictor=predictor, topics=topics, max_frames=s.max_frames
        )
    elif cap is not None:
        info |= predict_video(cap, settings=s, out=out, predictor=predictor, jet_max=jet_max)
    else:
        max_pixels = s.max_image_pixels if s.pixel_cap_given else DEFAULT_MAX_PIXELS
        info["images"] = predict_images(
            paths, out=out, predictor=predictor, scale=scale, jet_max=jet_max, max_pixels=max_pixels
        )
        info["depth_scale"] = scale
        atomic_write_json(
            out / "depth_scale.json",
            {
                "depth_scale": scale,
                "meaning": "metres = PNG value / depth_scale; 0 = no depth",
                "network": predictor.label,
            },
        )
    if predictor.label == UNTRAINED:
        info["warning"] = UNTRAINED
    atomic_write_json(out / "predict.json", info)
    print(
        f"wrote {target if kind == 'bag' else out}"
        + (f" ({UNTRAINED})" if predictor.label == UNTRAINED else "")
    )
    return info
