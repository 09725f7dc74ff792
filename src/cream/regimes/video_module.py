"""The video regimes (monodepth2's self-supervision, cream.video): `video` and `video_kd`.

A step reads a batch of windows (cream.data.windows: target frames with their source frames, intrinsics and,
for regime.video.poses=given, camera poses): the student's depth of the target and the relative poses (the
pose network's, trained with the student, or the dataset's) warp each source into the target view; the loss
is the auto-masked photometric loss plus `regime.video.smoothness` times the edge-aware smoothness, plus the
depth loss on labelled targets (their metric scale), and for video_kd `regime.video.teacher_weight` times
kd's loss against the teacher's depth of the same targets (DepthModule.teacher_term: kd's teacher supply and
cache).

The pose network is the module's own child: trained by the same optimiser and kept in train.py's checkpoints
(so a resumed run goes on with it), but never part of the student (`net`): checkpoint readers, export, eval,
bench, predict and slam read the `net.` weights alone, as for every other regime.
"""

from __future__ import annotations

import itertools
import logging
from typing import Any

import torch

from cream.regime_table import VIDEO_STAGES
from cream.regimes.depth_module import DepthModule
from cream.video.geometry import relative_pose
from cream.video.photometric import video_loss
from cream.video.pose_net import PoseNet

log = logging.getLogger(__name__)

MIN_DEPTH = 1e-2  # metres: the warp's depth floor (a student's early output may touch 0)
MOSTLY_MASKED = 0.5  # an epoch with a larger auto-masked share of the pixels is said once


class VideoRegime(DepthModule):
    """video: the photometric loss on windows of ordered frames plus the depth loss on labelled ones."""

    regime = "video"

    def __init__(self, *, video: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.video = video  # cream.settings.video_keys.VideoSettings (frozen)
        self.pose_net = PoseNet() if video.poses == "net" else None
        self._masked: list[float] = []  # this epoch's auto-masked share, per step
        self.automask_history: list[float] = []  # per epoch
        self._said_masked = False

    def trained_parameters(self) -> Any:
        if self.pose_net is None:
            return self.net.parameters()
        return itertools.chain(self.net.parameters(), self.pose_net.parameters())

    def poses(self, batch: dict, target: torch.Tensor, sources: torch.Tensor) -> torch.Tensor:
        """T_target_to_source (B, S, 4, 4): the pose network's, or the dataset's (poses=given)."""
        if self.pose_net is None:
            return relative_pose(batch["T_wc"][:, None].double(), batch["T_wc_sources"].double()).float()
        pairs = [self.pose_net(target, sources[:, i])["T_target_to_source"] for i in range(sources.shape[1])]
        return torch.stack(pairs, 1)

    def video_terms(self, batch: dict, pred: torch.Tensor) -> dict[str, torch.Tensor]:
        """cream.video.photometric.video_loss of the batch's windows with the student's depth `pred`, in
        float32 whatever the trainer's precision (a half-precision pixel coordinate is a quarter pixel off at
        320 pixels)."""
        with torch.autocast(device_type=pred.device.type, enabled=False):
            target, sources = batch["image"].float(), batch["sources"].float()
            T = self.poses(batch, target, sources).float()
            depth = pred.float().clamp(min=MIN_DEPTH)
            return video_loss(target, sources, depth, T, batch["K"].float(), self.video.smoothness)

    def stage_loss(self, stage: str, batch: dict) -> torch.Tensor:
        if stage not in VIDEO_STAGES:
            return super().stage_loss(stage, batch)
        image = self._image(batch)
        pred = self.net(image).float()
        terms = self.video_terms(batch, pred)
        truth = self.depth_loss(pred, batch["depth"], batch["valid"])  # zero where no target has depth
        loss = terms["loss"] + truth
        n = len(pred)
        if stage == "video_kd":
            teacher = self.teacher_term(batch, image, pred)
            self.log("train/video_teacher_loss", teacher, on_step=False, on_epoch=True, batch_size=n)
            loss = loss + self.video.teacher_weight * teacher
        share = float(terms["automask_share"])
        self._masked.append(share)
        for key, value in (
            ("photometric", terms["photometric"]),
            ("smoothness", terms["smoothness"]),
            ("truth_loss", truth),
            ("automask_share", share),
            ("out_of_view_share", terms["out_of_view_share"]),
        ):
            self.log(f"train/video_{key}", value, on_step=False, on_epoch=True, batch_size=n)
        return loss

    def on_train_epoch_end(self) -> None:
        if not self._masked:
            return
        share = sum(self._masked) / len(self._masked)
        self._masked = []
        self.automask_history.append(round(share, 4))
        if share > MOSTLY_MASKED and not self._said_masked:
            self._said_masked = True
            log.warning(
                "regime=%s: %.0f%% of the target pixels were auto-masked in epoch %d (warping made them no "
                "better than the unwarped source frames: the camera barely moves, or the scene moves with "
                "it); training goes on, but little of the video trains the student: widen "
                "regime.video.offsets",
                self.regime, 100 * share, self.current_epoch,
            )  # fmt: skip

    def scale_sources(self) -> list[str]:
        """What gives this run's depth its metric scale: labels, given_poses, teacher; none of them: none."""
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        labelled = dm.frame_counts()["labelled"] if dm is not None else 0
        sources = ["labels"] if labelled else []
        sources += ["given_poses"] if self.video.poses == "given" else []
        if "video_kd" in self.spec.stages and self.distil_align == "none" and self.video.teacher_weight > 0:
            sources.append("teacher")  # a metric teacher; a relative one (scale_shift) gives no scale
        return sources or ["none"]

    def record(self) -> dict[str, Any]:
        v = self.video
        out = super().record()
        out["scale_source"] = self.scale_sources()
        out["video"] = {
            "offsets": list(v.offsets),
            "poses": v.poses,
            "pose_network": "PoseNet (trained with the student, never exported)" if self.pose_net else None,
            "smoothness": v.smoothness,
            "automask_share": self.automask_history,  # per epoch, of all target pixels
        }
        if "video_kd" in self.spec.stages:
            out["video"] |= {"teacher_weight": v.teacher_weight, "align": self.distil_align}
        return out


class VideoGivenRegime(VideoRegime):
    """video_given: video with the dataset's camera poses (metric) in place of the pose network."""

    regime = "video_given"


class VideoDistilRegime(VideoRegime):
    """video_kd: video's loss plus kd's loss against the teacher's depth on the same target frames."""

    regime = "video_kd"


class TensorVideoDistilRegime(VideoRegime):
    """t_video_kd: T's tensor loss on every frame, then video_kd on the windows."""

    regime = "t_video_kd"
