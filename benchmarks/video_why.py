"""Why learning from video does or does not pay: the pose network's error, the photometric loss on
textureless pixels, and the students' depth error there, on the held-out test scenes' own windows.

    python benchmarks/video_why.py <sweep folder>... [--regimes r video video_given] [--out why.json]

For every student of the sweep (best checkpoint) and the test split's windows of the run's offsets (the
synthetic world's walks, with their true depth and camera poses):
- pose (video and video_kd, whose pose network is in train.py's checkpoint as pose_net.*): the true
  rotation between target and source (true_rot_deg, for scale), the rotation error in degrees, the
  angle between the predicted and true translation, and the median ratio of their lengths (the pose
  network's scale: 1 is metric) of T_target_to_source against the truth;
- texture: the share of target pixels whose image gradient |dI/dx| + |dI/dy| (the mean of the channels, in
  [0, 1] per pixel) is under --flat (0.02); with the true depth and poses, the photometric error
  (cream.video's per-pixel minimum over the sources) on flat and textured pixels, and how much it rises when
  the depth is doubled: where it barely rises, the photometric loss cannot tell a depth from another;
- depth: each student's abs_rel, median-scaled per image, on flat and on textured pixels;
- automask: the share of pixels auto-masked per epoch (metrics.json).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from torch.utils.data import DataLoader

from cream.data import build_datamodule
from cream.data.unlabelled import TrainingFrames
from cream.data.windows import VideoFrames
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.runtime.checkpoint import load_trained, read_header
from cream.runtime.checkpoint_io import safe_load
from cream.video import warp
from cream.video.geometry import relative_pose
from cream.video.photometric import min_reprojection
from cream.video.pose_net import PoseNet

POSE_PREFIX = "pose_net."


def pose_net_of(path: Path) -> PoseNet | None:
    """The pose network a video run trained beside its student (None: the run had none)."""
    _, _, _, state = read_header(safe_load(path, what="checkpoint", hint=""), path)
    own = {k.removeprefix(POSE_PREFIX): v for k, v in state.items() if k.startswith(POSE_PREFIX)}
    if not own:
        return None
    net = PoseNet()
    net.load_state_dict(own)
    return net.eval()


def test_windows(dataset_cfg: dict, offsets: tuple[int, ...], batch: int) -> DataLoader:
    cfg = OmegaConf.create(dataset_cfg)
    dm = build_datamodule(cfg)
    dm.setup("test")
    split = dm.datasets["test"]
    frames = VideoFrames(
        TrainingFrames(split, labelled=len(split), extra=None), offsets=offsets, given_poses=True
    )
    keep = frames.pool("windows")
    return DataLoader(torch.utils.data.Subset(frames, keep), batch_size=batch)


def flat_mask(image: torch.Tensor, flat: float) -> torch.Tensor:
    """(B, 1, H, W) bool: pixels whose mean-channel gradient |dx| + |dy| is under `flat`."""
    gray = image.mean(1, keepdim=True)
    dx = torch.zeros_like(gray)
    dy = torch.zeros_like(gray)
    dx[..., :, 1:] = (gray[..., :, 1:] - gray[..., :, :-1]).abs()
    dy[..., 1:, :] = (gray[..., 1:, :] - gray[..., :-1, :]).abs()
    return (dx + dy) < flat


def photometric(batch: dict, depth: torch.Tensor, T: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The per-pixel minimum warped photometric error (B, 1, H, W) of the window with this depth and pose,
    and where some source sees the pixel (B, 1, H, W, bool)."""
    target, sources, K = batch["image"], batch["sources"], batch["K"]
    b, s = sources.shape[:2]
    flat = (sources.flatten(0, 1), depth.repeat_interleave(s, 0))
    warped, valid = warp(*flat, T.reshape(b * s, 4, 4), K.repeat_interleave(s, 0))
    valid = valid.reshape(b, s, *valid.shape[1:])
    parts = min_reprojection(target, warped.reshape(sources.shape), valid, sources)
    return parts["error"], valid.any(1)


def angle_deg(R: torch.Tensor) -> torch.Tensor:
    cos = ((R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return torch.rad2deg(torch.arccos(cos))


def study(run: Path, flat: float, batch: int) -> dict:
    m = json.loads((run / "metrics.json").read_text())
    ckpt = Path(m["best_checkpoint"])
    trained = load_trained(ckpt)
    offsets = tuple(m.get("video", {}).get("offsets") or (-1, 1))
    loader = test_windows(trained.config["dataset"], offsets, batch)
    pose_net = pose_net_of(ckpt)
    sums: dict[str, list] = defaultdict(list)
    with torch.no_grad():
        for b in loader:
            gt, valid = b["depth"], b["valid"]
            sums["true_rot_deg"].extend(
                angle_deg(relative_pose(b["T_wc"][:, None], b["T_wc_sources"])[..., :3, :3])
                .flatten()
                .tolist()
            )
            T = relative_pose(b["T_wc"][:, None].double(), b["T_wc_sources"].double()).float()
            flat_px = flat_mask(b["image"], flat) & valid
            tex_px = ~flat_mask(b["image"], flat) & valid
            sums["flat_share"].append(float(flat_px.sum() / valid.sum()))
            true_depth = torch.where(valid, gt, gt[valid].median().expand_as(gt))
            e1, seen1 = photometric(b, true_depth, T)
            e2, seen2 = photometric(b, 2 * true_depth, T)
            flat_px, tex_px = flat_px & seen1 & seen2, tex_px & seen1 & seen2  # in view at both depths
            for name, px in (("flat", flat_px), ("textured", tex_px)):
                sums[f"pe_true_{name}"].append(float(e1[px].mean()))
                sums[f"pe_rise_{name}"].append(float((e2[px] - e1[px]).mean()))
            pred = trained.net(b["image"]).float()
            for i in range(len(pred)):
                v = valid[i]
                scaled = pred[i] * gt[i][v].median() / pred[i][v].median()
                rel = (scaled - gt[i]).abs() / gt[i].clamp(min=1e-6)
                for name, px in (("flat", flat_px[i]), ("textured", tex_px[i])):
                    if px.any():
                        sums[f"abs_rel_{name}"].append(float(rel[px].mean()))
            if pose_net is not None:
                for s in range(b["sources"].shape[1]):
                    P = pose_net(b["image"], b["sources"][:, s])["T_target_to_source"]
                    G = T[:, s]
                    sums["rot_err_deg"].extend(
                        angle_deg(P[:, :3, :3].transpose(1, 2) @ G[:, :3, :3]).tolist()
                    )
                    tp, tg = P[:, :3, 3], G[:, :3, 3]
                    cos = (tp * tg).sum(-1) / (tp.norm(dim=-1) * tg.norm(dim=-1)).clamp(min=1e-9)
                    sums["trans_angle_deg"].extend(torch.rad2deg(torch.arccos(cos.clamp(-1, 1))).tolist())
                    sums["trans_scale"].extend((tp.norm(dim=-1) / tg.norm(dim=-1).clamp(min=1e-9)).tolist())
    median = ("rot", "trans", "true")  # per pair: the median; per batch: the mean
    out = {k: float(np.median(v) if k.startswith(median) else np.mean(v)) for k, v in sums.items()}
    out["automask_share"] = m.get("video", {}).get("automask_share")
    return {"regime": m["regime"], "seed": m.get("seed"), **out}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sweep", type=Path, nargs="+", help="sweep folders (their */metrics.json)")
    ap.add_argument("--regimes", nargs="+", default=None, help="only these regimes (default: every student)")
    ap.add_argument("--flat", type=float, default=0.02)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--out", type=Path, default=None)
    add_ledger_flag(ap)
    args = ap.parse_args()
    torch.set_grad_enabled(False)
    by: dict[str, list[dict]] = defaultdict(list)
    for path in sorted(p for sweep in args.sweep for p in sweep.glob("*/metrics.json")):
        regime = json.loads(path.read_text())["regime"]
        if regime in ("teacher", "teacher_head") or (args.regimes and regime not in args.regimes):
            continue
        row = study(path.parent, args.flat, args.batch)
        by[row["regime"]].append(row)
    keys = ["flat_share", "pe_true_flat", "pe_true_textured", "pe_rise_flat", "pe_rise_textured"]
    keys += [
        "abs_rel_flat",
        "abs_rel_textured",
        "true_rot_deg",
        "rot_err_deg",
        "trans_angle_deg",
        "trans_scale",
    ]
    summary = {}
    print("| regime | runs | " + " | ".join(keys) + " | automask share per epoch |")
    print("|---|---|" + "---|" * (len(keys) + 1))
    for regime, rows in by.items():
        mean = {k: float(np.mean([r[k] for r in rows])) for k in keys if all(k in r for r in rows)}
        masks = [r["automask_share"] for r in rows if r["automask_share"]]
        curve = np.mean(np.array(masks), axis=0).round(3).tolist() if masks else None
        summary[regime] = {**mean, "automask_share": curve, "runs": len(rows)}
        cells = [f"{mean[k]:.3f}" if k in mean else "-" for k in keys]
        print(f"| {regime} | {len(rows)} | " + " | ".join(cells) + f" | {curve or '-'} |")
    if args.out:
        args.out.write_text(json.dumps(summary, indent=2))
    to_ledger(args.ledger, summary)


if __name__ == "__main__":
    main()
