"""teacher.cache=true: the teacher's 64-channel tensors (T) or its depth (kd) of the training frames, computed
once and kept on disk.

A large pretrained teacher then runs once per training frame instead of once per tensor-loss step of every
student of a sweep. The file is keyed by the teacher file's hash, the training inputs and the resolution, and
by a stamp of the frames' files (name, size and modification time of each image, container or video: a
stat each, nothing read), so frames replaced or edited in place rebuild it, with one warning naming them. It
is float16 (halving the size; the tensor loss is computed in float32), written atomically and memory-mapped.
Only exact where a frame's training input is the same every epoch: the synthetic world (its flips are fixed
per frame) or a real dataset with `dataset.augment=none`; otherwise the run stops with one line.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from cream.data.real import FrameDataset
from cream.data.unlabelled import TrainingFrames, unlabelled_files
from cream.errors import CreamError, one_line
from cream.io import atomic_file, atomic_write_bytes, dumps_json, file_hash, file_stamps
from cream.models.blocks import FEATURE_CHANNELS
from cream.runtime.teachers import cache_key

log = logging.getLogger(__name__)


def check_cacheable(dataset_cfg: dict[str, Any]) -> None:
    """A frame's training input must be the same every epoch, or a cached tensor would be of another image."""
    augment = dataset_cfg.get("augment")
    if augment is not None and augment.get("enabled", True):
        raise CreamError(
            "teacher.cache=true needs the same training input every epoch, but dataset "
            f"'{dataset_cfg['name']}' augments it at random: add dataset/augment=none, or teacher.cache=false"
        )


def cache_file(folder: str | Path, key: str, dataset_name: str) -> Path:
    return Path(folder) / f"{dataset_name}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npy"


def frame_files(dataset: Dataset, dataset_cfg: dict[str, Any]) -> list[str]:
    """The files the training frames are decoded from: each record's image (a container such as NYU's .mat
    or a bag, once: a ROS 2 bag folder's files), then dataset.unlabelled's frames; none for the synthetic
    world, a function of its config."""
    split = dataset.split if isinstance(dataset, TrainingFrames) else dataset
    records = split.records if isinstance(split, FrameDataset) else []
    files = [
        r.rgb if isinstance(r.rgb, str) else r.key.rsplit("[", 1)[0]
        for r in records
        if "container" not in r.meta
    ]
    for bag in dict.fromkeys(r.meta["container"] for r in records if "container" in r.meta):
        files += [str(p) for p in unlabelled_files(bag)]
    if dataset_cfg.get("unlabelled"):
        step = int(dataset_cfg.get("unlabelled_step") or 1)
        files += [str(p) for p in unlabelled_files(dataset_cfg["unlabelled"], step)]
    return list(dict.fromkeys(files))


def frame_stamps(dataset: Dataset, dataset_cfg: dict[str, Any]) -> list[list]:
    """[name, size, mtime ns] of every file of frame_files (names relative to dataset.root below it)."""
    return [list(s) for s in file_stamps(frame_files(dataset, dataset_cfg), dataset_cfg.get("root"))]


def _digest(stamps: list[list]) -> str:
    return hashlib.sha256(dumps_json(stamps).encode()).hexdigest()


def what_changed(before: list, now: list[list], show: int = 3) -> str:
    """Which frame files differ between two stamps, in words (the first few of each kind named)."""
    old = {s[0]: s[1:] for s in before if isinstance(s, list) and s}
    new = {s[0]: s[1:] for s in now}
    parts = []
    for word, names in (
        ("changed", [n for n in new if n in old and old[n] != new[n]]),
        ("added", [n for n in new if n not in old]),
        ("removed", [n for n in old if n not in new]),
    ):
        if names:
            more = f", ... +{len(names) - show}" if len(names) > show else ""
            parts.append(f"{len(names)} {word}: {', '.join(map(str, names[:show]))}{more}")
    return "; ".join(parts) or "their order changed"


def read_cache(
    path: Path, key: str, shape: tuple[int, ...], stamps: list[list] | None = None
) -> tuple[np.ndarray | None, str]:
    """(the cache at `path`, "") if it is whole, float16 of `shape` and recorded with `key` and the frames'
    `stamps` (its .json); else (None, why): a damaged file, one copied from another teacher or split, or
    one of frames that have changed since."""
    try:
        recorded = json.loads(path.with_suffix(".json").read_text())
        recorded_key = recorded.get("key")
    except (OSError, ValueError, AttributeError):
        return None, "it has no readable key file beside it"
    if recorded_key != key:
        return None, "it was built for another teacher file or training split"
    if stamps is not None and recorded.get("frames") != _digest(stamps):
        before = recorded.get("files")
        if not isinstance(before, list):
            return None, "it records no stamp of the frame files it was built from (an older cream wrote it)"
        return None, f"the frame files changed since it was built ({what_changed(before, stamps)})"
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError, EOFError) as err:
        return None, f"it cannot be read ({type(err).__name__}: {one_line(err)[:80]})"
    if array.dtype != np.float16 or tuple(array.shape) != shape:
        return None, f"it holds {array.dtype} {tuple(array.shape)}, not float16 {shape}"
    return array, ""


@torch.no_grad()
def build_cache(
    teacher: nn.Module, dataset: Dataset, path: Path, batch_size: int, collate: Any, kind: str = "features"
) -> np.ndarray:
    """Every training frame's teacher.features(image) (or its depth) by index, float16, written atomically."""
    run = teacher.features if kind == "features" else teacher
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate)
    with atomic_file(path) as tmp:
        out = None
        for batch in loader:
            feats = run(batch["image"]).float().cpu().numpy().astype(np.float16)
            if out is None:
                out = np.lib.format.open_memmap(
                    tmp, mode="w+", dtype=np.float16, shape=(len(dataset), *feats.shape[1:])
                )
            out[np.asarray(batch["index"])] = feats
        out.flush()
        del out
    return np.load(path, mmap_mode="r")


def write_key(path: Path, key: str, stamps: list[list] | None = None) -> None:
    """The key file beside a cache (its key and the stamp of its frame files), written after the cache
    itself: a cache without one is never used. Compact JSON: a stamp per frame file."""
    record = {"key": key} if stamps is None else {"key": key, "frames": _digest(stamps), "files": stamps}
    atomic_write_bytes(path.with_suffix(".json"), (dumps_json(record) + "\n").encode())


class TeacherTensors:
    """The tensor loss's targets for a batch, from the cache by frame index."""

    def __init__(self, array: np.ndarray, path: Path) -> None:
        self.array, self.path = array, path

    def __call__(self, batch: dict, device: torch.device) -> torch.Tensor:
        index = batch["index"]
        index = index.tolist() if torch.is_tensor(index) else list(index)
        out = torch.from_numpy(np.stack([self.array[i] for i in index])).to(device).float()
        if not torch.isfinite(out).all():
            raise CreamError(
                f"teacher cache {self.path} holds non-finite values for frames {index}: delete it (and its "
                ".json) and the next run rebuilds it, or check the teacher"
            )
        return out


@contextlib.contextmanager
def _same_random_stream():
    """Run a block without moving the global random streams (torch's CPU one, numpy's, Python's): its loaders
    draw their seeds there."""
    numpy_state, python_state = np.random.get_state(), random.getstate()
    with torch.random.fork_rng(devices=[]):
        yield
    np.random.set_state(numpy_state)
    random.setstate(python_state)


def teacher_tensors(
    teacher: nn.Module,
    teacher_file: str | Path,
    dataset_cfg: dict[str, Any],
    dataset: Dataset,
    folder: str | Path,
    batch_size: int,
    collate: Any,
    kind: str = "features",
) -> TeacherTensors:
    """The cache of this teacher on these training frames: read if it exists, else computed and written (the
    caller has run check_cacheable, before any teacher work)."""
    key = cache_key(file_hash(teacher_file, digits=64), dataset_cfg, len(dataset), kind)
    path = cache_file(folder, key, dataset_cfg["name"])
    stamps = frame_stamps(dataset, dataset_cfg)  # before the frames are read for the cache
    channels = FEATURE_CHANNELS if kind == "features" else 1
    shape = (len(dataset), channels, int(dataset_cfg["height"]), int(dataset_cfg["width"]))
    array = None
    if path.is_file():
        array, why = read_cache(path, key, shape, stamps)
        if array is None:
            log.warning("teacher cache %s is not usable (%s): rebuilding it", path, why)
        else:
            log.info("teacher tensors from the cache %s (%s)", path, _size(path))
    if array is None:
        log.info("computing the teacher %s of %d training frames into %s", kind, len(dataset), path)
        with _same_random_stream():  # a student starts from the same weights whether the cache was there
            array = build_cache(teacher.eval(), dataset, path, batch_size, collate, kind)
        write_key(path, key, stamps)
        log.info("teacher cache written: %s (%s)", path, _size(path))
    if tuple(array.shape) != shape:
        raise CreamError(
            f"teacher cache {path}: the teacher gives {tuple(array.shape[1:])} tensors, not {shape[1:]} "
            f"({channels} channel(s) at the training size): check the teacher's head"
        )
    return TeacherTensors(array, path)


def _size(path: Path) -> str:
    return f"{path.stat().st_size / 2**20:.1f} MiB"
