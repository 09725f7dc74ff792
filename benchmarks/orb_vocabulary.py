"""What an ORB vocabulary costs ORB-SLAM3 where it matters: relocalisation and revisits (loop closure).

    python benchmarks/orb_vocabulary.py RUN VOCAB.txt [VOCAB.txt ...] [--depth depth_gt|depth] [--out F.json]

RUN is a `python slam.py slam.backend=orbslam3 ...` run folder of the synthetic world (its orbslam2/ frames,
settings and report.json). From its frames two probes are made, and ORB-SLAM3 RGB-D runs each with every
vocabulary (the standard ORBvoc.txt too, where you have it):
- relocalise: frames 0..A-1, then 10 blank frames (no keypoints: tracking is lost), then the walk resumes at
  frame A/3, a place already mapped. ORB-SLAM3 must find it again through the vocabulary's keyframe database
  (relocalised), or it starts a new map. Reported: how many frames after the gap it relocalised, or not.
- revisit: the walk forward then backward to the start; a loop closure or map merge shows as a map change.
Both report the SE(3) ATE of the frames posed in the largest map, with the vocabulary's load-and-run time.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import cv2
import numpy as np

from cream.data.readers import text_lines
from cream.errors import CreamError
from cream.pose.ate import ate
from cream.pose.orbslam3 import run_orbslam3
from cream.pose.sources import load_sequence
from cream.pose.trajectory import Trajectory
from cream.pose.vocabulary import check_vocabulary
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.settings.slam_keys import sequence_settings

GAP = 10  # blank frames


def probes(n: int) -> dict[str, tuple[list[int | None], int | None]]:
    """Per probe: the original frame index of each probe frame (None: blank), and where the walk resumes
    after the gap (None: no gap)."""
    a = n * 2 // 3
    return {
        "relocalise": ([*range(a), *([None] * GAP), *range(a // 3, n)], a + GAP),
        "revisit": ([*range(n), *range(n - 2, -1, -1)], None),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("vocabularies", type=Path, nargs="+")
    ap.add_argument("--depth", default="depth_gt", help="depth_gt (the ground truth) or depth (predicted)")
    ap.add_argument("--out", type=Path, default=None)
    add_ledger_flag(ap)
    args = ap.parse_args()
    args.run = args.run.resolve()  # the worker joins paths onto the frames' folder
    args.vocabularies = [v.resolve() for v in args.vocabularies]
    logging.basicConfig(level=logging.WARNING)
    folder = args.run / "orbslam2"
    report = json.loads((args.run / "report.json").read_text())
    n_frames = report["frames"]
    frames = [(p[1], p[3]) for _, p in text_lines(folder / "associations.txt")]
    frames = [(rgb, depth.replace("depth/", f"{args.depth}/", 1)) for rgb, depth in frames]
    seq = load_sequence(sequence_settings(_sequence_cfg(args.run)))
    assert len(seq) == n_frames == len(frames), "the run's sequence settings do not match its frames"
    probe_dir = args.run / "vocabulary_probe"
    probe_dir.mkdir(exist_ok=True)
    h, w = cv2.imread(str(folder / frames[0][0])).shape[:2]
    cv2.imwrite(str(probe_dir / "blank_rgb.png"), np.zeros((h, w, 3), np.uint8))
    cv2.imwrite(str(probe_dir / "blank_depth.png"), np.zeros((h, w), np.uint16))
    dt = 1.0 / seq.fps
    rows = []
    for name, (order, resume) in probes(len(frames)).items():
        times = np.arange(len(order)) * dt
        lines = []
        for t, i in zip(times, order, strict=True):
            rgb, depth = (
                (probe_dir / "blank_rgb.png", probe_dir / "blank_depth.png")
                if i is None
                else (folder / frames[i][0], folder / frames[i][1])
            )
            lines.append(f"{t:.6f} {rgb} {t:.6f} {depth}\n")
        assoc = probe_dir / f"{name}.txt"
        assoc.write_text("".join(lines))
        known = [k for k, i in enumerate(order) if i is not None]
        gt = Trajectory(times[known], seq.gt.poses[[order[k] for k in known]])
        for vocab in args.vocabularies:
            head = check_vocabulary(vocab, "vocabulary")
            out = probe_dir / f"{name}_{vocab.stem}"
            out.mkdir(exist_ok=True)
            row = {"probe": name, "vocabulary": str(vocab), "k": head["k"], "L": head["L"]}
            try:
                run = run_orbslam3("probe", "rgbd", folder, str(assoc), vocab, out, name, times)
            except CreamError as err:
                rows.append(row | {"error": str(err)})
                print(json.dumps(rows[-1]))
                continue
            events = run.events()
            back = None
            if resume is not None:  # first tracked frame after the gap, and how it came back
                after = [s for s in run.states[resume:] if s.state in ("OK", "OK_KLT")]
                back = {"frames_to_track": after[0].frame - resume if after else None}
                back["how"] = next((s.event for s in run.states[resume:] if s.event), "never")
            try:
                rmse = ate(run.trajectory, gt, "se3").rmse
            except CreamError:
                rmse = None
            rows.append(
                row
                | {
                    "frames": len(order),
                    "posed": len(run.trajectory),
                    "ate_se3_m": rmse,
                    "wall_s": round(run.wall_s, 2),
                    "track_s": round(run.seconds, 2),
                    "after_gap": back,
                    **events,
                }
            )
            print(json.dumps(rows[-1]))
    if args.out:
        args.out.write_text(json.dumps(rows, indent=2) + "\n")
    to_ledger(args.ledger, rows)


def _sequence_cfg(run: Path) -> dict:
    """The `sequence` node of the run's Hydra config (.hydra/config.yaml)."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
    return OmegaConf.to_container(cfg.sequence, resolve=False)


if __name__ == "__main__":
    main()
