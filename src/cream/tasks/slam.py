"""The SLAM task (predicted depth as an RGB-D sensor, Sec. IV-B) and the ATE scoring command.

`python slam.py ckpt=PATH [sequence.source=...] [slam.backend=auto|orbslam3|odometry]` writes, in its run
folder: orbslam2/ (an RGB-D sequence and the settings ORB-SLAM2 and ORB-SLAM3 read, with run_orbslam2.sh),
traj_*.txt (TUM format; KITTI format too for kitti_odometry; ORB-SLAM3 also traj_*_keyframes.txt and
tracking_*.tsv, its state per frame), table4.md / table4.json (ATE), fig9_trajectories.png, fig10_scale.png
and report.json. `python ate.py est=PATH ref=PATH` scores any two trajectory files and prints JSON.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from omegaconf import DictConfig
from rich.progress import track

from cream.errors import CreamError
from cream.io import atomic_write_bytes, atomic_write_json
from cream.pose.ate import AteResult, ate, require_evo
from cream.pose.orbslam import write_orbslam_folder
from cream.pose.slam_backends import SlamJob, extractor_of, prepare_orbslam3, resolve_backend
from cream.pose.sources import Sequence, load_sequence
from cream.pose.trajectory import read_times, read_trajectory, write_trajectory
from cream.runtime.predictor import UNTRAINED, load_predictor
from cream.settings.slam_keys import slam_settings

log = logging.getLogger(__name__)


def table_markdown(sequence: str, rows: list[dict[str, Any]], note: str) -> str:
    orb = any(r.get("tracking") for r in rows)  # ORB-SLAM3 rows say how tracking went and which vocabulary
    head = "| Sequence | Depth source | Alignment | ATE RMSE [m] | Lost frames | Tracking fps |"
    head += " Tracking | Vocabulary |\n" if orb else "\n"
    head += "|---|---|---|---:|---:|---:|" + ("---|---|\n" if orb else "\n")
    body = "".join(
        f"| {sequence} | {r['label']} | {r['alignment']} | {_rmse_text(r)} | {r['lost']} / {r['frames']} | "
        f"{r['fps']:.1f} |" + (f" {r['tracking']} | {r['vocabulary']} |\n" if orb else "\n")
        for r in rows
    )
    return f"Table IV: Absolute Trajectory Error (RMSE, metres)\n\n{head}{body}\n{note}\n"


def _rmse_text(r: dict[str, Any]) -> str:
    return "n/a" if r["rmse"] is None else f"{r['rmse']:.4f}"


def slam(cfg: DictConfig) -> dict[str, Any]:
    s = slam_settings(cfg)
    out = Path(s.output_dir)
    seq = load_sequence(s.sequence)
    if len(seq) < 2:
        raise CreamError(f"sequence {seq.name} has {len(seq)} frame(s): odometry needs at least 2")
    backend, backend_line = resolve_backend(s.backend)
    print(backend_line)
    log.info("%s", backend_line)
    predictor = load_predictor(s.ckpt, log_dir=s.log_dir)
    h, w = seq.frame(0).shape[:2]
    extractor = extractor_of(s, w, h)
    vocabulary = None
    if backend.name == "orbslam3":  # checks and vocabulary before minutes of depth prediction
        vocabulary = prepare_orbslam3(seq, s, predictor.dataset or dict(s.dataset), extractor)
    job = SlamJob(
        settings=s,
        out=out,
        backend=backend,
        line=backend_line,
        max_depth=float(s.odometry.max_depth or predictor.max_depth),
        vocabulary=vocabulary,
    )
    spent = [0.0]

    def rgbd():
        for rgb in track(seq.frames(), total=len(seq), description="predicting depth", transient=True):
            tic = time.perf_counter()
            depth = predictor(rgb)
            spent[0] += time.perf_counter() - tic
            yield rgb, depth

    gt_depths = seq.gt_depths() if s.gt_depth and seq.depth is not None else None
    orb = write_orbslam_folder(
        out / "orbslam2",
        rgbd(),
        seq.timestamps,
        seq.K,
        seq.fps,
        predictor.max_depth,
        seq.baseline_m,
        gt_depths=gt_depths,
        extractor=extractor,
    )
    runs = backend.run(seq, orb, job)
    for key, run in runs.items():
        write_trajectory(out / f"traj_{key}.txt", run.trajectory, "tum")
        if hasattr(run, "keyframes"):
            write_trajectory(out / f"traj_{key}_keyframes.txt", run.keyframes, "tum")
        if s.sequence.source == "kitti_odometry":
            write_trajectory(out / f"traj_{key}_kitti.txt", run.trajectory, "kitti")
    report = {
        "sequence": seq.name,
        "frames": len(seq),
        "depth_network": predictor.label,
        "smoke_test_only": predictor.label == UNTRAINED,
        "prediction_fps": len(seq) / spent[0] if spent[0] else None,
        "backend": backend.name,
        "backend_line": backend_line,
        "vocabulary": vocabulary,
        "orbslam2": orb,
        "runs": {k: r.summary() for k, r in runs.items()},
    }
    if seq.gt is not None:
        report["table4"] = score_runs(seq, runs, job, predictor.label)
    else:
        log.warning("sequence %s has no ground-truth trajectory: no ATE, no plots", seq.name)
    atomic_write_json(out / "report.json", report)
    print(f"ORB-SLAM2 (from its checkout): {orb['command']}")
    print(f"report: {out / 'report.json'}")
    return report


def score_runs(seq: Sequence, runs: dict[str, Any], job: SlamJob, label: str) -> list:
    """Table IV and Figs. 9-10, written to the job's run folder."""
    require_evo()  # before the rows: a missing extra is one line, not n/a everywhere
    from cream.figures.trajectories import (  # matplotlib comes with the slam extra
        plot_scale,
        plot_trajectories,
    )

    results: dict[str, AteResult] = {}
    rows = []
    s, out, backend, backend_line, vocabulary = job.settings, job.out, job.backend, job.line, job.vocabulary
    for key, run in runs.items():
        name, alignment = backend.rows[key]
        name = name.format(method=s.odometry.method)
        row = {
            "key": key,
            "label": name,
            "frames": run.frames,
            "lost": len(run.lost),
            "fps": run.fps,
            "tracking": run.tracking_text() if hasattr(run, "tracking_text") else None,
            "vocabulary": vocabulary["label"] if vocabulary else None,
        }
        try:
            results[name] = ate(run.trajectory, seq.gt, alignment, s.ate_max_dt)
            rows.append(row | results[name].to_dict())
        except CreamError as err:  # e.g. an odometry that never moved: that row has no ATE, the others do
            log.warning("no ATE for %s: %s", name, err)
            rows.append(row | {"rmse": None, "alignment": alignment, "error": str(err)})
    note = f"Depth network: {label}. {backend_line}." + (
        f" Vocabulary: {vocabulary['label']} ({vocabulary['path']})." if vocabulary else ""
    )
    note += " WARNING: untrained network, smoke test only." if label == UNTRAINED else ""
    if vocabulary:
        note += (
            " Lost frames: frames ORB-SLAM3 did not track (before initialisation, or lost: it extrapolates a "
            "pose for those) or left out of its saved trajectory (a smaller map); the ATE is over the saved "
            "trajectory's frames."
        )
    table = {"sequence": seq.name, "network": label, "backend": backend.name, "backend_line": backend_line}
    atomic_write_json(out / "table4.json", table | {"vocabulary": vocabulary, "rows": rows})
    atomic_write_bytes(out / "table4.md", table_markdown(seq.name, rows, note.strip()).encode())
    if results:
        by = "ORB-SLAM3" if backend.name == "orbslam3" else "built-in odometry"  # the figures say it too
        plot_trajectories(
            results, out / "fig9_trajectories.png", f"{seq.name}: trajectories (top-down), {by}"
        )
        window = s.scale_window
        plot_scale(results, out / "fig10_scale.png", window, f"{seq.name}: scale along the trajectory, {by}")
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
