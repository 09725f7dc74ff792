"""Geometric and photometric transforms of RGB-D frames, with OpenCV and numpy.

Every geometric step updates the intrinsics K of the image (pixel-centre convention: pixel i covers
[i - 0.5, i + 0.5], so a resize by s maps c to (c + 0.5) * s - 0.5). Depth is resized and warped with nearest
neighbour only: a depth value is always one that was measured, never a blend across a hole or an edge.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass, replace

import cv2
import numpy as np


@dataclass
class Frame:
    """One RGB-D frame: rgb (H,W,3) uint8 or float32 in [0, 1], depth (H,W) metres with 0 = invalid."""

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray | None = None  # (3,3) intrinsics of rgb
    _: KW_ONLY  # the fields below take keywords
    pose: np.ndarray | None = None  # (4,4) camera-to-world


MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])  # x -> -x: the camera frame of a horizontally flipped image


@dataclass
class AugmentSpec:
    scale: tuple[float, float] = (1.0, 1.15)  # random zoom before the crop (K updated; depth kept metric)
    hflip: bool = True
    rotate_deg: float = 2.5  # uniform in [-rotate_deg, rotate_deg], about the principal point
    _: KW_ONLY  # the fields below take keywords
    brightness: float = 0.2  # factors uniform in [1 - x, 1 + x]
    contrast: float = 0.2
    saturation: float = 0.2
    gamma: float = 0.1


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)


def nearest_resize(depth: np.ndarray, h: int, w: int) -> np.ndarray:
    """Nearest-neighbour resize sampling each output pixel centre: no new depth values appear."""
    rows = np.minimum(((np.arange(h) + 0.5) * depth.shape[0] / h).astype(np.int64), depth.shape[0] - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * depth.shape[1] / w).astype(np.int64), depth.shape[1] - 1)
    return depth[rows[:, None], cols[None, :]]


def resize_image(rgb: np.ndarray, h: int, w: int) -> np.ndarray:
    if rgb.shape[:2] == (h, w):
        return rgb
    shrink = h < rgb.shape[0] and w < rgb.shape[1]
    return cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def scale_K(K: np.ndarray | None, sx: float, sy: float) -> np.ndarray | None:
    if K is None:
        return None
    K = K.copy()
    K[0, 0], K[0, 1], K[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
    K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return K


def resize(f: Frame, h: int, w: int, depth_too: bool = True) -> Frame:
    """Resize rgb (area/linear) and, if depth_too, depth (nearest); K follows the image."""
    sx, sy = w / f.rgb.shape[1], h / f.rgb.shape[0]
    depth = nearest_resize(f.depth, h, w) if depth_too else f.depth
    return replace(f, rgb=resize_image(f.rgb, h, w), depth=depth, K=scale_K(f.K, sx, sy))


def crop(f: Frame, top: int, left: int, h: int, w: int) -> Frame:
    K = None
    if f.K is not None:
        K = f.K.copy()
        K[0, 2] -= left
        K[1, 2] -= top
    rows, cols = slice(top, top + h), slice(left, left + w)
    return replace(f, rgb=f.rgb[rows, cols], depth=f.depth[rows, cols], K=K)


def hflip(f: Frame) -> Frame:
    """Mirror left-right. The pose becomes T @ diag(-1, 1, 1, 1): back-projecting the mirrored pixel with the
    new K and pose still gives the same world point (an improper but consistent camera)."""
    K = pose = None
    if f.K is not None:
        K = f.K.copy()
        K[0, 2] = f.rgb.shape[1] - 1 - K[0, 2]
    if f.pose is not None:
        pose = f.pose @ MIRROR
    return Frame(
        rgb=np.ascontiguousarray(f.rgb[:, ::-1]), depth=np.ascontiguousarray(f.depth[:, ::-1]), K=K, pose=pose
    )


def rotate(f: Frame, degrees: float) -> Frame:
    """Roll the camera about its optical axis: the homography K R K^-1 is exact for any K, leaves K and depth
    (the z coordinate) unchanged, and moves the pose by the roll. Pixels from outside become invalid."""
    if f.K is None or degrees == 0:
        return f
    a = math.radians(degrees)
    R = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    H = f.K @ R @ np.linalg.inv(f.K)
    size = (f.rgb.shape[1], f.rgb.shape[0])
    rgb = cv2.warpPerspective(f.rgb, H, size, flags=cv2.INTER_LINEAR, borderValue=0)
    depth = cv2.warpPerspective(f.depth, H, size, flags=cv2.INTER_NEAREST, borderValue=0)
    pose = None
    if f.pose is not None:
        undo = np.eye(4)
        undo[:3, :3] = R.T
        pose = f.pose @ undo
    return replace(f, rgb=rgb, depth=depth, pose=pose)


def jitter(rgb: np.ndarray, rng: np.random.Generator, spec: AugmentSpec) -> np.ndarray:
    """Brightness, contrast, saturation and gamma on a float image in [0, 1] (random order is not needed at
    these small amplitudes)."""

    def factor(x: float) -> float:
        return float(rng.uniform(1 - x, 1 + x)) if x > 0 else 1.0

    out = rgb * np.float32(factor(spec.brightness))
    mean = out.mean()
    out = (out - mean) * np.float32(factor(spec.contrast)) + mean
    grey = out @ np.array([0.299, 0.587, 0.114], np.float32)
    out = (out - grey[..., None]) * np.float32(factor(spec.saturation)) + grey[..., None]
    out = np.clip(out, 0.0, 1.0)
    return out ** np.float32(factor(spec.gamma)) if spec.gamma > 0 else out


def train_transform(f: Frame, h: int, w: int, spec: AugmentSpec, rng: np.random.Generator) -> Frame:
    """Random zoom + crop to (h, w), flip, small roll, colour jitter; rgb comes back float32 in [0, 1]."""
    s = float(rng.uniform(*spec.scale))
    big_h, big_w = max(h, round(h * s)), max(w, round(w * s))
    f = resize(f, big_h, big_w)
    f = crop(f, int(rng.integers(0, big_h - h + 1)), int(rng.integers(0, big_w - w + 1)), h, w)
    if spec.hflip and rng.random() < 0.5:
        f = hflip(f)
    if spec.rotate_deg > 0:
        f = rotate(f, float(rng.uniform(-spec.rotate_deg, spec.rotate_deg)))
    rgb = np.ascontiguousarray(f.rgb, dtype=np.float32) / np.float32(255)
    return replace(f, rgb=jitter(rgb, rng, spec), depth=np.ascontiguousarray(f.depth))


def eval_transform(f: Frame, h: int, w: int) -> Frame:
    """The network input at (h, w); the ground truth stays at its native resolution (never resized)."""
    f = resize(f, h, w, depth_too=False)
    return replace(f, rgb=np.ascontiguousarray(f.rgb, dtype=np.float32) / np.float32(255))
