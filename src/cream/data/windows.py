"""The training frames of the video regimes: each target frame with its source frames at fixed offsets.

A window is a target frame t of the training split and the frames t + o for each offset o of
`regime.video.offsets`, all of one scene (the synthetic world: one camera walk); a target whose window would
leave its scene, or the split, is never drawn. A window shares the target's mirroring (the synthetic world
flips per frame): the sources are mirrored with it, the intrinsics K are the target's, and the camera-to-world
poses of a mirrored window are T_wc @ F with F = diag(-1, 1, 1, 1), so that the relative pose
inv(T_wc_source F) T_wc_target F = F T_target_to_source F is the mirrored camera's (cream.video.geometry's
convention: T_target_to_source = inv(T_wc_source) @ T_wc_target).

Indices are TrainingFrames' (the teacher cache's key): the frames dataset.unlabelled adds have no camera,
so they are never targets (served with the target itself as its sources, so a cache can still read them).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset, Subset

from cream.data.unlabelled import TrainingFrames
from cream.errors import CreamError

MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])  # x -> -x: the camera frame of a horizontally flipped image


def sequence_of(split: Dataset) -> tuple[Dataset, np.ndarray]:
    """The dataset of ordered frames below `split` (through Subsets) and the index there of each frame."""
    index = np.arange(len(split))
    while isinstance(split, Subset):
        index = np.asarray(split.indices)[index]
        split = split.dataset
    if not all(hasattr(split, a) for a in ("frame", "flipped", "scenes", "poses")):
        raise CreamError(
            f"the training split ({type(split).__name__}) is not a sequence of frames with their cameras: "
            "the video regimes need dataset=synthetic"
        )
    return split, index


def windows(scenes: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    """Per frame of `scenes` (the scene of each frame, in order), whether every t + o is in t's scene."""
    n = len(scenes)
    ok = np.ones(n, bool)
    at = np.arange(n)
    for o in offsets:
        j = at + o
        inside = (j >= 0) & (j < n)
        same = np.zeros(n, bool)
        same[inside] = scenes[j[inside]] == scenes[inside]
        ok &= same
    return ok


def windows_known(known: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    """Per frame, whether it and every frame t + o (inside the split) have a known pose."""
    ok = known.copy()
    for o in offsets:
        j = np.clip(np.arange(len(known)) + o, 0, len(known) - 1)
        ok &= known[j]
    return ok


class VideoFrames(TrainingFrames):
    """TrainingFrames whose samples also carry `sources` (S, 3, H, W), `K` (3, 3), `T_wc` (4, 4) of the
    target and `T_wc_sources` (S, 4, 4); `pool` gives only the targets with a whole window."""

    def __init__(
        self, frames: TrainingFrames, *, offsets: tuple[int, ...], given_poses: bool = False
    ) -> None:
        """`given_poses`: the run reads the poses (regime.video.poses=given): every window must have them."""
        super().__init__(frames.split, labelled=frames.n_labelled, extra=frames.extra)
        self.offsets = tuple(int(o) for o in offsets)
        self.sequence, self.where = sequence_of(frames.split)
        self.has_window = windows(self.sequence.scenes()[self.where], self.offsets)
        if not self.has_window.any():
            raise CreamError(
                f"no training frame has a whole window of regime.video.offsets={list(self.offsets)} inside "
                "its scene: use smaller offsets, longer scenes, or a larger dataset.limit.train"
            )
        if given_poses:
            known = np.isfinite(np.asarray(self.sequence.poses)[self.where]).all(axis=(1, 2))
            lacking = int((self.has_window & ~windows_known(known, self.offsets)).sum())
            if lacking:
                raise CreamError(
                    f"regime.video.poses=given needs the camera pose of every frame of a window, but "
                    f"{lacking} window(s) of the training split lack one (no groundtruth.txt, or a gap "
                    "longer than dataset.pose_max_gap): use regime.video.poses=net"
                )

    @property
    def n_windows(self) -> int:
        return int(self.has_window.sum())

    def pool(self, frames: str) -> list[int]:
        return [i for i in super().pool(frames) if i < self.n_split and self.has_window[i]]

    def __getitem__(self, i: int) -> dict:
        sample = super().__getitem__(i)
        s = len(self.offsets)
        if i >= self.n_split:  # a frame of dataset.unlabelled: no camera, never a target
            eye = torch.eye(4)
            image = sample["image"]
            return {**sample, "sources": image.expand(s, *image.shape).clone(), "K": torch.eye(3),
                    "T_wc": eye, "T_wc_sources": eye.expand(s, 4, 4).clone(), "window": False}  # fmt: skip
        at, whole = int(self.where[i]), bool(self.has_window[i])
        flip = self.sequence.flipped(at)
        mirror = MIRROR if flip else np.eye(4)
        sources = [int(self.where[i + o]) if whole else at for o in self.offsets]
        poses = np.asarray(self.sequence.poses, np.float64)
        return {
            **sample,
            "sources": torch.stack([self.sequence.frame(j, flip)["image"] for j in sources]),
            "K": self.sequence.frame(at, flip)["K"],
            "T_wc": torch.from_numpy((poses[at] @ mirror).astype(np.float32)),
            "T_wc_sources": torch.from_numpy(
                np.stack([poses[j] @ mirror for j in sources]).astype(np.float32)
            ),
            "window": whole,
        }
