"""Frame-to-frame odometry: OpenCV 5's dense RGB-D odometry (metric) and an essential-matrix monocular
baseline (unit-length steps: its scale is unobservable, so it is scored after a Sim(3) alignment).

A frame where the odometry fails ("loses track") is reported, keeps the last pose, and the run goes on.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

from cream.errors import CreamError
from cream.pose.trajectory import Trajectory

log = logging.getLogger(__name__)
# rgbd: photometric + geometric (ICP) terms, the most accurate with good depth; rgb: photometric only, the
# depth just warps the image, which tolerates a weak network's depth better (docs/slam.md); icp: depth only.
METHODS = {"rgb": "RGB", "rgbd": "RGB_DEPTH", "icp": "DEPTH"}


@dataclass
class OdometryRun:
    trajectory: Trajectory
    lost: list[int] = field(default_factory=list)  # frame indices where tracking failed
    seconds: float = 0.0  # time spent in the odometry itself (not reading or predicting)

    @property
    def frames(self) -> int:  # one pose per frame of the sequence
        return len(self.trajectory)

    @property
    def fps(self) -> float:
        return (len(self.trajectory) - 1) / self.seconds if self.seconds > 0 else float("nan")

    def summary(self) -> dict:
        return {
            "frames": len(self.trajectory),
            "lost": len(self.lost),
            "lost_frames": self.lost,
            "fps": self.fps,
        }


def _gray(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def _plausible(Rt: np.ndarray, max_step: float) -> bool:
    return bool(np.isfinite(Rt).all() and np.linalg.norm(Rt[:3, 3]) <= max_step)


def _steps(timestamps: np.ndarray, max_speed: float) -> np.ndarray:
    """Largest plausible step (metres) into each frame: max_speed times the time since the previous frame
    (at least one median frame interval, so equal or disordered stamps do not reject every motion)."""
    dt = np.diff(np.asarray(timestamps, np.float64), prepend=np.nan)
    median = float(np.nanmedian(dt)) if len(dt) > 1 else 1.0
    floor = median if np.isfinite(median) and median > 0 else 1.0
    return max_speed * np.where(np.isfinite(dt), np.maximum(dt, floor), floor)


def _run(
    frames: Iterable,
    timestamps: np.ndarray,
    start: np.ndarray,
    step: Callable[[object, object], np.ndarray | None],
    max_step: np.ndarray,
    what: str,
) -> OdometryRun:
    """Chain relative motions: `step(prev, cur)` gives prev-to-cur point transform (None if lost, or if it
    moves farther than max_step[i] metres into frame i)."""
    poses, lost, spent, prev = [np.asarray(start, np.float64)], [], 0.0, None
    for i, cur in enumerate(frames):
        if prev is not None:
            tic = time.perf_counter()
            Rt = step(prev, cur)
            spent += time.perf_counter() - tic
            if Rt is None or not _plausible(Rt, max_step[min(i, len(max_step) - 1)]):
                lost.append(i)
                log.warning(
                    "%s odometry lost track at frame %d (t=%.3f): keeping the last pose",
                    what,
                    i,
                    timestamps[i],
                )
                poses.append(poses[-1].copy())
            else:  # Rt maps points of the previous camera into the current one
                poses.append(poses[-1] @ np.linalg.inv(Rt))
        prev = cur
    if len(poses) != len(timestamps):
        raise CreamError(f"{what} odometry got {len(poses)} frames for {len(timestamps)} timestamps")
    return OdometryRun(Trajectory(np.asarray(timestamps, np.float64), np.stack(poses)), lost, spent)


def rgbd_odometry(
    rgbs: Iterable[np.ndarray],
    depths: Iterable[np.ndarray],
    K: np.ndarray,
    timestamps: np.ndarray,
    start: np.ndarray | None = None,
    method: str = "rgbd",
    min_depth: float = 0.1,
    max_depth: float = 10.0,
    max_speed: float = 3.0,
    max_depth_diff: float = 0.07,
) -> OdometryRun:
    """OpenCV RGB-D odometry (cv2.Odometry: dense photometric and/or geometric), RGB uint8 + depth metres.
    A step faster than max_speed (m/s) over its frame interval counts as lost track."""
    if method not in METHODS:
        raise CreamError(f"unknown odometry method '{method}' (valid: {', '.join(METHODS)})")
    settings = cv2.OdometrySettings()
    settings.setCameraMatrix(np.asarray(K, np.float32))
    settings.setMinDepth(float(min_depth))
    settings.setMaxDepth(float(max_depth))
    max_step = _steps(timestamps, max_speed)
    settings.setMaxTranslation(float(np.max(max_step)))
    settings.setMaxDepthDiff(float(max_depth_diff))  # metres: larger depth disagreements are not ICP matches
    odo = cv2.Odometry(getattr(cv2, f"OdometryType_{METHODS[method]}"), settings, cv2.OdometryAlgoType_COMMON)

    def step(a, b):
        if method == "icp":
            ok, Rt = odo.compute(a[1], b[1])
        else:
            ok, Rt = odo.compute(a[1], a[0], b[1], b[0])
        return Rt if ok else None

    def frames():
        for rgb, depth in zip(rgbs, depths, strict=True):
            d = np.where(np.isfinite(depth), depth, 0).astype(np.float32)
            yield _gray(rgb), d

    start = np.eye(4) if start is None else start
    return _run(frames(), timestamps, start, step, max_step, f"RGB-D ({method})")


def _relative_pose(a: np.ndarray, b: np.ndarray, K: np.ndarray, max_corners: int, min_inliers: int):
    """(Rt with unit translation | None if it fails, median parallax in pixels) from grey frame a to b."""
    pts = cv2.goodFeaturesToTrack(a, max_corners, 0.01, 5)
    if pts is None or len(pts) < min_inliers:
        return None, 0.0
    nxt, status, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, None)
    good = status.ravel() == 1
    p0, p1 = pts[good].reshape(-1, 2), nxt[good].reshape(-1, 2)
    if len(p0) < min_inliers:
        return None, 0.0
    parallax = float(np.median(np.linalg.norm(p1 - p0, axis=1)))
    E, mask = cv2.findEssentialMat(p0, p1, K, cv2.RANSAC, 0.999, 1.0)
    if E is None or E.shape != (3, 3):
        return None, parallax
    n, R, t, _ = cv2.recoverPose(E, p0, p1, K, mask=mask.copy())  # it overwrites its mask
    Rt = np.eye(4)
    if n >= min_inliers:
        Rt[:3, :3], Rt[:3, 3] = R, t.ravel() / max(np.linalg.norm(t), 1e-12)
        return Rt, parallax
    inliers = mask.ravel() > 0
    if inliers.sum() < min_inliers:
        return None, parallax
    # Every match fits E but few triangulate in front of both cameras: the motion is (nearly) a pure
    # rotation, which the bearing vectors give directly (Kabsch); the translation is left at zero.
    Kinv = np.linalg.inv(K)
    b0, b1 = (Kinv @ np.c_[p, np.ones(len(p))].T for p in (p0[inliers], p1[inliers]))
    b0, b1 = b0 / np.linalg.norm(b0, axis=0), b1 / np.linalg.norm(b1, axis=0)
    U, _, Vt = np.linalg.svd(b1 @ b0.T)
    Rt[:3, :3] = U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt
    return Rt, parallax


def mono_odometry(
    rgbs: Iterable[np.ndarray],
    K: np.ndarray,
    timestamps: np.ndarray,
    start: np.ndarray | None = None,
    min_parallax: float = 1.5,
    max_corners: int = 500,
    min_inliers: int = 12,
) -> OdometryRun:
    """Monocular baseline: corners of a keyframe tracked (KLT) into each frame; once their median parallax
    reaches min_parallax pixels, the essential matrix (RANSAC) and recoverPose give the motion and the frame
    becomes the keyframe. Each keyframe step has unit length (two views give only the direction), so the
    scale is arbitrary and drifts; frames in between keep the keyframe's pose."""
    K = np.asarray(K, np.float64)
    poses, lost, spent = [], [], 0.0
    key = key_pose = None
    for i, rgb in enumerate(rgbs):
        cur = _gray(rgb)
        if key is None:
            key, key_pose = cur, np.asarray(np.eye(4) if start is None else start, np.float64)
            poses.append(key_pose)
            continue
        tic = time.perf_counter()
        Rt, parallax = _relative_pose(key, cur, K, max_corners, min_inliers)
        spent += time.perf_counter() - tic
        if parallax < min_parallax and (Rt is not None or parallax > 0):
            poses.append(key_pose)  # too little motion to tell yet: wait for more parallax
        elif Rt is None:
            lost.append(i)
            log.warning(
                "monocular odometry lost track at frame %d (t=%.3f): keeping the last pose", i, timestamps[i]
            )
            poses.append(key_pose)
            key = cur  # start again from here
        else:
            key, key_pose = cur, key_pose @ np.linalg.inv(Rt)
            poses.append(key_pose)
    if len(poses) != len(timestamps):
        raise CreamError(f"monocular odometry got {len(poses)} frames for {len(timestamps)} timestamps")
    return OdometryRun(Trajectory(np.asarray(timestamps, np.float64), np.stack(poses)), lost, spent)
