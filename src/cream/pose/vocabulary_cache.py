"""The vocabulary slam.py builds when no ORBvoc.txt is given: from the training images of the checkpoint's
dataset, at the SLAM frames' size, cached under slam.vocab_cache by a hash of everything it depends on."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from cream.io import atomic_file, dumps_json
from cream.pose.vocabulary import VERSION, VocabularyParams, build_vocabulary
from cream.settings.nodes import frozen

log = logging.getLogger(__name__)
# Dataset keys that change how a network trains, not which training images there are (not in the cache key)
TRAINING_KEYS = (
    "batch_size",
    "eval_batch_size",
    "num_workers",
    "min_depth",
    "max_depth",
    "crop",
    "crop_fractional",
)
# What the synthetic world's training images depend on (its cache folder does not matter: it is rendered here)
WORLD_KEYS = ("name", "seed", "height", "width", "hfov_deg", "frames_per_scene", "scenes", "rgb_noise", "fps")


def image_source(dataset: dict[str, Any], height: int, width: int) -> dict[str, Any]:
    """The dataset config as the vocabulary reads it: its training split at the SLAM frames' size, without
    flips or augmentation."""
    d = {k: v for k, v in dataset.items() if k not in TRAINING_KEYS}
    d.update(height=int(height), width=int(width), hflip=False)
    if isinstance(d.get("augment"), dict):
        d["augment"] = {**d["augment"], "enabled": False}
    if d.get("name") == "synthetic":
        d = {k: d[k] for k in WORLD_KEYS}
    return d


def training_images(source: dict[str, Any], n: int) -> Iterator[np.ndarray]:
    """Up to n RGB uint8 training images spread evenly over the split (synthetic: whole rooms, rendered)."""
    if source.get("name") == "synthetic":
        from cream.data.synthetic import WorldSpec, render_scene

        spec = WorldSpec(
            seed=int(source["seed"]),
            height=int(source["height"]),
            width=int(source["width"]),
            hfov_deg=float(source["hfov_deg"]),
            frames_per_scene=int(source["frames_per_scene"]),
            scenes=tuple((k, int(v)) for k, v in source["scenes"].items()),
            rgb_noise=float(source["rgb_noise"]),
            fps=float(source["fps"]),
        )
        rooms = spec.num_scenes("train")
        wanted = min(rooms, math.ceil(n / spec.frames_per_scene))
        for room in np.unique(np.linspace(0, rooms - 1, wanted).round().astype(int)):
            yield from render_scene(spec, "train", int(room))["rgb"][: max(0, n)]
            n -= spec.frames_per_scene
        return
    from cream.data import build_datamodule

    dm = build_datamodule(frozen(source))
    ds = dm.make_dataset("train")
    for i in np.unique(np.linspace(0, len(ds) - 1, min(n, len(ds))).round().astype(int)) if len(ds) else []:
        image = ds[int(i)]["image"]  # (3,H,W) float in [0, 1] at height x width
        yield np.round(image.permute(1, 2, 0).numpy() * 255).clip(0, 255).astype(np.uint8)


def vocabulary_for(
    dataset: dict[str, Any], height: int, width: int, params: VocabularyParams, cache_dir: str | Path
) -> tuple[Path, dict[str, Any]]:
    """A vocabulary built from the dataset's training images at height x width, cached under cache_dir by a
    hash of everything it depends on: (path, what it is: inputs, words, build time)."""
    source = image_source(dataset, height, width)
    inputs = {"version": VERSION, "images_of": source, "params": asdict(params)}
    digest = hashlib.sha256(json.dumps(inputs, sort_keys=True, default=str).encode()).hexdigest()[:12]
    name = f"{source.get('name', 'dataset')}-{width}x{height}-k{params.k}L{params.levels}-{digest}"
    path, meta_path = Path(cache_dir) / f"{name}.txt", Path(cache_dir) / f"{name}.json"
    if path.is_file() and meta_path.is_file():
        log.info("ORB vocabulary from the cache: %s", path)
        return path, json.loads(meta_path.read_text())
    tic = time.perf_counter()
    images = list(training_images(source, params.images))
    log.info(
        "building an ORB vocabulary from %d %s training images at %dx%d",
        len(images),
        source.get("name"),
        width,
        height,
    )
    vocab = build_vocabulary(images, params)
    meta = {
        **inputs,
        "images": len(images),
        "words": vocab.words,
        "nodes": len(vocab.parent) - 1,
        "seconds": round(time.perf_counter() - tic, 1),
        "file": str(path),
    }
    with atomic_file(path) as tmp:
        Path(tmp).write_text(vocab.text())
    with atomic_file(meta_path) as tmp:  # written last: a vocabulary without it is rebuilt
        Path(tmp).write_text(dumps_json(meta, indent=2, sort_keys=True) + "\n")
    log.info(
        "ORB vocabulary: %d words from %d images in %.1f s: %s",
        vocab.words,
        len(images),
        meta["seconds"],
        path,
    )
    return path, meta
