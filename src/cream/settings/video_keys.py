"""regime.video.* (the video and video_kd regimes): checked against the regime and the dataset, and frozen.

One line per mistake (a CreamError naming the key and a fix): the offsets must be distinct non-zero integers,
the smoothness and teacher weights finite and >= 0, the poses `net` or `given`, and the dataset one whose
training split is ordered frames of known cameras; a window longer than the dataset's scenes is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cream.errors import CreamError
from cream.regime_table import REGIMES
from cream.settings.ranges import names_a_bag
from cream.typed import is_int, require_number

POSES = ("net", "given")  # regime.video.poses: the pose network, or the dataset's camera poses
# datasets whose training split is ordered frames with their intrinsics and camera-to-world poses
SEQUENCE_DATASETS = ("synthetic", "tum", "kitti", "bag")  # bag: its poses with dataset.pose_topic
VIDEO_REGIMES = " and ".join(n for n, s in REGIMES.items() if s.self_supervised)  # "video and video_kd"


@dataclass(frozen=True, kw_only=True)
class VideoSettings:
    """What the video regimes read of regime.video (the DataModule its offsets, the module the rest)."""

    offsets: tuple[int, ...]
    smoothness: float
    poses: str
    teacher_weight: float


def window_span(offsets: tuple[int, ...] | list[int]) -> int:
    """Frames a window of these offsets covers, the target included."""
    return max(0, *offsets) - min(0, *offsets) + 1


def check_offsets(offsets: Any) -> tuple[int, ...]:
    values = list(offsets) if isinstance(offsets, list | tuple) or hasattr(offsets, "__iter__") else None
    good = (
        values is not None
        and not isinstance(offsets, str)
        and len(values) > 0
        and all(is_int(o) and o != 0 for o in values)
        and len(set(values)) == len(values)
    )
    if not good:
        shown = values if values is not None and not isinstance(offsets, str) else offsets
        raise CreamError(
            f"regime.video.offsets must be a non-empty list of distinct non-zero integers (source frames "
            f"relative to the target), got {shown!r}: e.g. regime.video.offsets=[-1,1]"
        )
    return tuple(values)


def check_video(regime: Any, dataset: Any) -> VideoSettings | None:
    """The typed regime node's video keys against its regime and the (typed) dataset node."""
    spec, video = REGIMES[regime.name], regime.get("video")
    if not spec.self_supervised:
        if video is not None:
            raise CreamError(
                f"regime.video.* applies to {VIDEO_REGIMES} only, not to {regime.name}: drop it, or choose "
                "regime=video"
            )
        return None
    if video is None:
        raise CreamError(f"regime {regime.name} needs regime.video (conf/regime/{regime.name}.yaml sets it)")
    offsets = check_offsets(video.offsets)
    smoothness = require_number(video.smoothness, "regime.video.smoothness", ge=0, example="0.001")
    weight = require_number(video.teacher_weight, "regime.video.teacher_weight", ge=0, example="0.1")
    if video.poses not in POSES:
        raise CreamError(
            f"regime.video.poses must be net (a pose network trained with the student) or given (the "
            f"dataset's camera poses), got {video.poses!r}"
        )
    if spec.poses is not None and video.poses != spec.poses:
        raise CreamError(
            f"regime={regime.name} fixes regime.video.poses={spec.poses}, got {video.poses!r}: drop the "
            f"override, or choose regime=video for regime.video.poses={video.poses}"
        )
    name = dataset.get("name")
    if name not in SEQUENCE_DATASETS:
        raise CreamError(
            f"regime={regime.name} learns from ordered frames with known cameras, which dataset '{name}' "
            f"does not have (its training frames are not a sequence): use "
            f"dataset={' or '.join(SEQUENCE_DATASETS)}"
        )
    if name == "bag" and video.poses == "given" and not dataset.get("pose_topic"):
        raise CreamError(
            "regime.video.poses=given reads the camera poses of the bag, but dataset.pose_topic is null: "
            "name its nav_msgs/Odometry or tf topic (e.g. dataset.pose_topic=/tf 'dataset.pose_frames=[map,"
            "camera_color_optical_frame]'), or use regime.video.poses=net"
        )
    unlabelled = dataset.get("unlabelled")
    if unlabelled and dataset.get("unlabelled_intrinsics") is None and not names_a_bag(unlabelled):
        raise CreamError(
            f"regime={regime.name} reads dataset.unlabelled={dataset.unlabelled} as a sequence, which needs "
            "its camera: set dataset.unlabelled_intrinsics=[fx,fy,cx,cy] in the file's pixels"
        )
    frames = dataset.get("frames_per_scene")
    if frames is not None and window_span(offsets) > int(frames):
        raise CreamError(
            f"regime.video.offsets={list(offsets)} need windows of {window_span(offsets)} frames, but the "
            f"sequences have dataset.frames_per_scene={frames}: use smaller offsets or longer scenes"
        )
    return VideoSettings(
        offsets=offsets, smoothness=smoothness, poses=str(video.poses), teacher_weight=weight
    )
