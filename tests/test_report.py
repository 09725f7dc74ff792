"""`python report.py`: the Table II comparison of a teacher and its students, from run folders."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import cv2
import pytest
from omegaconf import open_dict

from conftest import compose_cfg, run_cli
from cream.errors import CreamError
from cream.metrics import METRIC_KEYS
from cream.tasks.report import report
from test_eval import runs  # noqa: F401  (the session's two tiny trained runs)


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


def test_report_on_two_runs_has_the_teacher_as_baseline_row(runs, data_dir):  # noqa: F811
    result = run_report(runs["root"], data_dir, "rep", f"runs=[{runs['r']},{runs['teacher']}]", "title=Tiny")
    out = runs["root"] / "rep"
    lines = (out / "report.md").read_text().splitlines()
    assert lines[0] == "# Tiny"
    rows = [line for line in lines if line.startswith("| ")]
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


def test_mixed_protocols_are_refused_or_printed_per_row(runs, data_dir):  # noqa: F811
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


def test_report_command_reads_a_multirun_folder_and_logs_to_wandb_offline(runs, data_dir, tmp_path):  # noqa: F811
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
