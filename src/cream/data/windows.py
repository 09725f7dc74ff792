"""The training frames of the video regimes: each target frame with its source frames at fixed offsets.

A window is a target frame t of the training split and the frames t + o for each offset o of
`regime.video.offsets`, all of one scene (the synthetic world: one camera walk; TUM: a sequence; KITTI: a
drive's camera), found by their frame numbers (a dataset's `frame_numbers()`, else the frames' positions in
their scene): a target whose window would leave its scene, or whose source a split file leaves out, is
never drawn. A window is seen one way (the dataset's `window()`): the synthetic world's sources share the
target's mirroring, a real dataset's frames one draw of its augmentation (zoom, crop, flip, roll, colour);
the intrinsics K are the target's, and the camera-to-world poses are the view's: a mirrored window's are
T_wc @ F with F = diag(-1, 1, 1, 1) (cream.data.transforms.MIRROR), so that the relative pose
inv(T_wc_source F) T_wc_target F = F T_target_to_source F is the mirrored camera's (cream.video.geometry's
convention: T_target_to_source = inv(T_wc_source) @ T_wc_target), a rolled one's T_wc @ R^T.

Indices are TrainingFrames' (the teacher cache's key). The frames dataset.unlabelled adds (a video file or a
folder, in order) are one more sequence where their camera is known (dataset.unlabelled_intrinsics, scaled
with the resize), without poses; otherwise they are never targets (served with themselves as their sources,
so a cache can still read them).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset, Subset

from cream.data.unlabelled import TrainingFrames
from cream.errors import CreamError


def sequence_of(split: Dataset) -> tuple[Dataset, np.ndarray]:
    """The dataset of ordered frames below `split` (through Subsets) and the index there of each frame."""
    index = np.arange(len(split))
    while isinstance(split, Subset):
        index = np.asarray(split.indices)[index]
        split = split.dataset
    if not all(hasattr(split, a) for a in ("window", "scenes", "poses")):
        raise CreamError(
            f"the training split ({type(split).__name__}) is not a sequence of frames with their cameras: "
            "the video regimes need dataset=synthetic"
        )
    return split, index


def positions(scenes: np.ndarray) -> np.ndarray:
    """Each frame's position in its scene's run of consecutive frames (the frame number of a dataset whose
    records are consecutive frames of their scenes: the synthetic world, TUM RGB-D)."""
    if not len(scenes):
        return np.zeros(0, np.int64)
    starts = np.r_[0, np.flatnonzero(scenes[1:] != scenes[:-1]) + 1]
    run = np.zeros(len(scenes), np.int64)
    run[starts[1:]] = 1
    return np.arange(len(scenes)) - starts[np.cumsum(run)]


def window_sources(scenes: np.ndarray, numbers: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    """(N, S) the index of the frame numbered numbers[t] + o in t's scene, per frame t and offset o; -1 where
    the scene has no such frame (a window leaving its scene, or a frame a split file leaves out)."""
    at = {(int(s), int(n)): i for i, (s, n) in enumerate(zip(scenes, numbers, strict=True))}
    out = np.full((len(scenes), len(offsets)), -1, np.int64)
    for i, (s, n) in enumerate(zip(scenes, numbers, strict=True)):
        for k, o in enumerate(offsets):
            out[i, k] = at.get((int(s), int(n) + o), -1)
    return out


def windows(scenes: np.ndarray, offsets: tuple[int, ...], numbers: np.ndarray | None = None) -> np.ndarray:
    """Per frame of `scenes` (the scene of each frame), whether every frame t + o of t's scene is there;
    `numbers`: the frames' numbers in their scenes (None: their positions, the scenes' frames in order)."""
    numbers = positions(scenes) if numbers is None else numbers
    return (window_sources(scenes, numbers, offsets) >= 0).all(1)


class VideoFrames(TrainingFrames):
    """TrainingFrames whose samples also carry `sources` (S, 3, H, W), `K` (3, 3), `T_wc` (4, 4) of the
    target and `T_wc_sources` (S, 4, 4); `pool("windows")` gives the targets with a whole window."""

    def __init__(
        self,
        frames: TrainingFrames,
        *,
        offsets: tuple[int, ...],
        given_poses: bool = False,
        extra_K: np.ndarray | None = None,
    ) -> None:
        """`given_poses`: the run reads the poses (regime.video.poses=given): every window must have them.
        `extra_K`: the camera of dataset.unlabelled's frames at the training size, which then form one more
        sequence (without poses); None: they are never targets."""
        super().__init__(frames.split, labelled=frames.n_labelled, extra=frames.extra)
        self.offsets = tuple(int(o) for o in offsets)
        self.sequence, self.where = sequence_of(frames.split)
        self.extra_K = None if extra_K is None else torch.from_numpy(np.asarray(extra_K, np.float32))
        scenes = self.sequence.scenes()[self.where]
        numbers = self.sequence.frame_numbers() if hasattr(self.sequence, "frame_numbers") else None
        numbers = numbers[self.where] if numbers is not None else positions(scenes)
        n_extra = len(self) - self.n_split
        top = int(scenes.max()) + 1 if len(scenes) else 0
        extra = np.full(n_extra, top) if extra_K is not None else top + 1 + np.arange(n_extra)
        every = np.concatenate([scenes, extra]).astype(np.int64)
        self.source_at = window_sources(every, np.concatenate([numbers, np.arange(n_extra)]), self.offsets)
        self.has_window = (self.source_at >= 0).all(1)
        if not self.has_window.any():
            raise CreamError(
                f"no training frame has a whole window of regime.video.offsets={list(self.offsets)} inside "
                "its scene: use smaller offsets, longer scenes, or a larger dataset.limit.train"
            )
        if given_poses:
            known = np.isfinite(np.asarray(self.sequence.poses)[self.where]).all(axis=(1, 2))
            known = np.concatenate([known, np.zeros(n_extra, bool)])  # a user's video has no poses
            whole = known[:, None] & known[np.maximum(self.source_at, 0)]  # the target's and its sources'
            lacking = int((self.has_window & ~whole.all(1)).sum())
            if lacking:
                raise CreamError(
                    f"regime.video.poses=given needs the camera pose of every frame of a window, but "
                    f"{lacking} window(s) of the training frames lack one (no groundtruth.txt or "
                    "dataset.odometry_poses, a gap longer than dataset.pose_max_gap, or dataset.unlabelled's)"
                    ": use regime.video.poses=net"
                )

    @property
    def n_windows(self) -> int:
        return int(self.has_window.sum())

    def pool(self, frames: str) -> list[int]:
        """ "windows": the targets of whole windows (the video stages); "labelled" or "all" as TrainingFrames
        (the labelled frames' median depth starts the solver's bias, as for R)."""
        if frames != "windows":
            return super().pool(frames)
        return [i for i in range(len(self)) if self.has_window[i]]

    def _extra_image(self, e: int) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(self.extra[e])).permute(2, 0, 1).float() / 255.0

    def __getitem__(self, i: int) -> dict:
        s, whole = len(self.offsets), bool(self.has_window[i])
        if i >= self.n_split:  # a frame of dataset.unlabelled: one sequence with extra_K, without poses
            e, eye = i - self.n_split, torch.eye(4)
            sources = [int(j) - self.n_split if whole else e for j in self.source_at[i]]
            return {**super().__getitem__(i), "sources": torch.stack([self._extra_image(j) for j in sources]),
                    "K": self.extra_K if self.extra_K is not None else torch.eye(3),
                    "T_wc": eye, "T_wc_sources": eye.expand(s, 4, 4).clone(), "window": whole}  # fmt: skip
        at = int(self.where[i])
        sources = [int(self.where[j]) if whole else at for j in self.source_at[i]]
        target, *seen = self.sequence.window([at, *sources])
        return {
            **self.masked(target, i),
            "sources": torch.stack([f["image"] for f in seen]),
            "K": target["K"],
            "T_wc": target["pose"],
            "T_wc_sources": torch.stack([f["pose"] for f in seen]),
            "window": whole,
        }
