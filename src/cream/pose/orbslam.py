"""An RGB-D sequence ORB-SLAM2 reads directly: TUM-style folder, associations, settings YAML, command line."""

from __future__ import annotations

import shlex
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from cream.errors import CreamError
from cream.io import atomic_write_bytes

UINT16_MAX = 65535


def depth_factor(max_depth: float) -> float:
    """Largest 'nice' DepthMapFactor whose 16-bit range covers max_depth (TUM's 5000 covers 13.1 m)."""
    for factor in (5000.0, 2000.0, 1000.0, 500.0, 256.0, 200.0, 100.0):
        if max_depth * factor <= UINT16_MAX:
            return factor
    raise CreamError(f"max depth {max_depth} m does not fit a 16-bit PNG at 1 cm steps")


def encode_depth_png(depth: np.ndarray, factor: float) -> bytes:
    """Metres -> 16-bit PNG of depth x factor; 0 (invalid) where not finite or <= 0."""
    d = np.nan_to_num(np.asarray(depth, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    raw = np.clip(np.round(d * factor), 0, UINT16_MAX).astype(np.uint16)
    ok, buf = cv2.imencode(".png", raw)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def settings_yaml(
    K: np.ndarray, width: int, height: int, fps: float, factor: float, bf: float, th_depth: float
) -> str:
    """ORB-SLAM2 RGB-D settings in OpenCV FileStorage YAML (the keys its Tracking and Viewer read)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return f"""%YAML:1.0
# Written by cream slam.py: predicted depth as the RGB-D sensor (images are already undistorted).
Camera.fx: {fx:.6f}
Camera.fy: {fy:.6f}
Camera.cx: {cx:.6f}
Camera.cy: {cy:.6f}
Camera.k1: 0.0
Camera.k2: 0.0
Camera.p1: 0.0
Camera.p2: 0.0
Camera.width: {width}
Camera.height: {height}
Camera.fps: {fps:.3f}
# IR projector baseline times fx (used to turn depth into a virtual right view and for the close/far split)
Camera.bf: {bf:.6f}
# 1: images are RGB
Camera.RGB: 1
# Close/far threshold, in baselines: points closer than ThDepth * baseline are 'close'
ThDepth: {th_depth:.3f}
# Stored value / DepthMapFactor = metres
DepthMapFactor: {factor:.1f}
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
Viewer.KeyFrameSize: 0.05
Viewer.KeyFrameLineWidth: 1
Viewer.GraphLineWidth: 0.9
Viewer.PointSize: 2
Viewer.CameraSize: 0.08
Viewer.CameraLineWidth: 3
Viewer.ViewpointX: 0
Viewer.ViewpointY: -0.7
Viewer.ViewpointZ: -1.8
Viewer.ViewpointF: 500
"""


def orbslam_command(folder: Path, yaml: Path) -> str:
    return (
        f"./Examples/RGB-D/rgbd_tum Vocabulary/ORBvoc.txt {shlex.quote(str(yaml))} "
        f"{shlex.quote(str(folder))} {shlex.quote(str(folder / 'associations.txt'))}"
    )


def write_orbslam_folder(
    folder: str | Path,
    frames: Iterable[tuple[np.ndarray, np.ndarray]],
    timestamps: np.ndarray,
    K: np.ndarray,
    fps: float,
    max_depth: float,
    baseline_m: float = 0.0,
) -> dict:
    """Write rgb/, depth/, rgb.txt, depth.txt, associations.txt, orbslam2.yaml and run_orbslam2.sh."""
    folder = Path(folder)
    factor = depth_factor(max_depth)
    names, size = [], None
    for t, (rgb, depth) in zip(timestamps, frames, strict=True):  # (RGB uint8, depth metres) per frame
        name = f"{t:.6f}.png"
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
        if not ok:
            raise RuntimeError("PNG encoding failed")
        atomic_write_bytes(folder / "rgb" / name, buf.tobytes())
        atomic_write_bytes(folder / "depth" / name, encode_depth_png(depth, factor))
        names.append((t, name))
        size = rgb.shape[:2]
    if size is None:
        raise CreamError("the sequence has no frames")
    header = "# written by cream slam.py\n# timestamp filename\n"
    for sub in ("rgb", "depth"):
        lines = "".join(f"{t:.6f} {sub}/{n}\n" for t, n in names)
        atomic_write_bytes(folder / f"{sub}.txt", (header + lines).encode())
    assoc = "".join(f"{t:.6f} rgb/{n} {t:.6f} depth/{n}\n" for t, n in names)
    atomic_write_bytes(folder / "associations.txt", assoc.encode())
    # A virtual 8 cm baseline (a Kinect's) unless the sequence has a real stereo one; ThDepth 40 baselines
    # = 3.2 m, as in ORB-SLAM2's TUM settings.
    bf = K[0, 0] * (baseline_m or 0.08)
    yaml = folder / "orbslam2.yaml"
    atomic_write_bytes(yaml, settings_yaml(K, size[1], size[0], fps, factor, bf, 40.0).encode())
    command = orbslam_command(folder, yaml)
    script = (
        f"#!/bin/sh\n# run from the ORB_SLAM2 checkout; writes CameraTrajectory.txt (TUM format)\n{command}\n"
    )
    atomic_write_bytes(folder / "run_orbslam2.sh", script.encode())
    (folder / "run_orbslam2.sh").chmod(0o755)
    return {
        "folder": str(folder),
        "frames": len(names),
        "depth_map_factor": factor,
        "yaml": str(yaml),
        "command": command,
    }
