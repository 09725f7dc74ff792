"""What predict.py reads frames from and writes depth to, for cream.runtime.stream.run_frames: a video file or
a camera (OpenCV) into `depth.mp4` (RGB | jet depth side by side, the camera-to-depth fps drawn on each frame,
written under a hidden name and renamed when whole), and images into `<stem>_depth.png` (16-bit, metres x
depth_scale) and `<stem>_jet.png`, each written atomically. Bags: cream.runtime.bag_writer."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rich.progress import track

from cream.colour import colorize, encode_png
from cream.data.readers import IMAGE_EXTS, read_rgb
from cream.errors import CreamError
from cream.io import atomic_write_bytes
from cream.pose.orbslam import encode_depth_png
from cream.runtime.predictor import DepthPredictor
from cream.runtime.stream import StreamFrame, run_frames
from cream.settings.deploy import PredictSettings

__all__ = [
    "DepthVideo",
    "capture_frames",
    "folder_images",
    "open_capture",
    "predict_images",
    "predict_video",
    "side_by_side",
]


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


def capture_frames(
    cap: cv2.VideoCapture, limit: int | None, rate: float | None
) -> Iterator[tuple[np.ndarray, None, float | None]]:
    """(RGB, None, seconds into the video: frame / rate; None for a live camera) of each frame."""
    n = 0
    while limit is None or n < limit:
        ok, bgr = cap.read()
        if not ok:
            return
        yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None, None if rate is None else n / rate
        n += 1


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
    pipeline: bool,
) -> dict[str, Any]:
    """`<stem>_depth.png` and `<stem>_jet.png` of every image, in the list's order; the run's report."""

    def write(frame: StreamFrame) -> None:
        stem = frame.meta.stem
        atomic_write_bytes(out / f"{stem}_depth.png", encode_depth_png(frame.depth, scale))
        atomic_write_bytes(out / f"{stem}_jet.png", encode_png(colorize(frame.depth, 0.0, jet_max)))

    frames = ((read_rgb(p, max_pixels), p, None) for p in paths)
    shown = track(
        frames, total=len(paths), description="predicting depth", transient=True, disable=len(paths) < 2
    )
    return run_frames(frames=shown, predictor=predictor, sink=lambda: nullcontext(write), pipeline=pipeline)


def side_by_side(rgb: np.ndarray, depth: np.ndarray, jet_max: float, fps: float) -> np.ndarray:
    """BGR frame: RGB | jet depth, with the frame rate written in the corner."""
    panel = np.concatenate([rgb, colorize(depth, 0.0, jet_max)], axis=1)[..., ::-1].copy()
    scale = max(0.4, rgb.shape[0] / 480)
    cv2.putText(
        panel, f"{fps:.1f} fps", (8, int(24 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 2
    )
    return panel


class DepthVideo:
    """`with DepthVideo(target, fps=..., jet_max=...) as write: write(frame)`: side-by-side frames into a
    hidden file beside `target`, renamed to it when the block ends without an exception, removed otherwise."""

    def __init__(self, target: Path, *, fps: float, jet_max: float) -> None:
        self.target, self.fps, self.jet_max = target, fps, jet_max
        self.partial = target.parent / f".{target.stem}.partial{os.getpid()}{target.suffix}"
        self.writer: cv2.VideoWriter | None = None

    def write(self, frame: StreamFrame) -> None:
        panel = side_by_side(frame.rgb, frame.depth, self.jet_max, frame.fps)
        if self.writer is None:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            size = (panel.shape[1], panel.shape[0])
            self.writer = cv2.VideoWriter(str(self.partial), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size)
            if not self.writer.isOpened():
                raise CreamError(
                    f"cannot write video {self.partial} (mp4v codec not available in this OpenCV)"
                )
        self.writer.write(panel)

    def __enter__(self) -> Callable[[StreamFrame], None]:
        return self.write

    def __exit__(self, kind: Any, err: Any, tb: Any) -> None:
        if self.writer is None:
            return
        self.writer.release()
        if kind is None:
            os.replace(self.partial, self.target)
        else:
            self.partial.unlink(missing_ok=True)


def predict_video(
    cap: cv2.VideoCapture,
    *,
    settings: PredictSettings,
    out: Path,
    predictor: DepthPredictor,
    jet_max: float,
    live: bool,
) -> dict[str, Any]:
    """depth.mp4 of a video file or (live) a camera; realtime plays a file at its own frame rate."""
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    limit = settings.max_frames
    total = min(total, limit) if total and limit else (total or limit)
    rate = float(cap.get(cv2.CAP_PROP_FPS) or 30.0)
    fps_out = float(settings.video_fps or rate)
    target = out / "depth.mp4"
    try:
        frames = capture_frames(cap, limit, None if live else rate)
        report = run_frames(
            frames=track(frames, total=total, description="predicting depth", transient=True),
            predictor=predictor,
            sink=lambda: DepthVideo(target, fps=fps_out, jet_max=jet_max),
            pipeline=settings.pipeline,
            realtime=settings.realtime,
        )
    finally:
        cap.release()
    if report["frames"] == 0:
        raise CreamError(f"input {settings.input} gave no frames")
    return {"video": str(target), **report, "video_fps": fps_out}
