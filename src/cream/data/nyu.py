"""NYU Depth v2: the official labelled .mat (HDF5, read lazily) with splits.mat, or the "sync" list layout."""

from __future__ import annotations

import os
import zlib
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import scipy.io

from cream.data.readers import (
    SampleError,
    check_same_size,
    list_error,
    pixel_cap,
    read_depth,
    read_rgb,
    require_file,
    require_root,
    text_lines,
)
from cream.data.real import Inventory, RealDataModule, Record, Source
from cream.data.transforms import Frame, intrinsics_matrix
from cream.errors import CreamError

NYU_INTRINSICS = (518.8579, 519.4696, 325.5824, 253.7362)  # fx, fy, cx, cy at 640x480
LAYOUT = {
    "labelled": "nyu_depth_v2_labeled.mat and splits.mat",
    "sync": "<scene>/rgb_XXXXX.jpg and <scene>/sync_depth_XXXXX.png listed by dataset.lists",
}
GT = {"depths": "labelled depths (filled)", "rawDepths": "labelled rawDepths (raw Kinect, holes invalid)"}


def resolve(root: Path, rel: str) -> Path:
    """List paths are relative to the root (BTS's lists start with '/', which means the root too)."""
    path = Path(rel)
    return path if path.is_absolute() and path.exists() else root / rel.lstrip("/")


def read_splits(path: Path, n: int) -> tuple[np.ndarray, np.ndarray]:
    """0-based train and test indices from the official MATLAB v5 splits.mat (1-based column vectors)."""
    require_file(path, "NYU splits file", "the official splits.mat with trainNdxs and testNdxs")
    try:
        mat = scipy.io.loadmat(str(path))
    except (ValueError, NotImplementedError, OSError) as err:
        raise CreamError(f"cannot read NYU splits file {path} as a MATLAB v5 .mat: {err}") from None
    out = []
    for key in ("trainNdxs", "testNdxs"):
        if key not in mat:
            found = ", ".join(k for k in mat if not k.startswith("__"))
            raise CreamError(f"NYU splits file {path} has no '{key}' (found: {found})")
        idx = np.asarray(mat[key]).astype(np.int64).ravel() - 1
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise CreamError(f"NYU splits file {path}: {key} indexes outside the {n} frames of the .mat")
        out.append(idx)
    return out[0], out[1]


class NyuSource(Source):
    name = "nyu"

    def __init__(self, cfg: dict) -> None:
        super().__init__(cfg)
        if cfg["layout"] not in LAYOUT:
            raise CreamError(f"unknown dataset.layout '{cfg['layout']}' for nyu (valid: {', '.join(LAYOUT)})")
        if cfg["gt"] not in GT:
            raise CreamError(f"unknown dataset.gt '{cfg['gt']}' for nyu (valid: {', '.join(GT)})")
        self.root = Path(cfg["root"])
        self.mat_path = self.root / cfg["labelled_file"]
        self._h5: h5py.File | None = None
        self._pid = -1

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_h5": None}  # each loader worker opens its own handle

    def protocol(self) -> dict[str, Any]:
        gt = GT[self.cfg["gt"]] if self.cfg["layout"] == "labelled" else "sync depth PNGs (mm)"
        return {**super().protocol(), "layout": self.cfg["layout"], "gt": gt}

    # ------------------------------------------------------------------------------------------- labelled
    def h5(self) -> h5py.File:
        """The labelled file, opened lazily once per process (an HDF5 handle must not cross a fork)."""
        if self._h5 is None or self._pid != os.getpid():
            require_file(self.mat_path, "NYU labelled file", f"expected {LAYOUT['labelled']} in {self.root}")
            try:
                self._h5 = h5py.File(self.mat_path, "r")
            except OSError:
                raise CreamError(
                    f"{self.mat_path} is not a MATLAB v7.3 (HDF5) file: expected nyu_depth_v2_labeled.mat"
                ) from None
            self._pid = os.getpid()
            self._check(self._h5)
        return self._h5

    def _check(self, f: h5py.File) -> None:
        for key in ("images", self.cfg["gt"]):
            if key not in f:
                raise CreamError(
                    f"{self.mat_path} has no dataset '{key}' (found: {', '.join(f.keys())}); "
                    "expected the official nyu_depth_v2_labeled.mat"
                )
        img, dep = f["images"], f[self.cfg["gt"]]
        if img.ndim != 4 or img.shape[1] != 3 or dep.shape != (img.shape[0], *img.shape[2:]):
            raise CreamError(
                f"{self.mat_path}: images {img.shape} / {self.cfg['gt']} {dep.shape} are not (N,3,W,H) / "
                "(N,W,H) as in nyu_depth_v2_labeled.mat"
            )

    def _labelled(self, split: str) -> Inventory:
        n = len(self.h5()["images"])
        train, test = read_splits(self.root / self.cfg["splits_file"], n)
        key = str(self.mat_path)
        use_test = split == "test" or (split == "val" and not self.holds_out())
        records = [Record(f"{key}[{i}]", int(i), int(i)) for i in (test if use_test else train)]
        if not use_test and self.holds_out():
            names = self._scene_names() if not int(self.cfg["val_count"]) else {}
            records = self._hold_out(split, records, lambda r: names.get(r.rgb, ""))
        return Inventory(split, records, source=f"{key} + {self.cfg['splits_file']}")

    def _scene_names(self) -> dict[int, str]:
        """Frame index -> scene name, from the labelled file's `scenes` cell array (MATLAB char arrays)."""
        f = self.h5()
        if "scenes" not in f:
            raise CreamError(
                f"{self.mat_path} has no 'scenes' field to hold whole scenes out for validation; "
                "set dataset.val_scenes=0 dataset.val_count=N (the last N training frames) instead"
            )
        refs = np.asarray(f["scenes"]).ravel()
        return {i: "".join(map(chr, np.asarray(f[ref]).ravel())) for i, ref in enumerate(refs)}

    def _explicit_val(self) -> bool:
        return self.cfg["layout"] == "sync" and "val" in (self.cfg["lists"] or {})

    def holds_out(self) -> bool:
        """Whether val is held out of the training split (an explicit sync val list wins)."""
        held = int(self.cfg["val_count"]) > 0 or float(self.cfg["val_scenes"]) > 0
        return held and not self._explicit_val()

    def val_is_test(self) -> bool:
        """val_scenes=0 val_count=0 without a val list: val is the test split, as most NYU code has it."""
        return not self.holds_out() and not self._explicit_val()

    def _hold_out(self, split: str, records: list, scene_of) -> list:
        """The train or val part of the training records: the last val_count frames, or whole scenes
        (the val_scenes fraction of them, picked by a hash of the name), so no room is in both."""
        held = int(self.cfg["val_count"])
        if held:
            return records[-held:] if split == "val" else records[:-held]
        scenes = sorted({scene_of(r) for r in records}, key=lambda s: (zlib.crc32(s.encode()), s))
        count = max(1, round(float(self.cfg["val_scenes"]) * len(scenes)))
        val = set(scenes[:count]) if len(scenes) > 1 else set()
        return [r for r in records if (scene_of(r) in val) == (split == "val")]

    # ----------------------------------------------------------------------------------------------- sync
    def _sync(self, split: str) -> Inventory:
        lists = self.cfg["lists"] or {}
        which = split
        if split == "val" and "val" not in lists:
            which = "train" if self.holds_out() else "test"
        if which not in lists:
            raise CreamError(f"dataset.lists.{which} is not set: name the list file of the {which} split")
        path = resolve(self.root, lists[which])
        records, missing = [], []
        for number, fields in text_lines(path):
            if len(fields) not in (2, 3):
                raise list_error(path, number, f"{len(fields)} fields", "<rgb path> <depth path> <focal>")
            try:
                focal = float(fields[2]) if len(fields) == 3 else None
            except ValueError:
                raise list_error(
                    path, number, f"focal '{fields[2]}' is not a number", "rgb depth 518.8579"
                ) from None
            rgb, depth = resolve(self.root, fields[0]), resolve(self.root, fields[1])
            gone = [str(p) for p in (rgb, depth) if not p.is_file()]
            missing += gone
            if not gone:
                records.append(Record(key=str(rgb), rgb=str(rgb), depth=str(depth), meta={"focal": focal}))
        if which == "train" and self.holds_out():  # the scene is the folder: <scene>/rgb_XXXXX.jpg
            records = self._hold_out(split, records, lambda r: Path(r.rgb).parent.name)
        return Inventory(split, records, missing=missing, source=str(path))

    # --------------------------------------------------------------------------------------------- common
    def inventory(self, split: str) -> Inventory:
        require_root(self.root, "nyu", LAYOUT[self.cfg["layout"]])
        return self._labelled(split) if self.cfg["layout"] == "labelled" else self._sync(split)

    def _K(self, focal: float | None) -> np.ndarray:
        fx, fy, cx, cy = self.cfg["intrinsics"] or NYU_INTRINSICS
        if focal is not None and not self.cfg["intrinsics"]:
            fx = fy = focal
        return intrinsics_matrix(fx, fy, cx, cy)

    def load(self, record: Record) -> Frame:
        if self.cfg["layout"] == "sync":
            cap = pixel_cap(self.cfg)
            rgb = read_rgb(record.rgb, cap)
            depth = read_depth(record.depth, float(self.cfg["depth_scale"]), max_pixels=cap)
            check_same_size(rgb, depth, record.rgb, record.depth)
            return Frame(rgb, depth, self._K(record.meta.get("focal")))
        f = self.h5()
        try:  # MATLAB is column-major: h5py sees (3, W, H) and (W, H)
            rgb = np.ascontiguousarray(f["images"][record.rgb].transpose(2, 1, 0))
            depth = np.ascontiguousarray(f[self.cfg["gt"]][record.depth].T, dtype=np.float32)
        except (OSError, KeyError) as err:
            raise SampleError(f"cannot read frame {record.key}: {err}") from None
        depth[~np.isfinite(depth)] = 0.0
        return Frame(rgb, depth, self._K(None))


class NyuDataModule(RealDataModule):
    source_cls = NyuSource

    @property
    def val_split(self) -> str:
        return "test" if self.source.val_is_test() else "val"
