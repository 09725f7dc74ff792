"""`python report.py`: the Table II comparison of a teacher and its students, from run folders."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import cv2
import pytest
from omegaconf import open_dict

from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.tasks.report import report
from helpers.cli import run_cli
from helpers.config import compose_cfg


def run_report(root: Path, data_dir: Path, out: str, *overrides: str) -> dict:
    cfg = compose_cfg(list(overrides), root, data_dir, name="report")
    with open_dict(cfg):
        cfg.paths.output_dir = str(root / out)
    return report(cfg)


def multirun(root: Path, trained: dict) -> Path:
    """A multirun-shaped folder (<num>_<regime> job folders) over the two runs, out of order on disk."""
    sweep = root / "sweep"
    for name, regime in (("1_r", "r"), ("0_teacher", "teacher")):
        (sweep / name).mkdir(parents=True, exist_ok=True)
        shutil.copy(trained[regime] / "metrics.json", sweep / name / "metrics.json")
    return sweep


@pytest.mark.slow
def test_report_on_two_runs_has_the_teacher_as_baseline_row(runs, data_dir):
    result = run_report(runs["root"], data_dir, "rep", f"runs=[{runs['r']},{runs['teacher']}]", "title=Tiny")
    out = runs["root"] / "rep"
    lines = (out / "report.md").read_text().splitlines()
    assert lines[0] == "# Tiny"
    metric = lines[: next(i for i, line in enumerate(lines) if line.startswith("Median-scaled per image"))]
    rows = [line for line in metric if line.startswith("| ")]
    scaled = [line for line in lines[len(metric) :] if line.startswith("| ")]
    assert scaled[1].startswith("| R |") and len(scaled) == 2  # the students median-scaled, the teacher not
    assert rows[0] == "| Method | Rel | RMS | RMSlog | δ | δ² | δ³ |"
    assert rows[1].startswith("| Teacher (baseline) |") and rows[2].startswith("| Real-time networks |")
    assert rows[3].startswith("| R |") and len(rows) == 4
    trained = json.loads((runs["r"] / "metrics.json").read_text())["test"]
    assert f"| {trained['abs_rel']:.3f} | {trained['rmse']:.3f} |" in rows[3]
    assert f"{100 * trained['delta1']:.1f}%" in rows[3]
    assert any(line.startswith("Protocol: synthetic test split") for line in lines)
    table = list(csv.DictReader((out / "report.csv").read_text().splitlines()))
    assert [r["regime"] for r in table] == ["teacher", "r"]
    assert {k: float(table[1][k]) for k in METRIC_KEYS} == pytest.approx(trained, abs=1e-6)
    assert cv2.imread(str(out / "report.png")).shape == (2 * 260, 3 * 320, 3)
    assert [r["regime"] for r in result["rows"]] == ["teacher", "r"]


@pytest.mark.slow
def test_mixed_protocols_are_refused_or_printed_per_row(runs, data_dir):
    other = runs["root"] / "cropped"
    other.mkdir(exist_ok=True)
    result = json.loads((runs["r"] / "metrics.json").read_text())
    result["protocol"]["crop"] = [4, 44, 4, 60]
    (other / "metrics.json").write_text(json.dumps(result))
    args = f"runs=[{runs['teacher']},{other}]"
    with pytest.raises(
        CreamError, match=r"different protocols \(crop differ; crop: Teacher \(baseline\): None"
    ):
        run_report(runs["root"], data_dir, "rep_mixed", args)
    mixed = run_report(runs["root"], data_dir, "rep_mixed", args, "allow_mixed=true")
    assert (
        "| Protocol |" in mixed["table"].splitlines()[0] and "crop [4.0, 44.0, 4.0, 60.0]" in mixed["table"]
    )


@pytest.mark.slow
def test_report_command_reads_a_multirun_folder_and_logs_to_wandb_offline(runs, data_dir, tmp_path):
    sweep = multirun(tmp_path, runs)
    proc = run_cli(["report.py", f"runs={sweep}", "wandb.enabled=true"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (out,) = (tmp_path / "logs/report/runs").iterdir()
    assert {"report.md", "report.csv", "report.png", "report.json"} <= {p.name for p in out.iterdir()}
    assert [r["regime"] for r in json.loads((out / "report.json").read_text())["rows"]] == ["teacher", "r"]
    assert list((out / "wandb").glob("offline-run-*")), "no offline W&B run in the report folder"


def test_folder_without_results_is_named(tmp_path, data_dir):
    (tmp_path / "empty").mkdir()
    with pytest.raises(CreamError, match=r"empty holds no metrics.json, nor do its sub-folders"):
        run_report(tmp_path, data_dir, "rep", f"runs={tmp_path / 'empty'}")


def fake_runs(root: Path, values: dict[str, list[float]], repeat: bool = False) -> Path:
    """A multirun folder of train.py-shaped results: abs_rel per regime and seed (others derived)."""
    sweep = root / "seeds"
    n = 0
    for regime, rels in values.items():
        for seed, rel in enumerate(rels):
            job = sweep / f"{n}_{regime}_seed{seed}"
            job.mkdir(parents=True)
            test = {k: rel for k in METRIC_KEYS} | {f"delta{i}": 1 - rel * i / 4 for i in (1, 2, 3)}
            result = {"regime": regime, "seed": 0 if repeat else seed, "experiment": "ablation", "test": test}
            result["protocol"] = {
                "dataset": "synthetic",
                "split": "test",
                "min_depth": 0.001,
                "max_depth": 10.0,
            }
            (job / "metrics.json").write_text(json.dumps(result))
            n += 1
    return sweep


def test_report_over_seeds_gives_mean_std_and_paired_differences(tmp_path, data_dir):
    rels = {"teacher": [0.10, 0.12, 0.11], "r": [0.30, 0.20, 0.25], "t": [0.29, 0.21, 0.20]}
    rels |= {"tr": [0.25, 0.16, 0.19], "t_tr": [0.31, 0.19, 0.26]}
    result = run_report(tmp_path, data_dir, "rep", f"runs={fake_runs(tmp_path, rels)}")
    lines = result["table"].splitlines()
    assert lines[0] == "| Method | seeds | Rel | RMS | RMSlog | δ | δ² | δ³ |"
    (r_row,) = [row for row in lines if row.startswith("| R | 3 |")]
    assert "0.250 ± 0.050" in r_row  # sample std over the seeds
    # TR - R: -0.05, -0.04, -0.06: mean -0.05, sd 0.01, t(0.975, 2) = 4.303: -0.05 ± 4.303 * 0.01 / sqrt(3)
    (tr_row,) = [row for row in lines if row.startswith("| TR | 3 |")]
    assert "**0.200 ± 0.046**" in tr_row  # the interval excludes zero
    (t_row,) = [row for row in lines if row.startswith("| T | 3 |")]
    assert "**" not in t_row  # better on average (2 of 3 seeds), but the interval holds zero
    (t_diff,) = [row for row in lines if row.startswith("| T − R |")]
    assert "-0.017 [-0.093, +0.059] 2/3, p 0.5 (1)" in t_diff
    (tr_diff,) = [row for row in lines if row.startswith("| TR − R |")]
    # exact Wilcoxon, 3 of 3 negative: 2 / 2**3 = 0.25; Holm over (0.5, 0.25, 0.75): 3 * 0.25 = 0.75
    assert "**-0.050 [-0.075, -0.025] 3/3, p 0.25 (0.75)**" in tr_diff
    report = json.loads((tmp_path / "rep/report.json").read_text())
    t = next(g for g in report["seeds"] if g["regime"] == "t")
    assert t["seeds"] == [0, 1, 2] and t["paired_vs_r"]["abs_rel"]["better_seeds"] == 2
    assert t["paired_vs_r"]["abs_rel"]["ci95"] == pytest.approx([-0.0926, 0.0592], abs=1e-4)
    assert t["mean"]["abs_rel"] == pytest.approx(0.7 / 3)
    assert sorted((r["regime"], r["seed"]) for r in report["rows"])[:2] == [("r", 0), ("r", 1)]
    assert "seed" in (tmp_path / "rep/report.csv").read_text().splitlines()[0]


@pytest.mark.slow
def test_report_refuses_repeated_seeds(tmp_path, data_dir):
    sweep = fake_runs(tmp_path, {"r": [0.3, 0.2]}, repeat=True)
    proc = run_cli(["report.py", f"runs={sweep}"], tmp_path, data_dir)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert (
        line.startswith("error: runs: regime r seed 0 appears twice") and "pass each seed's run once" in line
    )


def test_median_scaled_scores_get_their_own_table_and_rows_without_labels_stay(tmp_path, data_dir):
    sweep = tmp_path / "video_only"
    for n, (regime, labelled, rels) in enumerate(
        [
            ("r", 60, [0.30, 0.20, 0.25]),
            ("video", 0, [0.40, 0.35, 0.45]),
            ("video_given", 0, [0.28, 0.18, 0.2]),
        ]
    ):
        for seed, rel in enumerate(rels):
            job = sweep / f"{n}_{regime}_seed{seed}"
            job.mkdir(parents=True)
            test = {k: rel for k in METRIC_KEYS}
            scaled = {k: rel / 2 for k in METRIC_KEYS}  # median-scaled: every score halved
            result = {"regime": regime, "seed": seed, "test": test, "test_median_scaled": scaled}
            result |= {"global_step": 240, "duration_s": 24.0 * (2 if regime == "video" else 1)}
            result |= {
                "frames": {"labelled": labelled},
                "protocol": {"dataset": "synthetic", "split": "test"},
            }
            (job / "metrics.json").write_text(json.dumps(result))
    result = run_report(tmp_path, data_dir, "rep", f"runs={sweep}")
    table = result["table"]
    metric, scaled = table.split("Median-scaled per image")
    # the rows without a single label (experiment=video_only) stay beside R's, in both tables
    assert "| Video | 3 |" in metric and "| Video (given poses) | 3 |" in metric and "| R | 3 |" in metric
    assert "0.250 ± 0.050" in metric.split("| R | 3 |")[1].splitlines()[0]
    assert "0.125 ± 0.025" in scaled.split("| R | 3 |")[1].splitlines()[0]  # R's median-scaled row
    assert "| Video − R |" in scaled and "median scaling" in scaled.lower()
    assert "per optimiser step (median over seeds, start-up and scoring in): R 100 ms, Video 200 ms" in metric
    report = json.loads((tmp_path / "rep/report.json").read_text())
    video = next(g for g in report["median_scaled"]["seeds"] if g["regime"] == "video")
    assert video["mean"]["abs_rel"] == pytest.approx(0.2) and video["paired_vs_r"]["abs_rel"]["pairs"] == 3


def test_a_median_scaled_block_that_is_not_scores_is_one_line(tmp_path, data_dir):
    job = tmp_path / "bad"
    job.mkdir()
    test = {k: 0.2 for k in METRIC_KEYS}
    (job / "metrics.json").write_text(json.dumps({"regime": "r", "test": test, "test_median_scaled": [1]}))
    proc = run_cli(["report.py", f"runs={job}"], tmp_path, data_dir)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert "'test_median_scaled' is [1], expected an object of the 8 finite metrics" in line
