"""Typed schemas of the dataset configs: a misspelt or unknown dataset key fails loudly."""

from __future__ import annotations

from dataclasses import dataclass, field


def no_limit() -> dict[str, int | None]:
    """`limit` with every split named, so `dataset.limit={train: 24}` merges into it (null: no cap)."""
    return {"train": None, "val": None, "test": None}


@dataclass
class DatasetConfig:
    """Keys every dataset shares; each dataset adds its own in a subclass."""

    name: str = "synthetic"
    root: str = "data"  # where the files are (or, for synthetic, the cache)
    height: int = 120  # training resolution
    width: int = 160
    min_depth: float = 1e-3  # evaluation and loss caps, metres
    max_depth: float = 10.0
    crop: list[float] | None = None  # evaluation crop (top, bottom, left, right)
    crop_fractional: bool = False  # crop given as fractions of H, W instead of pixels
    batch_size: int = 12
    eval_batch_size: int = 12
    num_workers: int = 0
    hflip: bool = True  # random horizontal flip in training


@dataclass
class SyntheticDatasetConfig(DatasetConfig):
    seed: int = 0  # world seed: scenes, textures, trajectories
    hfov_deg: float = 60.0
    frames_per_scene: int = 40
    scenes: dict[str, int] = field(default_factory=lambda: {"train": 30, "val": 4, "test": 4})
    rgb_noise: float = 0.01  # std of gaussian RGB noise, [0, 1] units
    depth_noise: float = 0.0  # relative std of depth noise
    fps: float = 2.0  # trajectory frame rate: frames far apart give varied training views
    limit: dict[str, int | None] = field(default_factory=no_limit)  # frames per split (debug); null: all


@dataclass
class AugmentConfig:
    """Training augmentation of the real datasets (evaluation transforms are deterministic)."""

    enabled: bool = True
    scale: list[float] = field(default_factory=lambda: [1.0, 1.15])  # random zoom range before the crop
    rotate_deg: float = 2.5  # random roll in [-x, x] degrees
    brightness: float = 0.2  # colour jitter factors in [1 - x, 1 + x]
    contrast: float = 0.2
    saturation: float = 0.2
    gamma: float = 0.1


@dataclass
class RealDatasetConfig(DatasetConfig):
    """Keys of every file-backed dataset."""

    augment: AugmentConfig = field(default_factory=AugmentConfig)
    skip_corrupt: bool = False  # true: skip (and count) missing/corrupt training samples instead of failing
    limit: dict[str, int | None] = field(default_factory=no_limit)  # frames per split (debug); null: all
    intrinsics: list[float] | None = None  # fx, fy, cx, cy at the native resolution; null: the dataset's own


@dataclass
class NyuDatasetConfig(RealDatasetConfig):
    name: str = "nyu"
    layout: str = "labelled"  # labelled: nyu_depth_v2_labeled.mat + splits.mat; sync: list files of PNGs
    labelled_file: str = "nyu_depth_v2_labeled.mat"
    splits_file: str = "splits.mat"
    gt: str = "depths"  # labelled layout: depths (filled) or rawDepths (raw Kinect, holes = 0)
    lists: dict[str, str] = field(default_factory=dict)  # sync layout: split -> list file
    depth_scale: float = 1000.0  # sync layout: PNG value / depth_scale = metres
    val_scenes: float = 0.1  # fraction of the training scenes held out, whole, as the val split
    val_count: int = 0  # N > 0: the last N training frames are the val split instead (no scene split)


@dataclass
class KittiDatasetConfig(RealDatasetConfig):
    name: str = "kitti"
    splits: dict[str, str] = field(default_factory=dict)  # split -> monodepth2-format split file
    gt: str = "velodyne"  # velodyne: projected scans; annotated: the depth benchmark's PNGs
    annotated_dir: str = "data_depth_annotated"  # the benchmark's train/ and val/ folders
    image_ext: str = ".png"


@dataclass
class TumDatasetConfig(RealDatasetConfig):
    name: str = "tum"
    sequences: dict[str, list[str]] = field(default_factory=dict)  # split -> sequence folders
    max_dt: float = 0.02  # rgb/depth pairing tolerance, seconds
    pose_max_gap: float = 0.1  # longest groundtruth gap to interpolate a pose across, seconds
    depth_scale: float = 5000.0
    frame_step: int = 1  # keep every n-th associated frame


@dataclass
class FolderDatasetConfig(RealDatasetConfig):
    name: str = "folder"
    splits: dict[str, str] = field(default_factory=dict)  # split -> sub-folder or list file
    rgb_dir: str = "rgb"
    depth_dir: str = "depth"
    depth_scale: float = 1000.0  # stored value / depth_scale = metres
    invalid_value: float | None = 0.0  # stored value that means "no depth"


DATASET_SCHEMAS: dict[str, type[DatasetConfig]] = {
    "synthetic": SyntheticDatasetConfig,
    "nyu": NyuDatasetConfig,
    "kitti": KittiDatasetConfig,
    "tum": TumDatasetConfig,
    "folder": FolderDatasetConfig,
}
