"""slam.py's settings: the `sequence`, `slam`, `odometry` nodes and the run switches, checked once (one
line each, a CreamError) and frozen (conf/slam.yaml's `slam` node's schema: cream.settings.schemas)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig

from cream.errors import CreamError
from cream.settings.nodes import frozen_map, to_dict
from cream.settings.ranges import check_pose_keys
from cream.typed import require_number

SOURCES = ("synthetic", "tum", "kitti_odometry", "bag")
TOPICS = ("colour", "depth", "camera_info")  # bag: sequence.topics
GAZES = ("sweep", "objects")  # synthetic: the camera gazes of cream.data.synthetic (WorldSpec.gaze)


@dataclass(frozen=True, kw_only=True)
class VocabularyParams:
    """What a built vocabulary depends on besides its images (all of it goes into the cache key)."""

    k: int = 10  # branching factor
    levels: int = 5  # depth L (ORB-SLAM's standard one: k=10, L=6, about 1M words)
    images: int = 300  # training images sampled evenly from the split
    features: int = 1000  # ORB keypoints per image
    scale_factor: float = 1.2  # ORB pyramid, as ORB-SLAM's extractor
    pyramid: int = 8  # ORB pyramid levels
    fast: int = 7  # FAST threshold (ORB-SLAM's minThFAST: it keeps weak corners where strong ones are few)
    iterations: int = 20  # k-majority iterations per node, at most
    seed: int = 0


@dataclass(frozen=True, kw_only=True)
class SequenceSettings:
    """The `sequence` node: which source and, per source, where its frames are (conf/slam.yaml)."""

    source: str
    root: str | None = None  # tum, kitti_odometry, bag
    name: str | None = None
    intrinsics: tuple[float, ...] | None = None  # tum, bag: [fx, fy, cx, cy]
    depth_scale: float = 5000.0  # tum
    max_dt: float = 0.02  # tum, bag
    topics: tuple[str | None, ...] = (None, None, None)  # bag: colour, depth, camera_info (None: by type)
    pose_topic: str | None = None  # bag: the ground truth's Odometry or tf topic (None: no ground truth)
    pose_frames: tuple[str, str] | None = None  # bag: tf [parent, child] (None: an Odometry's own)
    pose_frame_convention: str = "optical"  # bag: the child frame's axes, optical or body (REP 103)
    pose_max_gap: float = 0.1  # bag: the longest gap between pose messages interpolated across, seconds
    limit: int | None = None
    seed: int = 0  # synthetic
    split: str = "test"
    scene: int = 0
    height: int = 120
    width: int = 160
    frames: int = 60
    fps: float = 30.0
    gaze: str = "objects"


@dataclass(frozen=True, kw_only=True)
class OdometrySettings:
    """The `odometry` node (slam.backend=odometry); None: the network's depth cap, the source's speed."""

    method: str
    min_depth: float
    max_depth: float | None
    max_depth_diff: float
    max_speed: float | None


@dataclass(frozen=True, kw_only=True)
class SlamSettings:
    ckpt: str | None
    log_dir: str
    output_dir: str
    sequence: SequenceSettings
    backend: str  # slam.backend: auto or a backend name
    vocabulary: str | None  # slam.vocabulary: a given ORBvoc.txt
    vocab_cache: str
    vocab: VocabularyParams
    orb: Mapping[str, Any]  # slam.orb: OrbExtractor values given (None: scaled)
    timeout_s: float | None
    odometry: OdometrySettings
    mono: bool
    gt_depth: bool
    ate_max_dt: float
    scale_window: int
    dataset: Mapping[str, Any]  # the built vocabulary's training images when the checkpoint has none


def sequence_settings(node: Mapping[str, Any]) -> SequenceSettings:
    """A `sequence` node (a config node or a dict; keys a source does not read may be left out), checked."""
    cfg = dict(to_dict(node))
    source = cfg.get("source")
    if source not in SOURCES:
        raise CreamError(f"unknown sequence.source '{source}' (valid: {', '.join(sorted(SOURCES))})")
    for key in ("frames", "limit") if source == "synthetic" else ("limit",):
        value = cfg.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 2):
            raise CreamError(
                f"sequence.{key} must be an integer >= 2 (odometry needs two frames), got {value!r} "
                f"(e.g. sequence.{key}=60)"
            )
    given: dict[str, Any] = {"source": source, "limit": cfg.get("limit") or None}
    if source == "synthetic":
        gaze = str(cfg.get("gaze", "objects"))
        if gaze not in GAZES:
            raise CreamError(f"unknown sequence.gaze '{gaze}' (valid: {', '.join(GAZES)})")
        given |= {k: int(cfg[k]) for k in ("seed", "height", "width", "frames", "scene")}
        given |= {"fps": float(cfg["fps"]), "split": str(cfg["split"]), "gaze": gaze}
    else:
        given |= {"root": str(cfg["root"]), "name": str(cfg["name"] or "")}
    if source == "tum":
        scale = require_number(
            cfg["depth_scale"], "sequence.depth_scale", gt=0, hint="PNG value / it = metres"
        )
        intrinsics = tuple(float(v) for v in cfg["intrinsics"]) if cfg.get("intrinsics") else None
        given |= {"depth_scale": float(scale), "max_dt": float(cfg["max_dt"]), "intrinsics": intrinsics}
    if source == "bag":
        topics = dict(cfg.get("topics") or {})
        for key in TOPICS:
            topic = topics.get(key)
            if topic is not None and (not isinstance(topic, str) or topic[:1] != "/"):
                raise CreamError(
                    f"sequence.topics.{key} must be a topic name starting with '/', got {topic!r} "
                    "(null: found by message type)"
                )
        if not given["name"]:
            raise CreamError(
                "sequence.name must name the bag under sequence.root (file.bag, a folder, file.mcap)"
            )
        max_dt = require_number(cfg["max_dt"], "sequence.max_dt", gt=0, hint="seconds")
        intrinsics = tuple(float(v) for v in cfg["intrinsics"]) if cfg.get("intrinsics") else None
        given |= {"max_dt": max_dt, "intrinsics": intrinsics, "topics": tuple(topics.get(k) for k in TOPICS)}
        check_pose_keys(cfg, "sequence")
        gap = require_number(cfg.get("pose_max_gap", 0.1), "sequence.pose_max_gap", ge=0, hint="seconds")
        frames = cfg.get("pose_frames")
        given |= {
            "pose_topic": cfg.get("pose_topic"),
            "pose_frames": None if not frames else (str(frames[0]), str(frames[1])),
            "pose_frame_convention": str(cfg.get("pose_frame_convention") or "optical"),
            "pose_max_gap": gap,
        }
    return SequenceSettings(**given)


def slam_settings(cfg: DictConfig) -> SlamSettings:
    """The whole of slam.py's config, checked."""
    o, s = cfg.odometry, cfg.slam
    return SlamSettings(
        ckpt=cfg.ckpt,
        log_dir=str(cfg.paths.log_dir),
        output_dir=str(cfg.paths.output_dir),
        sequence=sequence_settings(cfg.sequence),
        backend=str(s.backend),
        vocabulary=None if not s.vocabulary else str(s.vocabulary),
        vocab_cache=str(s.vocab_cache),
        vocab=VocabularyParams(**to_dict(s.vocab)),
        orb=frozen_map(s.orb),
        timeout_s=s.timeout_s,
        odometry=OdometrySettings(
            method=o.method,
            min_depth=float(o.min_depth),
            max_depth=None if not o.max_depth else float(o.max_depth),
            max_depth_diff=float(o.max_depth_diff),
            max_speed=None if not o.max_speed else float(o.max_speed),
        ),
        mono=bool(cfg.mono),
        gt_depth=bool(cfg.gt_depth),
        ate_max_dt=float(cfg.ate_max_dt),
        scale_window=int(cfg.scale_window),
        dataset=frozen_map(cfg.dataset),
    )
