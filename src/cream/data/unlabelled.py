"""Training frames without depth: the unlabelled part of a training split and frames from a folder, a video
or a bag.

`dataset.labelled_fraction` keeps the depth of the training split's first frames (the synthetic world: its
first scenes) and hides the rest; `dataset.unlabelled=<folder of images | video file | ROS bag>` adds frames
that never had depth (a bag: the messages of `dataset.unlabelled_topic`, streamed through cream.data.bag
and rectified with its CameraInfo unless `dataset.unlabelled_intrinsics` is given). `TrainingFrames`
serves them all by one index (the teacher cache's key): a frame without depth has `labelled` False, zero
depth and no valid pixel, so no depth loss can see it; which frames a stage reads is the regime table's
`frames(stage)`.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from cream.data.bag import colour_frames
from cream.data.readers import DEFAULT_MAX_PIXELS, check_pixels, read_rgb
from cream.data.transforms import intrinsics_matrix, resize_image, scale_K
from cream.errors import CreamError
from cream.io import check_regular
from cream.settings.ranges import names_a_bag

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".tif", ".tiff", ".webp")


def labelled_count(frames: int, fraction: float, unit: int = 1) -> int:
    """Labelled frames of a split of `frames`: the first round(fraction * units) whole units (scenes), at
    least one unless the fraction is 0 (no labels at all: the video regimes' experiment=video_only)."""
    if fraction <= 0:
        return 0
    units = frames // unit
    return min(frames, max(1, round(fraction * units)) * unit) if fraction < 1 else frames


def _fit(rgb: np.ndarray, height: int, width: int, source: str, said: list[bool]) -> np.ndarray:
    if rgb.shape[:2] != (height, width) and not said:
        log.info(
            "unlabelled frames of %s are %dx%d: resized to the training input %dx%d",
            source,
            rgb.shape[1],
            rgb.shape[0],
            width,
            height,
        )
        said.append(True)
    return resize_image(rgb, height, width)


def unlabelled_files(path: str | Path, step: int = 1) -> list[Path]:
    """The files dataset.unlabelled reads: every `step`-th image of a folder (name order), the video or bag
    itself, or a ROS 2 bag folder's files (the teacher cache's stamp of these frames)."""
    path = Path(path)
    if not path.is_dir():
        return [path]
    if names_a_bag(path):
        return sorted(p for p in path.iterdir() if p.is_file())
    images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and not p.is_dir())
    return images[::step]


def _read_folder(folder: Path, height: int, width: int, step: int, max_pixels: int | None) -> np.ndarray:
    files = unlabelled_files(folder, step)
    if not files:
        raise CreamError(
            f"dataset.unlabelled={folder} holds no images ({', '.join(IMAGE_SUFFIXES)}): point it at a "
            "folder of frames or a video file"
        )
    said: list[bool] = []
    frames = []
    for path in files:
        try:
            frames.append(_fit(read_rgb(path, max_pixels), height, width, str(folder), said))
        except CreamError as err:
            raise CreamError(f"dataset.unlabelled: {err} (delete or replace that file)") from None
    return np.stack(frames)


def _read_video(path: Path, height: int, width: int, step: int, max_pixels: int | None) -> np.ndarray:
    check_regular(path, "dataset.unlabelled=")  # OpenCV would wait on a FIFO for ever
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise CreamError(
                f"dataset.unlabelled={path}: OpenCV cannot open this video (not a video, or a container "
                "its FFmpeg build lacks): convert it (ffmpeg -i <in> -c:v mjpeg out.avi) or extract frames"
            )
        size = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        check_pixels(*size, str(path), max_pixels, "dataset.unlabelled=", " a frame")  # before decoding
        fourcc = int(cap.get(cv2.CAP_PROP_FOURCC))
        said: list[bool] = []
        frames, n = [], 0
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            if n % step == 0:
                frames.append(_fit(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), height, width, str(path), said))
            n += 1
    finally:
        cap.release()
    if not frames:
        codec = "".join(chr((fourcc >> 8 * i) & 0xFF) for i in range(4)).strip("\0 ") or "unknown"
        raise CreamError(
            f"dataset.unlabelled={path}: no frame could be decoded (codec '{codec}': OpenCV lacks a decoder "
            "for it, or the file is damaged): convert it, e.g. ffmpeg -i <in> -c:v mjpeg out.avi"
        )
    return np.stack(frames)


BAG_KEY = "dataset.unlabelled_topic"  # names the colour topic of a bag given as dataset.unlabelled


def _read_bag(path: Path, size: tuple[int, int], step: int, max_pixels: int | None, *, topic: str | None,
              rectify: bool) -> np.ndarray:  # fmt: skip
    said: list[bool] = []
    frames = []
    messages = colour_frames(path, topic, key=BAG_KEY, rectify=rectify, max_pixels=max_pixels)
    for n, (rgb, _, _, _) in enumerate(messages):
        if n % step == 0:
            frames.append(_fit(rgb, *size, str(path), said))
    if not frames:
        raise CreamError(f"dataset.unlabelled={path}: its colour topic holds no message (set {BAG_KEY})")
    return np.stack(frames)


def unlabelled_size(path: str | Path, topic: str | None = None) -> tuple[int, int]:
    """(height, width) of the frames of dataset.unlabelled as stored (a folder: its first image's; a bag:
    its colour topic's first frame)."""
    path = Path(path)
    if names_a_bag(path):
        for rgb, *_ in colour_frames(path, topic, limit=1, key=BAG_KEY, rectify=False):
            return int(rgb.shape[0]), int(rgb.shape[1])
        raise CreamError(f"dataset.unlabelled={path}: its colour topic holds no message (set {BAG_KEY})")
    if path.is_dir():
        files = unlabelled_files(path)
        image = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED) if files else None
        if image is None:
            raise CreamError(f"dataset.unlabelled={path}: cannot read its first image's size")
        return int(image.shape[0]), int(image.shape[1])
    cap = cv2.VideoCapture(str(path))
    try:
        return int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
    finally:
        cap.release()


def unlabelled_K(
    path: str | Path, intrinsics: list[float] | None, height: int, width: int, topic: str | None = None
) -> np.ndarray | None:
    """K (3, 3) of dataset.unlabelled's frames at the training size, from [fx, fy, cx, cy] in the file's
    pixels (scaled with the resize), or a bag's CameraInfo where `intrinsics` is None (None: neither is
    known); a principal point outside the frame is one line."""
    if intrinsics is None:
        if not names_a_bag(path):
            return None
        camera = _bag_camera(path, topic)
        if camera is None:
            raise CreamError(
                f"dataset.unlabelled={path} has no CameraInfo beside its colour topic, so its camera is "
                "unknown: set dataset.unlabelled_intrinsics=[fx,fy,cx,cy] in the bag's pixels"
            )
        intrinsics = [camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]]
    h0, w0 = unlabelled_size(path, topic)
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    if not (0 <= cx < w0 and 0 <= cy < h0):
        raise CreamError(
            f"dataset.unlabelled_intrinsics=[{fx:g},{fy:g},{cx:g},{cy:g}]: the principal point lies outside "
            f"the {w0}x{h0} frames of {path}: give them in the file's pixels"
        )
    return scale_K(intrinsics_matrix(fx, fy, cx, cy), width / w0, height / h0).astype(np.float32)


def _bag_camera(path: str | Path, topic: str | None):
    for *_, camera in colour_frames(path, topic, limit=1, key=BAG_KEY, rectify=False):
        return camera
    return None


def read_unlabelled(
    path: str | Path,
    height: int,
    width: int,
    step: int = 1,
    max_pixels: int | None = DEFAULT_MAX_PIXELS,
    *,
    topic: str | None = None,
    rectify: bool = True,
) -> np.ndarray:
    """Every `step`-th frame of a folder of images (in name order), a video or a bag's colour topic (`topic`
    None: its one colour topic; `rectify`: its CameraInfo's distortion undone), (N,H,W,3) uint8 RGB; an image
    or a video frame of more than `max_pixels` (dataset.max_image_pixels) is refused before decoding."""
    path = Path(path)  # step: checked with the dataset's values (cream.settings.checks)
    if not path.exists():
        raise CreamError(
            f"dataset.unlabelled={path} does not exist: give a folder of images, a video file or a bag (or "
            "null)"
        )
    if names_a_bag(path):
        frames = _read_bag(path, (height, width), step, max_pixels, topic=topic, rectify=rectify)
    else:
        read = _read_folder if path.is_dir() else _read_video
        frames = read(path, height, width, step, max_pixels)
    log.info("unlabelled frames: %d from %s", len(frames), path)
    return frames


class TrainingFrames(Dataset):
    """The training split (its first `labelled` frames with depth, unless `reveal`), then `extra` frames
    without depth; every sample carries what a training step reads: image, depth, valid, its index in this
    dataset and whether it is labelled."""

    def __init__(
        self, split: Dataset, *, labelled: int, extra: np.ndarray | None, reveal: bool = False
    ) -> None:
        self.split, self.extra = split, extra
        self.n_split = len(split)
        self.n_labelled = self.n_split if reveal else labelled

    def __len__(self) -> int:
        return self.n_split + (0 if self.extra is None else len(self.extra))

    def pool(self, frames: str) -> list[int]:
        """The indices a stage reads: "labelled" (frames with depth) or "all"."""
        return list(range(self.n_labelled if frames == "labelled" else len(self)))

    def __getitem__(self, i: int) -> dict:
        if i < self.n_split:
            return self.masked(self.split[i], i)
        image = torch.from_numpy(np.ascontiguousarray(self.extra[i - self.n_split])).permute(2, 0, 1)
        shape = (1, *image.shape[1:])
        sample = {
            "image": image.float() / 255.0,
            "depth": torch.zeros(shape),
            "valid": torch.zeros(shape, dtype=torch.bool),
        }
        return self.masked(sample, i)

    def masked(self, frame: dict, i: int) -> dict:
        """Sample i of `frame` (the split's or an extra one): its depth kept only where i is labelled."""
        sample = {k: frame[k] for k in ("image", "depth", "valid")}
        labelled = i < self.n_labelled
        if not labelled:
            sample["depth"] = torch.zeros_like(sample["depth"])
            sample["valid"] = torch.zeros_like(sample["valid"])
        return {**sample, "index": int(i), "labelled": labelled}
