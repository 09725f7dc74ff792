"""What the dataset schemas' types cannot say: the range of every number of a dataset node.

Each check names the key, the value given and the fix in one line (a CreamError); every number is checked by
cream.typed's require_number or require_int, so NaN, inf, a bool or a string never passes a range. Used by
cream.settings.checks for the configs and by cream.runtime for the caps a checkpoint records.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from cream.errors import CreamError
from cream.typed import is_int, require_int, require_number

SPLITS = ("train", "val", "test")  # a dataset's splits

# the numbers of a dataset node, each checked where the dataset has the key: key -> require_number's bounds
SCALE_HINT = "stored value / depth_scale = metres: 1000 for millimetres, 1 for metres"
DATASET_NUMBERS: dict[str, dict[str, Any]] = {
    "hfov_deg": {"gt": 0, "lt": 180},  # synthetic
    "rgb_noise": {"ge": 0, "le": 1},  # std in [0, 1] RGB units
    "depth_noise": {"ge": 0, "lt": 1},  # relative std: 1 and more would make depths negative
    "fps": {"gt": 0},
    "depth_scale": {"gt": 0, "hint": SCALE_HINT},  # 0 would divide every depth by zero
    "val_scenes": {"ge": 0, "lt": 1},  # nyu: the fraction of training scenes held out (1: nothing to train)
    "max_dt": {"gt": 0},  # tum: pairing tolerance, seconds
    "pose_max_gap": {"ge": 0},
}
DATASET_INTS = {"seed": 0, "frames_per_scene": 1, "val_count": 0, "frame_step": 1}  # key -> minimum
# dataset.augment: jitter factors are drawn from [1 - x, 1 + x] (x > 1 would flip the sign; gamma's must stay
# above 0, as x ** 0 is a white image), the roll is in degrees
AUGMENT_NUMBERS: dict[str, dict[str, Any]] = {
    "rotate_deg": {"ge": 0, "le": 180},
    "brightness": {"ge": 0, "le": 1},
    "contrast": {"ge": 0, "le": 1},
    "saturation": {"ge": 0, "le": 1},
    "gamma": {"ge": 0, "lt": 1},
}
MAX_ZOOM = 4.0  # dataset.augment.scale: a larger random zoom only spends memory on pixels the crop drops


def check_limit(limit: Any, key: str = "dataset.limit") -> None:
    """`limit` caps frames per split: keys train/val/test, values >= 1 or null (no cap)."""
    if limit is None:
        return
    if not isinstance(limit, Mapping):
        raise CreamError(f"{key} must map split names to frame counts, e.g. '{key}={{train: 24}}'")
    for split, value in limit.items():
        if split not in SPLITS:
            raise CreamError(f"unknown split '{split}' in {key} (valid: {', '.join(SPLITS)})")
        if value is None:
            continue
        if not is_int(value) or value < 1:
            raise CreamError(f"{key}.{split} must be >= 1, got {value!r} (omit it for no limit)")


def check_caps(lo: Any, hi: Any, where: str = "dataset", examples: bool = True) -> None:
    """The depth caps: 0 < min_depth < max_depth, both finite (None: the node lacks the key)."""
    if lo is not None:
        lo = require_number(
            lo, f"{where}.min_depth", gt=0, what="> 0 metres", example="0.001" if examples else None
        )
    if hi is not None:
        bound = f"greater than {where}.min_depth ({lo:g})" if lo is not None else "> 0 metres"
        require_number(hi, f"{where}.max_depth", gt=lo or 0, what=bound, example="10" if examples else None)


def _listed(value: Any) -> list | None:
    """The items of a list node or list (None where it is neither)."""
    if OmegaConf.is_list(value):
        return list(value)
    return list(value) if isinstance(value, list | tuple) else None


def check_crop(crop: Any, fractional: bool, key: str) -> None:
    """(top, bottom, left, right): four finite numbers, top < bottom and left < right; fractions of H and W
    in [0, 1], or whole pixels >= 0."""
    if crop is None:
        return
    values = _listed(crop)
    kind = "fractions in [0, 1]" if fractional else "whole pixels >= 0"
    ok = values is not None and len(values) == 4
    for i, v in enumerate(values if ok else []):
        require_number(v, f"{key}[{i}]", ge=0, le=1 if fractional else None, hint=f"{key}: {kind}")
        ok = ok and (fractional or float(v).is_integer())
    if not ok or not (values[0] < values[1] and values[2] < values[3]):
        raise CreamError(
            f"{key} must be [top, bottom, left, right] with top < bottom and left < right ({kind}), "
            f"got {values if values is not None else crop!r} (null: no crop)"
        )


def check_intrinsics(intrinsics: Any, key: str) -> None:
    """[fx, fy, cx, cy] in pixels: positive finite focal lengths, a finite principal point >= 0."""
    if intrinsics is None:
        return
    values = _listed(intrinsics)
    if values is None or len(values) != 4:
        raise CreamError(
            f"{key} must be 4 numbers [fx, fy, cx, cy] in pixels at the files' resolution, got "
            f"{values if values is not None else intrinsics!r} (e.g. '{key}=[518.9,519.5,325.6,253.7]'; "
            "null: the dataset's own)"
        )
    for name, value, bound in zip(("fx", "fy", "cx", "cy"), values, ("gt", "gt", "ge", "ge"), strict=True):
        require_number(value, f"{key} {name}", **{bound: 0}, hint=f"{key}=[fx, fy, cx, cy] in pixels")


def check_augment(augment: Any, key: str) -> None:
    """dataset.augment's jitter amplitudes, roll and zoom range."""
    if not isinstance(augment, Mapping | DictConfig):
        return
    for name, bounds in AUGMENT_NUMBERS.items():
        if name in augment:
            require_number(augment[name], f"{key}.{name}", **bounds)
    if "scale" in augment:
        scale = _listed(augment["scale"])
        if scale is None or len(scale) != 2:
            raise CreamError(f"{key}.scale must be [min, max] zoom factors, got {augment['scale']!r}")
        for i, value in enumerate(scale):
            require_number(value, f"{key}.scale[{i}]", gt=0, le=MAX_ZOOM)
        if scale[0] > scale[1]:
            raise CreamError(f"{key}.scale must be [min, max] with min <= max, got {scale}")


TOPIC_KEYS = ("colour", "depth", "camera_info")  # dataset.topics of a bag
BAG_SUFFIXES = (".bag", ".db3", ".mcap")  # a bag file (a ROS 2 bag may also be a folder with metadata.yaml)
POSE_CONVENTIONS = ("optical", "body")  # dataset.pose_frame_convention: the pose frame's axes


def names_a_bag(path: Any) -> bool:
    """Whether a path is a bag by its name (.bag, .db3, .mcap) or a ROS 2 bag folder (its metadata.yaml)."""
    p = Path(str(path))
    return p.suffix in BAG_SUFFIXES or (p / "metadata.yaml").is_file()


def is_time_range(window: Any) -> bool:
    """Whether a bag split is [start, end] (numbers, end null) rather than a list of files."""
    values = _listed(window)
    return values is not None and len(values) == 2 and not any(isinstance(v, str) for v in values)


def check_topic(topic: Any, key: str, null: str = "found by message type") -> None:
    if topic is not None and (not isinstance(topic, str) or not topic.startswith("/")):
        raise CreamError(
            f"{key} must be a topic name starting with '/', e.g. /camera/color/image_raw, got {topic!r} "
            f"(null: {null})"
        )


def names(value: Any) -> bool:
    """A non-empty list of non-empty strings (bag files)."""
    values = _listed(value)
    return bool(values) and all(isinstance(v, str) and v.strip() for v in values)


def check_bag_split(window: Any, key: str) -> None:
    """[start, end) seconds from each file's start, or a list of the bags of dataset.path."""
    if not is_time_range(window):
        if names(window):
            return
        raise CreamError(
            f"{key} must be [start, end] in seconds from the bag start (end null: to the end) or a list of "
            f"the bags of dataset.path (e.g. [a.bag, b.bag]), got {window!r}"
        )
    values = _listed(window)
    start = require_number(values[0], f"{key}[0]", ge=0, hint=f"{key}: start seconds >= 0")
    if values[1] is not None:
        require_number(values[1], f"{key}[1]", gt=start, hint=f"{key}: end seconds after the start")


def check_frame_pair(frames: Any, key: str, null: str) -> None:
    """[parent, child]: two different tf frame names (a leading '/' is ROS 1's and does not count)."""
    values = _listed(frames)
    if not names(frames) or len(values) != 2 or values[0].lstrip("/") == values[1].lstrip("/"):
        raise CreamError(
            f"{key} must be [parent, child], two tf frame names (the world's and the camera's), e.g. "
            f"[map, camera_color_optical_frame], got {frames!r} ({null})"
        )


def check_pose_keys(dataset: Any, where: str) -> None:
    """pose_topic, pose_frames and pose_frame_convention of a bag dataset (or slam.py's bag sequence)."""
    check_topic(dataset.get("pose_topic"), f"{where}.pose_topic", "no poses")
    frames = dataset.get("pose_frames")
    if frames is not None:
        check_frame_pair(frames, f"{where}.pose_frames", "null: an Odometry's own")
        if not dataset.get("pose_topic"):
            raise CreamError(
                f"{where}.pose_frames is set but {where}.pose_topic is null: name the tf or odometry topic "
                f"the frames are on (e.g. {where}.pose_topic=/tf), or drop pose_frames"
            )
    convention = dataset.get("pose_frame_convention", "optical")
    if convention not in POSE_CONVENTIONS:
        raise CreamError(
            f"{where}.pose_frame_convention must be optical (the pose frame's axes are a camera's optical "
            f"frame: x right, y down, z forward) or body (REP 103: x forward, y left, z up), got "
            f"{convention!r}"
        )


def check_bag_keys(dataset: Any, where: str = "dataset") -> None:
    """A bag dataset's path (a bag, a list of bags, a folder of bags), topics, splits (time ranges or files)
    and pose keys."""
    path = dataset.get("path")
    if not (isinstance(path, str) and path.strip()) and not (_listed(path) is not None and names(path)):
        raise CreamError(
            f"{where}.path must name a bag (file.bag, a ROS 2 bag folder, file.mcap), a list of bags or a "
            f"folder of bags, got {path!r}"
        )
    topics = dataset.get("topics") or {}
    for name in TOPIC_KEYS:
        check_topic(topics.get(name), f"{where}.topics.{name}")
    splits = dataset.get("splits")
    if not isinstance(splits, Mapping | DictConfig) or not splits:
        raise CreamError(
            f"{where}.splits must map split names to [start, end] seconds or to bags, e.g. {{train: [0, 60]}}"
        )
    for split, window in splits.items():
        if split not in SPLITS:
            raise CreamError(f"unknown split '{split}' in {where}.splits (valid: {', '.join(SPLITS)})")
        check_bag_split(window, f"{where}.splits.{split}")
    check_pose_keys(dataset, where)


def check_dataset_values(dataset: DictConfig, where: str = "dataset") -> None:
    """Loader sizes, resolution, depth caps, crop, intrinsics, augmentation, the dataset's own numbers and
    limit of a (typed) dataset node."""
    for name in ("height", "width"):
        value = dataset.get(name)
        if not is_int(value) or value <= 0 or value % 8:
            key = f"{where}.{name}"
            raise CreamError(f"{key} must be > 0 and divisible by 8, got {value!r} (e.g. {key}=96)")
    for name in ("batch_size", "eval_batch_size"):
        if name in dataset:
            require_int(dataset[name], f"{where}.{name}", 1, "4")
    if "num_workers" in dataset:
        require_int(dataset["num_workers"], f"{where}.num_workers", 0, "0")
    check_caps(dataset.get("min_depth"), dataset.get("max_depth"), where)
    check_crop(dataset.get("crop"), bool(dataset.get("crop_fractional")), f"{where}.crop")
    check_intrinsics(dataset.get("intrinsics"), f"{where}.intrinsics")
    check_intrinsics(dataset.get("unlabelled_intrinsics"), f"{where}.unlabelled_intrinsics")
    check_augment(dataset.get("augment"), f"{where}.augment")
    for name, bounds in DATASET_NUMBERS.items():
        if name in dataset:
            require_number(dataset[name], f"{where}.{name}", **bounds)
    for name, minimum in DATASET_INTS.items():
        if name in dataset:
            require_int(dataset[name], f"{where}.{name}", minimum)
    if dataset.get("invalid_value") is not None:
        hint = "null: only NaN and inf are invalid"
        require_number(dataset["invalid_value"], f"{where}.invalid_value", hint=hint)
    if dataset.get("max_image_pixels") is not None:  # null: no cap (cream.data.readers)
        require_int(dataset["max_image_pixels"], f"{where}.max_image_pixels", 1, "50000000")
    check_limit(dataset.get("limit"), f"{where}.limit")
    check_topic(dataset.get("unlabelled_topic"), f"{where}.unlabelled_topic", "the bag's one colour topic")
    if dataset.get("name") == "bag":
        check_bag_keys(dataset, where)
    if dataset.get("name") == "tum" and "bag_pose_frames" in dataset:
        check_frame_pair(
            dataset["bag_pose_frames"], f"{where}.bag_pose_frames", "TUM's: [world, openni_rgb_optical_frame]"
        )
    if dataset.get("labelled_fraction") is not None:
        # 0: no frame keeps its depth (the video regimes alone learn from that: settings.composed checks it)
        require_number(dataset["labelled_fraction"], f"{where}.labelled_fraction", ge=0, le=1, example="0.1")
    if "unlabelled_step" in dataset:
        require_int(dataset["unlabelled_step"], f"{where}.unlabelled_step", 1, "1")
    split, scenes = dataset.get("train_split"), dataset.get("scenes")
    if split is not None and scenes is not None and split not in scenes:
        raise CreamError(
            f"{where}.train_split={split} is not a split of {where}.scenes ({', '.join(scenes)}): add "
            f"{where}.scenes.{split}=<n> or set {where}.train_split=train"
        )
