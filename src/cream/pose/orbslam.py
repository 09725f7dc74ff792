"""An RGB-D sequence ORB-SLAM2 and ORB-SLAM3 read directly: TUM-style folder, associations, the settings
(derived once from the camera, written as orbslam2.yaml and orbslam3.yaml) and ORB-SLAM2's command line; and
the checks of a sequence and its settings before ORB-SLAM3 runs on them (check_input)."""

from __future__ import annotations

import math
import shlex
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from cream.errors import CreamError
from cream.io import atomic_write_bytes
from cream.pose.vocabulary import orb_extractor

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


@dataclass(frozen=True, kw_only=True)
class OrbExtractor:
    """ORB-SLAM's ORBextractor.* keys. ORB-SLAM's own settings are tuned for 640x480 (1000 features, 8 levels
    of 1.2, FAST thresholds 20 then 7 where a cell has no corner); `scaled` keeps that at 640x480 and above
    and relaxes it on smaller frames, which otherwise find too few corners to initialise (at 160x120, about
    215 with FAST 20, where RGB-D initialisation needs more than 500)."""

    features: int = 1000
    scale_factor: float = 1.2
    levels: int = 8
    ini_fast: int = 20
    min_fast: int = 7

    @classmethod
    def scaled(cls, width: int, height: int, **given: float | int | None) -> OrbExtractor:
        """Parameters for a width x height frame; a value in `given` (not None) wins over the scaled one."""
        s = math.sqrt(width * height / (640 * 480))  # linear size relative to ORB-SLAM's 640x480
        factor = float(given.get("scale_factor") or cls.scale_factor)
        top = 64  # pixels: the shorter side of the pyramid's smallest level at least (640x480's is 134)
        levels = 1 + math.floor(math.log(max(min(width, height), 1) / top) / math.log(factor))
        auto = {
            "features": round(cls.features * max(1.0, s * s)),
            "scale_factor": factor,
            "levels": int(np.clip(levels, 1, 8)),
            "ini_fast": int(np.clip(round(cls.ini_fast * s), 8, cls.ini_fast)),
            "min_fast": int(np.clip(round(cls.min_fast * s), 3, cls.min_fast)),
        }
        return cls(**{k: type(v)(given[k]) if given.get(k) is not None else v for k, v in auto.items()})


@dataclass(frozen=True, kw_only=True)
class OrbSettings:
    """The camera facts ORB-SLAM2 and ORB-SLAM3 read, derived once (write_orbslam_folder) for both files."""

    K: np.ndarray
    width: int
    height: int
    fps: float
    depth_map_factor: float  # stored depth value / factor = metres
    bf: float  # baseline (metres) times fx
    th_depth: float  # close/far threshold in baselines
    extractor: OrbExtractor

    def yaml(self, version: int = 2) -> str:
        """OpenCV FileStorage YAML for ORB-SLAM`version` (2 or 3: the same keys, and ORB-SLAM3 also needs
        Camera.type, without which it stops with 'Not Supported Camera Sensor')."""
        if version not in (2, 3):
            raise ValueError(f"ORB-SLAM version {version}: 2 or 3")
        K, e = self.K, self.extractor
        camera = 'Camera.type: "PinHole"\n' if version == 3 else ""
        return f"""%YAML:1.0
# Written by cream slam.py: predicted depth as the RGB-D sensor (images are already undistorted).
{camera}Camera.fx: {K[0, 0]:.6f}
Camera.fy: {K[1, 1]:.6f}
Camera.cx: {K[0, 2]:.6f}
Camera.cy: {K[1, 2]:.6f}
Camera.k1: 0.0
Camera.k2: 0.0
Camera.p1: 0.0
Camera.p2: 0.0
Camera.width: {self.width}
Camera.height: {self.height}
Camera.fps: {self.fps:.3f}
# IR projector baseline times fx (used to turn depth into a virtual right view and for the close/far split)
Camera.bf: {self.bf:.6f}
# 1: images are RGB
Camera.RGB: 1
# Close/far threshold, in baselines: points closer than ThDepth * baseline are 'close'
ThDepth: {self.th_depth:.3f}
# Stored value / DepthMapFactor = metres
DepthMapFactor: {self.depth_map_factor:.1f}
# Scaled to the frame size (cream.pose.orbslam.OrbExtractor.scaled)
ORBextractor.nFeatures: {e.features}
ORBextractor.scaleFactor: {e.scale_factor}
ORBextractor.nLevels: {e.levels}
ORBextractor.iniThFAST: {e.ini_fast}
ORBextractor.minThFAST: {e.min_fast}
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


# ORB-SLAM3's Tracking initialises RGB-D from one frame with more than 500 keypoints, and monocular from two
# frames with more than 100 each (their matches then need parallax)
MIN_KEYPOINTS = {"rgbd": 500, "mono": 100}
SENSOR_NAMES = {"rgbd": "RGB-D", "mono": "monocular"}
MIN_FRAMES = 3  # one frame initialises RGB-D; the ATE needs three poses
PROBE_FRAMES = 5  # the first frames whose keypoints the settings check counts


# --------------------------------------------------------------------- checks before ORB-SLAM3 starts
def check_camera(K: np.ndarray, width: int, height: int, sequence: str) -> None:
    """ORB-SLAM3's PinHole model: fx, fy > 0, no skew, the principal point inside the frame."""
    K = np.asarray(K, np.float64)
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    problem = None
    if K.shape != (3, 3) or not np.isfinite(K).all():
        problem = "its intrinsics are not a finite 3x3 matrix"
    elif not np.allclose(K[2], [0, 0, 1]) or abs(K[1, 0]) > 1e-9:
        problem = f"its K is not a pinhole matrix (bottom row {K[2].tolist()}, K[1,0]={K[1, 0]})"
    elif fx <= 0 or fy <= 0:
        problem = f"its focal lengths fx={fx}, fy={fy} are not positive"
    elif abs(skew) > 1e-6 * fx:
        problem = f"its K has skew {skew:g} (K[0,1]); ORB-SLAM3's PinHole model has none"
    elif not (0 <= cx < width and 0 <= cy < height):
        problem = f"its principal point ({cx:g}, {cy:g}) lies outside the {width}x{height} frame"
    if problem:
        raise CreamError(
            f"sequence {sequence}: a camera ORB-SLAM3 cannot take: {problem}; rectify the frames to a "
            "zero-skew pinhole camera (or fix sequence.intrinsics / calib.txt), or use slam.backend=odometry"
        )


def keypoints(rgb: np.ndarray, e: OrbExtractor) -> int:
    """ORB keypoints OpenCV finds with ORB-SLAM's extractor settings at its first FAST threshold (ORB-SLAM3
    falls back to minThFAST only in grid cells with no corner: this is close to, a bit under, its count)."""
    orb = orb_extractor(e.features, e.scale_factor, e.levels, e.ini_fast)
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    return len(orb.detect(grey, None))


def check_input(
    sequence: str, frames: list[np.ndarray], n_frames: int, K: np.ndarray, e: OrbExtractor, sensors: list[str]
) -> dict[str, int]:
    """Refuse, one line each, a run that cannot initialise; `frames`: the first PROBE_FRAMES RGB frames.
    Returns the keypoint counts of those frames, {'min': .., 'max': ..}."""
    if n_frames < MIN_FRAMES:
        raise CreamError(
            f"sequence {sequence} has {n_frames} frame(s): ORB-SLAM3 needs at least {MIN_FRAMES} (one to "
            "initialise RGB-D, two for monocular, three poses for the ATE): use a longer sequence "
            "(sequence.frames / sequence.limit)"
        )
    h, w = frames[0].shape[:2]
    check_camera(K, w, h, sequence)
    need = max(MIN_KEYPOINTS[s] for s in sensors)
    which = " and ".join(SENSOR_NAMES[s] for s in sensors if MIN_KEYPOINTS[s] == need)
    if e.features <= need:
        raise CreamError(
            f"slam.orb.features={e.features}: ORB-SLAM3 keeps at most that many keypoints per frame and its "
            f"{which} initialisation needs more than {need}: set slam.orb.features above {need} (null: "
            f"scaled to the frame, {OrbExtractor.scaled(w, h).features} at {w}x{h})"
        )
    counts = [keypoints(f, e) for f in frames]
    if max(counts) <= need:
        raise CreamError(
            f"sequence {sequence} at {w}x{h}: ORB finds at most {max(counts)} keypoints in its first "
            f"{len(counts)} frames (nFeatures {e.features}, nLevels {e.levels}, iniThFAST {e.ini_fast}) and "
            f"ORB-SLAM3's {which} initialisation needs more than {need}: use larger frames (e.g. "
            "sequence.height=240 sequence.width=320) or lower slam.orb.ini_fast / slam.orb.levels=null"
        )
    return {"min": min(counts), "max": max(counts)}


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
    gt_depths: Iterable[np.ndarray] | None = None,
    extractor: OrbExtractor | None = None,
) -> dict:
    """Write rgb/, depth/, rgb.txt, depth.txt, associations.txt, orbslam2.yaml, orbslam3.yaml and
    run_orbslam2.sh; with gt_depths also depth_gt/ and associations_gt.txt (the same factor). `extractor`:
    the ORBextractor values (None: OrbExtractor.scaled to the frame size)."""
    folder = Path(folder)
    factor = depth_factor(max_depth)
    names, size = [], None
    gt = iter(gt_depths) if gt_depths is not None else None
    for t, (rgb, depth) in zip(timestamps, frames, strict=True):  # (RGB uint8, depth metres) per frame
        name = f"{t:.6f}.png"
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
        if not ok:
            raise RuntimeError("PNG encoding failed")
        atomic_write_bytes(folder / "rgb" / name, buf.tobytes())
        atomic_write_bytes(folder / "depth" / name, encode_depth_png(depth, factor))
        if gt is not None:
            atomic_write_bytes(folder / "depth_gt" / name, encode_depth_png(next(gt), factor))
        names.append((t, name))
        size = rgb.shape[:2]
    if size is None:
        raise CreamError("the sequence has no frames")
    header = "# written by cream slam.py\n# timestamp filename\n"
    for sub in ("rgb", "depth"):
        lines = "".join(f"{t:.6f} {sub}/{n}\n" for t, n in names)
        atomic_write_bytes(folder / f"{sub}.txt", (header + lines).encode())
    for suffix, sub in (("", "depth"), ("_gt", "depth_gt")) if gt is not None else (("", "depth"),):
        assoc = "".join(f"{t:.6f} rgb/{n} {t:.6f} {sub}/{n}\n" for t, n in names)
        atomic_write_bytes(folder / f"associations{suffix}.txt", assoc.encode())
    # A virtual 8 cm baseline (a Kinect's) unless the sequence has a real stereo one; ThDepth 40 baselines
    # = 3.2 m, as in ORB-SLAM2's TUM settings.
    settings = OrbSettings(
        K=np.asarray(K, np.float64),
        width=size[1],
        height=size[0],
        fps=float(fps),
        depth_map_factor=factor,
        bf=float(K[0, 0] * (baseline_m or 0.08)),
        th_depth=40.0,
        extractor=extractor or OrbExtractor.scaled(size[1], size[0]),
    )
    yaml = folder / "orbslam2.yaml"
    atomic_write_bytes(yaml, settings.yaml(2).encode())
    atomic_write_bytes(folder / "orbslam3.yaml", settings.yaml(3).encode())
    command = orbslam_command(folder, yaml)
    script = (
        f"#!/bin/sh\n# run from the ORB_SLAM2 checkout; writes CameraTrajectory.txt (TUM format)\n{command}\n"
    )
    atomic_write_bytes(folder / "run_orbslam2.sh", script.encode())
    (folder / "run_orbslam2.sh").chmod(0o755)
    return {
        "folder": str(folder),
        "frames": len(names),
        "size": [size[0], size[1]],
        "depth_map_factor": factor,
        "yaml": str(yaml),
        "orbslam3_yaml": str(folder / "orbslam3.yaml"),
        "associations_gt": str(folder / "associations_gt.txt") if gt is not None else None,
        "extractor": asdict(settings.extractor),
        "command": command,
    }
