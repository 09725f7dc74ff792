"""The SLAM task (predicted depth as an RGB-D sensor, Sec. IV-B) and the ATE scoring command.

`python slam.py ckpt=PATH [sequence.source=...]` writes, in its run folder: orbslam2/ (an RGB-D sequence and
settings ORB-SLAM2 reads directly, with run_orbslam2.sh), traj_*.txt (TUM format; KITTI format too for
kitti_odometry), table4.md / table4.json (ATE), fig9_trajectories.png, fig10_scale.png and report.json.
`python ate.py est=PATH ref=PATH` scores any two trajectory files and prints JSON.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig
from rich.progress import track

from cream.config import to_dict
from cream.data.readers import read_depth, text_lines
from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json
from cream.pose.ate import AteResult, ate, require_evo
from cream.pose.odometry import OdometryRun, mono_odometry, rgbd_odometry
from cream.pose.orbslam import write_orbslam_folder
from cream.pose.sources import Sequence, load_sequence
from cream.pose.trajectory import read_times, read_trajectory, write_trajectory
from cream.runtime.predictor import UNTRAINED, load_predictor

log = logging.getLogger(__name__)
ROWS = {  # Table IV: run key -> (label, alignment)
    "predicted": ("predicted depth (RGB-D odometry)", "se3"),
    "gt_depth": ("ground-truth depth (RGB-D odometry, upper bound)", "se3"),
    "mono": ("monocular baseline (essential matrix, Sim(3)-aligned)", "sim3"),
}


def table_markdown(sequence: str, rows: list[dict[str, Any]], note: str) -> str:
    head = "| Sequence | Depth source | Alignment | ATE RMSE [m] | Lost frames | Odometry fps |\n"
    head += "|---|---|---|---:|---:|---:|\n"
    body = "".join(
        f"| {sequence} | {r['label']} | {r['alignment']} | "
        f"{_rmse_text(r)} | "
        f"{r['lost']} / {r['frames']} | {r['fps']:.1f} |\n"
        for r in rows
    )
    return f"Table IV: Absolute Trajectory Error (RMSE, metres)\n\n{head}{body}\n{note}\n"


def _rmse_text(r: dict[str, Any]) -> str:
    return "n/a" if r["rmse"] is None else f"{r['rmse']:.4f}"


def run_odometries(seq: Sequence, folder: Path, factor: float, cfg: DictConfig, max_depth: float) -> dict:
    """The three trajectories: RGB-D odometry on predicted and ground-truth depth, and monocular."""
    start = seq.gt.poses[0] if seq.gt is not None and np.isfinite(seq.gt.poses[0]).all() else np.eye(4)
    o = cfg.odometry
    kw = dict(
        method=o.method,
        min_depth=float(o.min_depth),
        max_depth=max_depth,
        max_speed=float(o.max_speed or seq.max_speed),
        max_depth_diff=float(o.max_depth_diff),
    )
    names = [line[1] for _, line in text_lines(folder / "depth.txt")]
    predicted = (read_depth(folder / n, factor) for n in names)  # exactly what ORB-SLAM2 will read
    runs = {"predicted": rgbd_odometry(seq.frames(), predicted, seq.K, seq.timestamps, start, **kw)}
    if cfg.gt_depth and seq.depth is not None:
        runs["gt_depth"] = rgbd_odometry(seq.frames(), seq.gt_depths(), seq.K, seq.timestamps, start, **kw)
    if cfg.mono:
        runs["mono"] = mono_odometry(seq.frames(), seq.K, seq.timestamps, start)
    return runs


def slam(cfg: DictConfig) -> dict[str, Any]:
    out = Path(cfg.paths.output_dir)
    seq = load_sequence(to_dict(cfg.sequence))
    if len(seq) < 2:
        raise CreamError(f"sequence {seq.name} has {len(seq)} frame(s): odometry needs at least 2")
    predictor = load_predictor(cfg.ckpt, log_dir=cfg.paths.log_dir)
    max_depth = float(cfg.odometry.max_depth or predictor.max_depth)
    spent = [0.0]

    def rgbd():
        for rgb in track(seq.frames(), total=len(seq), description="predicting depth", transient=True):
            tic = time.perf_counter()
            depth = predictor(rgb)
            spent[0] += time.perf_counter() - tic
            yield rgb, depth

    orb = write_orbslam_folder(
        out / "orbslam2", rgbd(), seq.timestamps, seq.K, seq.fps, predictor.max_depth, seq.baseline_m
    )
    runs = run_odometries(seq, out / "orbslam2", orb["depth_map_factor"], cfg, max_depth)
    for key, run in runs.items():
        write_trajectory(out / f"traj_{key}.txt", run.trajectory, "tum")
        if cfg.sequence.source == "kitti_odometry":
            write_trajectory(out / f"traj_{key}_kitti.txt", run.trajectory, "kitti")
    report = {
        "sequence": seq.name,
        "frames": len(seq),
        "depth_network": predictor.label,
        "smoke_test_only": predictor.label == UNTRAINED,
        "prediction_fps": len(seq) / spent[0] if spent[0] else None,
        "orbslam2": orb,
        "odometry": {k: r.summary() for k, r in runs.items()},
    }
    if seq.gt is not None:
        report["table4"] = score_runs(seq, runs, out, cfg, predictor.label)
    else:
        log.warning("sequence %s has no ground-truth trajectory: no ATE, no plots", seq.name)
    atomic_write_json(out / "report.json", report)
    print(f"ORB-SLAM2 (from its checkout): {orb['command']}")
    print(f"report: {out / 'report.json'}")
    return report


def score_runs(seq: Sequence, runs: dict[str, OdometryRun], out: Path, cfg: DictConfig, label: str) -> list:
    require_evo()  # before the rows: a missing extra is one line, not n/a everywhere
    from cream.figures.trajectories import (  # matplotlib comes with the slam extra
        plot_scale,
        plot_trajectories,
    )

    results: dict[str, AteResult] = {}
    rows = []
    for key, run in runs.items():
        name, alignment = ROWS[key]
        name = name.replace("RGB-D odometry", f"RGB-D odometry: {cfg.odometry.method}")
        row = {
            "key": key,
            "label": name,
            "frames": len(run.trajectory),
            "lost": len(run.lost),
            "fps": run.fps,
        }
        try:
            results[name] = ate(run.trajectory, seq.gt, alignment, float(cfg.ate_max_dt))
            rows.append(row | results[name].to_dict())
        except CreamError as err:  # e.g. an odometry that never moved: that row has no ATE, the others do
            log.warning("no ATE for %s: %s", name, err)
            rows.append(row | {"rmse": None, "alignment": alignment, "error": str(err)})
    note = f"Depth network: {label}. " + (
        "WARNING: untrained network, smoke test only." if label == UNTRAINED else ""
    )
    atomic_write_json(out / "table4.json", {"sequence": seq.name, "network": label, "rows": rows})
    atomic_write_bytes(out / "table4.md", table_markdown(seq.name, rows, note.strip()).encode())
    if results:
        plot_trajectories(results, out / "fig9_trajectories.png", f"{seq.name}: trajectories (top-down)")
        window = int(cfg.scale_window)
        plot_scale(results, out / "fig10_scale.png", window, f"{seq.name}: scale along the trajectory")
    for r in rows:
        log.info("ATE %s: %s m (%s, %d lost)", r["label"], _rmse_text(r), r["alignment"], r["lost"])
    return rows


def score(cfg: DictConfig) -> dict[str, Any]:
    """`python ate.py est=... ref=...`: the ATE of two trajectory files as JSON on stdout."""
    times = None
    if cfg.times:
        times = read_times(cfg.times)
    est = read_trajectory(cfg.est, cfg.est_format, times)
    ref = read_trajectory(cfg.ref, cfg.ref_format, times)
    result = ate(est, ref, str(cfg.alignment), float(cfg.max_dt)).to_dict()
    print(json.dumps({"est": str(cfg.est), "ref": str(cfg.ref), **result}, indent=2))
    return result
