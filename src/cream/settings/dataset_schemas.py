"""Typed schemas of the dataset configs: a misspelt or unknown dataset key fails loudly.

Types only: the values live in conf/dataset/<name>.yaml, the one source of defaults (MISSING here; a
dataset file that leaves a key out stops with one line naming it). Registered in Hydra's ConfigStore as
schema/dataset/<name> (cream.settings.schemas), which each dataset file names first in its defaults list.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

from cream.registry import Registry


@dataclass
class SplitLimit:
    """Frames per split (debug runs); null: every frame. `dataset.limit={train: 24}` merges into it."""

    train: int | None = None
    val: int | None = None
    test: int | None = None


@dataclass(kw_only=True)
class DatasetConfig:
    """Keys every dataset shares; each dataset adds its own in a subclass."""

    name: str = MISSING
    root: str = MISSING  # where the files are (or, for synthetic, the cache)
    height: int = MISSING  # training resolution
    width: int = MISSING
    min_depth: float = MISSING  # evaluation and loss caps, metres
    max_depth: float = MISSING
    crop: list[float] | None = MISSING  # evaluation crop (top, bottom, left, right)
    crop_fractional: bool = MISSING  # crop given as fractions of H, W instead of pixels
    batch_size: int = MISSING
    eval_batch_size: int = MISSING
    num_workers: int = MISSING
    hflip: bool = MISSING  # random horizontal flip in training
    labelled_fraction: float = (
        MISSING  # of the training split, the part whose depth is used; the rest unlabelled
    )
    unlabelled: str | None = MISSING  # extra frames without depth: a folder of images, a video file or a bag
    unlabelled_topic: str | None = MISSING  # a bag's colour topic (null: its one colour topic)
    unlabelled_step: int = MISSING  # keep every n-th unlabelled frame (a long video)
    # fx, fy, cx, cy of the unlabelled frames in the file's pixels (the video regimes read them as a sequence)
    unlabelled_intrinsics: list[float] | None = MISSING
    max_image_pixels: int | None = MISSING  # larger images and video frames are refused before decoding


@dataclass(kw_only=True)
class SyntheticDatasetConfig(DatasetConfig):
    seed: int = MISSING  # world seed: scenes, textures, trajectories
    hfov_deg: float = MISSING
    frames_per_scene: int = MISSING
    scenes: dict[str, int] = MISSING
    rgb_noise: float = MISSING  # std of gaussian RGB noise, [0, 1] units
    depth_noise: float = MISSING  # relative std of depth noise
    fps: float = MISSING  # trajectory frame rate: frames far apart give varied training views
    train_split: str = MISSING  # the split training reads: train, or another key of scenes (e.g. pool)
    limit: SplitLimit | None = field(default_factory=SplitLimit)  # frames per split (debug); null: all


@dataclass(kw_only=True)
class AugmentConfig:
    """Training augmentation of the real datasets (evaluation transforms are deterministic)."""

    enabled: bool = MISSING
    scale: list[float] = MISSING  # random zoom range before the crop
    rotate_deg: float = MISSING  # random roll in [-x, x] degrees
    brightness: float = MISSING  # colour jitter factors in [1 - x, 1 + x]
    contrast: float = MISSING
    saturation: float = MISSING
    gamma: float = MISSING


@dataclass(kw_only=True)
class RealDatasetConfig(DatasetConfig):
    """Keys of every file-backed dataset."""

    augment: AugmentConfig = MISSING
    skip_corrupt: bool = MISSING  # true: skip (and count) missing/corrupt training samples instead of failing
    limit: SplitLimit | None = field(default_factory=SplitLimit)  # frames per split (debug); null: all
    intrinsics: list[float] | None = (
        MISSING  # fx, fy, cx, cy at the native resolution; null: the dataset's own
    )


@dataclass(kw_only=True)
class NyuDatasetConfig(RealDatasetConfig):
    name: str = MISSING
    layout: str = MISSING  # labelled: nyu_depth_v2_labeled.mat + splits.mat; sync: list files of PNGs
    labelled_file: str = MISSING
    splits_file: str = MISSING
    gt: str = MISSING  # labelled layout: depths (filled) or rawDepths (raw Kinect, holes = 0)
    lists: dict[str, str] = MISSING  # sync layout: split -> list file
    depth_scale: float = MISSING  # sync layout: PNG value / depth_scale = metres
    val_scenes: float = MISSING  # fraction of the training scenes held out, whole, as the val split
    val_count: int = MISSING  # N > 0: the last N training frames are the val split instead (no scene split)


@dataclass(kw_only=True)
class KittiDatasetConfig(RealDatasetConfig):
    name: str = MISSING
    splits: dict[str, str] = MISSING  # split -> monodepth2-format split file
    gt: str = MISSING  # velodyne: projected scans; annotated: the depth benchmark's PNGs
    annotated_dir: str = MISSING  # the benchmark's train/ and val/ folders
    image_ext: str = MISSING
    odometry_poses: str | None = MISSING  # KITTI odometry's poses/ folder (00.txt-10.txt) for its raw drives


@dataclass(kw_only=True)
class TumDatasetConfig(RealDatasetConfig):
    name: str = MISSING
    sequences: dict[str, list[str]] = MISSING  # split -> sequence folders
    max_dt: float = MISSING  # rgb/depth pairing tolerance, seconds
    pose_max_gap: float = MISSING  # longest groundtruth gap to interpolate a pose across, seconds
    depth_scale: float = MISSING
    frame_step: int = MISSING  # keep every n-th associated frame
    bag: str | None = MISSING  # a sequence's .bag, or a folder of <sequence>.bag files; null: the folders
    bag_pose_frames: list[str] = (
        MISSING  # [world, camera] on a bag's /tf when no groundtruth.txt is beside it
    )


@dataclass(kw_only=True)
class FolderDatasetConfig(RealDatasetConfig):
    name: str = MISSING
    splits: dict[str, str] = MISSING  # split -> sub-folder or list file
    rgb_dir: str = MISSING
    depth_dir: str = MISSING
    depth_scale: float = MISSING  # stored value / depth_scale = metres
    invalid_value: float | None = MISSING  # stored value that means "no depth"


@dataclass(kw_only=True)
class BagTopics:
    """The topics a bag dataset reads; null: found by message type (one of each kind in the bag)."""

    colour: str | None = MISSING  # sensor_msgs/Image (rgb8, bgr8, mono8) or CompressedImage (jpeg, png)
    depth: str | None = MISSING  # sensor_msgs/Image (16UC1 mm, 32FC1 m) or CompressedImage compressedDepth
    camera_info: str | None = MISSING  # sensor_msgs/CameraInfo of the colour camera


@dataclass(kw_only=True)
class BagDatasetConfig(RealDatasetConfig):
    name: str = MISSING
    # a .bag, a ROS 2 bag folder, a .db3 or .mcap file, a list or a folder of them; relative: under root
    path: Any = MISSING
    topics: BagTopics = MISSING
    max_dt: float = MISSING  # colour/depth pairing tolerance, seconds
    # split -> [start, end] seconds from each file's start, or a list of the files of path it reads whole
    splits: dict[str, list[Any]] = MISSING
    frame_step: int = MISSING  # keep every n-th paired frame
    pose_topic: str | None = MISSING  # nav_msgs/Odometry or tf2_msgs/TFMessage; null: no poses
    pose_frames: list[str] | None = MISSING  # tf: [parent, child]; null: an Odometry's own frames
    pose_frame_convention: str = MISSING  # the child frame's axes: optical (OpenCV's) or body (REP 103)
    pose_max_gap: float = MISSING  # longest gap between two pose messages to interpolate across, seconds


DATASET_SCHEMAS: Registry[type[DatasetConfig]] = Registry(
    "dataset",
    {
        "synthetic": SyntheticDatasetConfig,
        "nyu": NyuDatasetConfig,
        "kitti": KittiDatasetConfig,
        "tum": TumDatasetConfig,
        "folder": FolderDatasetConfig,
        "bag": BagDatasetConfig,
    },
)
