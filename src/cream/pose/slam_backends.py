"""The SLAM backends of slam.py, in one table, and what one slam.py run hands them (SlamJob).

orbslam3: ORB-SLAM3 through pyorbslam3 (the `orbslam3` extra), each run in a child process: RGB-D on the
predicted depth, RGB-D on the ground-truth depth where the sequence has it, monocular on the same frames.
odometry: cream's built-in OpenCV frame-to-frame odometry (RGB-D) and essential-matrix monocular baseline.
`slam.backend=auto` takes orbslam3 where pyorbslam3 imports, else odometry, and every output says which.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from cream.data.readers import read_depth, text_lines
from cream.errors import CreamError
from cream.pose.odometry import mono_odometry, rgbd_odometry
from cream.pose.orbslam import PROBE_FRAMES, OrbExtractor, check_input
from cream.pose.orbslam3 import INSTALL, pyorbslam3_version, run_orbslam3
from cream.pose.sources import Sequence
from cream.pose.vocabulary import STANDARD_HINT, check_vocabulary
from cream.pose.vocabulary_cache import vocabulary_for
from cream.registry import Registry
from cream.settings.schemas import OrbOverrides, SlamConfig  # noqa: F401  (the slam node's types)
from cream.settings.slam_keys import SlamSettings

log = logging.getLogger(__name__)
AUTO = "auto"


@dataclass(frozen=True, kw_only=True)
class Backend:
    name: str
    title: str  # what runs, in words (Table IV's note)
    rows: dict[str, tuple[str, str]]  # run key -> (Table IV label, alignment)
    run: Callable[[Sequence, dict, SlamJob], dict[str, Any]]  # (seq, folder summary, job) -> {run key: run}


@dataclass(frozen=True, kw_only=True)
class SlamJob:
    """One slam.py run as its backend sees it: the settings, the run folder, the backend and its line, the
    depth cap and (ORB-SLAM3) the vocabulary."""

    settings: SlamSettings
    out: Path
    backend: Backend
    line: str  # which backend runs and why, as printed
    max_depth: float  # the odometry's depth cap (odometry.max_depth, or the network's)
    vocabulary: dict[str, Any] | None = None  # prepare_orbslam3's {'path', 'label', 'meta', 'keypoints'}


def run_odometry(seq: Sequence, orb: dict, job: SlamJob) -> dict[str, Any]:
    """RGB-D odometry on the predicted depth (exactly as written to the PNGs) and on the ground truth, and
    the monocular baseline."""
    start = seq.gt.poses[0] if seq.gt is not None and np.isfinite(seq.gt.poses[0]).all() else np.eye(4)
    s, o = job.settings, job.settings.odometry
    kw = dict(
        method=o.method,
        min_depth=o.min_depth,
        max_depth=job.max_depth,
        max_speed=float(o.max_speed or seq.max_speed),
        max_depth_diff=o.max_depth_diff,
    )
    folder, factor = Path(orb["folder"]), orb["depth_map_factor"]
    names = [line[1] for _, line in text_lines(folder / "depth.txt")]
    predicted = (read_depth(folder / n, factor) for n in names)
    runs = {"predicted": rgbd_odometry(seq.frames(), predicted, seq.K, seq.timestamps, start, **kw)}
    if s.gt_depth and seq.depth is not None:
        runs["gt_depth"] = rgbd_odometry(seq.frames(), seq.gt_depths(), seq.K, seq.timestamps, start, **kw)
    if s.mono:
        runs["mono"] = mono_odometry(seq.frames(), seq.K, seq.timestamps, start)
    return runs


def run_orbslam3_backend(seq: Sequence, orb: dict, job: SlamJob) -> dict[str, Any]:
    """ORB-SLAM3 RGB-D on the predicted and the ground-truth depth, and monocular, one child process each."""
    s = job.settings
    kw = dict(
        folder=Path(orb["folder"]),
        vocabulary=job.vocabulary["path"],
        out=job.out,
        sequence=seq.name,
        timestamps=seq.timestamps,
        timeout_s=s.timeout_s,
    )
    runs = {"predicted": run_orbslam3("predicted", "rgbd", associations="associations.txt", **kw)}
    if s.gt_depth and orb.get("associations_gt"):
        runs["gt_depth"] = run_orbslam3("gt_depth", "rgbd", associations="associations_gt.txt", **kw)
    if s.mono:
        runs["mono"] = run_orbslam3("mono", "mono", associations="associations.txt", **kw)
    return runs


BACKENDS: Registry[Backend] = Registry(
    "slam.backend",
    {
        "orbslam3": Backend(
            name="orbslam3",
            title="ORB-SLAM3 (pyorbslam3 {version}), each run in a child process",
            rows={
                "predicted": ("predicted depth (ORB-SLAM3 RGB-D)", "se3"),
                "gt_depth": ("ground-truth depth (ORB-SLAM3 RGB-D, upper bound)", "se3"),
                "mono": ("monocular (ORB-SLAM3 monocular, Sim(3)-aligned)", "sim3"),
            },
            run=run_orbslam3_backend,
        ),
        "odometry": Backend(
            name="odometry",
            title="cream's built-in odometry (OpenCV RGB-D odometry, essential-matrix monocular baseline)",
            rows={
                "predicted": ("predicted depth (RGB-D odometry: {method})", "se3"),
                "gt_depth": ("ground-truth depth (RGB-D odometry: {method}, upper bound)", "se3"),
                "mono": ("monocular baseline (essential matrix, Sim(3)-aligned)", "sim3"),
            },
            run=run_odometry,
        ),
    },
)


def resolve_backend(name: str) -> tuple[Backend, str]:
    """The backend slam.backend names, and one line saying which runs and why (printed, in every output)."""
    if name != AUTO:
        BACKENDS.lookup(name, also=(AUTO,))
    version = pyorbslam3_version()
    if name == "orbslam3" and version is None:
        raise CreamError(
            f"slam.backend=orbslam3 needs the pyorbslam3 package, which does not import here: {INSTALL} "
            "(or slam.backend=odometry for the built-in odometry)"
        )
    if name == AUTO:
        name = "orbslam3" if version is not None else "odometry"
        why = (
            f"slam.backend=auto: pyorbslam3 {version} imports"
            if version is not None
            else f"slam.backend=auto: pyorbslam3 is not installed ({INSTALL} for ORB-SLAM3)"
        )
    else:
        why = f"slam.backend={name}"
    backend = BACKENDS[name]
    title = backend.title.format(version=version)
    return backend, f"SLAM backend: {title} [{why}]"


def extractor_of(settings: SlamSettings, width: int, height: int) -> OrbExtractor:
    return OrbExtractor.scaled(width, height, **settings.orb)


def prepare_orbslam3(
    seq: Sequence, settings: SlamSettings, dataset: dict[str, Any] | None, extractor: OrbExtractor
) -> dict[str, Any]:
    """Before any depth is predicted: the input checks, then the vocabulary (checked, or built and cached).
    Returns {'path', 'label', 'meta', 'keypoints'}."""
    sensors = ["rgbd", "mono"] if settings.mono else ["rgbd"]
    first = list(islice(seq.frames(), PROBE_FRAMES))
    counts = check_input(seq.name, first, len(seq), seq.K, extractor, sensors)
    h, w = first[0].shape[:2]
    if settings.vocabulary:
        path = Path(settings.vocabulary).expanduser()
        head = check_vocabulary(path)
        label = f"given {path.name} (k={head['k']}, L={head['L']})"
        meta: dict[str, Any] = {"file": str(path), **head}
    else:
        if dataset is None:
            raise CreamError(
                f"no training images for an ORB vocabulary: give slam.vocabulary=<{STANDARD_HINT}>"
            )
        params = settings.vocab
        path, meta = vocabulary_for(dataset, h, w, params, settings.vocab_cache)
        check_vocabulary(path)
        label = (
            f"built from {meta['images']} {dataset.get('name')} training images at {w}x{h} "
            f"(k={params.k}, L={params.levels}, {meta['words']} words)"
        )
    log.info("ORB vocabulary %s (%s)", label, path)
    return {"path": str(path), "label": label, "meta": meta, "keypoints": counts}
