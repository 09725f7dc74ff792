"""Hardening III (issue 37), report.py and W&B: crafted result files are one line naming the file, one seed
has no spread, text from files cannot inject rows or markup, a figure that cannot be written loses nothing
else, and W&B online without a key or without a server neither traces back nor hangs."""

from __future__ import annotations

import json
import os
import re
import socket
from pathlib import Path

import numpy as np
import pytest
from omegaconf import open_dict

from cream.errors import CreamError, exit_on_error
from cream.metrics import METRIC_KEYS
from cream.reporting.curve import Point, curve_table
from cream.reporting.rows import md_text, read_result
from cream.reporting.wandb_online import check_online
from cream.tasks.report import report
from helpers.cli import run_cli
from helpers.config import compose_cfg


def metrics(rel: float) -> dict[str, float]:
    return {k: rel for k in METRIC_KEYS} | {f"delta{i}": 1 - rel * i / 4 for i in (1, 2, 3)}


def result(regime: str = "r", seed: int | None = 0, rel: float = 0.3, **extra) -> dict:
    proto = {"dataset": "synthetic", "split": "test", "min_depth": 0.001, "max_depth": 10.0}
    return {"regime": regime, "seed": seed, "test": metrics(rel), "protocol": proto, **extra}


def job(sweep: Path, name: str, content: dict | list | str | bytes) -> Path:
    """A job folder with `content` as its metrics.json (a dict or list as JSON, text or bytes as they are)."""
    folder = sweep / name
    folder.mkdir(parents=True, exist_ok=True)
    if isinstance(content, dict | list):
        content = json.dumps(content)
    (folder / "metrics.json").write_bytes(content.encode() if isinstance(content, str) else content)
    return folder


def run_report(tmp_path: Path, data_dir: Path, runs: str, *overrides: str) -> dict:
    cfg = compose_cfg([f"runs={runs}", "wandb.enabled=false", *overrides], tmp_path, data_dir, name="report")
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "rep")
    return report(cfg)


def refused(tmp_path, data_dir, capsys, runs: str, *overrides: str) -> str:
    """report.py as its script runs it: one line on stderr, exit 2, nothing written."""
    with pytest.raises(SystemExit) as exit_:
        exit_on_error(run_report)(tmp_path, data_dir, runs, *overrides)
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert not (tmp_path / "rep/report.md").exists()
    return lines[0]


# ----- crafted metrics.json: one line naming the file, exit 2 ---------------------------------------------
GOOD = json.dumps(result())
CRAFTED = {
    "nan": (GOOD.replace('"abs_rel": 0.3', '"abs_rel": NaN'), r"holds NaN, which JSON has not"),
    "infinity": (GOOD.replace('"rmse": 0.3', '"rmse": -Infinity'), r"holds -Infinity"),
    "1e309": (
        GOOD.replace('"abs_rel": 0.3', '"abs_rel": 1e309'),
        r"'test\.abs_rel' is inf, expected a finite",
    ),
    "test_list": (json.dumps(result() | {"test": [0.3]}), r"'test' is \[0\.3\], expected an object of test"),
    "top_array": (json.dumps([result()]), r"holds an array at its top level, expected a JSON object"),
    "top_null": ("null", r"holds null at its top level"),
    "teacher_string": (json.dumps(result(teacher="t.pt")), r"'teacher' is 't\.pt', expected an object"),
    "deep": ("[" * 100_000 + "]" * 100_000, r"is nested more than 32 levels deep"),
    "deep_protocol": (  # parses, but would recurse past Python's limit when report.json is written
        json.dumps(result() | {"protocol": {"x": json.loads("[" * 900 + "]" * 900)}}),
        r"is nested more than 32 levels deep",
    ),
    "not_utf8": (b'{"regime": "r\xff\xfe"}', r"is not UTF-8 text \(byte 13\)"),
    "regime": (
        json.dumps(result("| Evil | 0.001 |")),
        r"'regime' is '\| Evil \| 0\.001 \|', not one of cream's",
    ),
    "no_regime": (json.dumps({k: v for k, v in result().items() if k != "regime"}), r"'regime' is None"),
    "seed_string": (json.dumps(result(seed="0")), r"'seed' is '0', expected a finite number"),
    "crop_string": (
        json.dumps(result() | {"protocol": {"crop": "abc"}}),
        r"'protocol\.crop' is 'abc', expected four finite numbers",
    ),
    "frames_labelled": (json.dumps(result(frames={"labelled": [1]})), r"'frames\.labelled' is \[1\]"),
    "truncated": (GOOD[:-5], r"is not valid JSON \(line 1\)"),
}


@pytest.mark.parametrize("case", sorted(CRAFTED))
def test_a_crafted_result_file_is_one_line_naming_it(case, tmp_path, data_dir, capsys):
    text, message = CRAFTED[case]
    sweep = tmp_path / "sweep"
    job(sweep, "0_teacher", result("teacher", rel=0.1))
    bad = job(sweep, "1_r", text)
    line = refused(tmp_path, data_dir, capsys, str(sweep))
    assert str(bad / "metrics.json") in line and re.search(message, line), line
    assert "leave its folder out of runs" in line


def test_the_reader_refuses_what_is_no_regular_file(tmp_path):
    (tmp_path / "metrics.json").mkdir()
    with pytest.raises(CreamError, match="is not a regular file"):
        read_result(tmp_path / "metrics.json")


# ----- text from a file: no rows, cells, tags or links of its own ------------------------------------------
def test_markdown_text_cannot_end_a_cell_start_a_row_or_a_tag():
    text = md_text("a|b\n| Evil | row |\r<script>x</script> [l](http://x) `c` \x1b[31m\\")
    assert "\n" not in text and "\r" not in text and "\x1b" not in text
    assert re.search(r"(?<!\\)[|<>\[\]`]", text) is None  # every one escaped
    assert md_text("0_r_seed1") == "0_r_seed1"  # ordinary folder names are left as they are


def test_names_and_protocol_text_from_files_stay_inside_their_cells(tmp_path, data_dir):
    sweep = tmp_path / "sweep"
    evil = {"dataset": "syn | x |\n| Injected | 0 |", "split": "test<img src=x>"}
    job(sweep, "0_teacher", result("teacher", None, 0.1, protocol=evil))
    job(sweep, "1_r | 9.999 | evil", result("r", None, 0.3, protocol=evil))  # unseeded: one row each
    job(sweep, "2_r", result("r", None, 0.2, protocol=evil))
    table = run_report(tmp_path, data_dir, str(sweep))["table"]
    rows = [line for line in table.splitlines() if line.startswith("|")]
    cells = {len(re.findall(r"(?<!\\)\|", line)) for line in rows}
    assert cells == {8}, rows  # Method + 6 metrics: 8 unescaped pipes on every line, no injected column
    assert not any("Injected" in line and line.startswith("| Injected") for line in table.splitlines())
    assert re.search(r"(?<!\\)<img", table) is None and r"\<img" in table  # no tag of the file's own
    assert r"| R [1_r \| 9.999 \| evil] |" in table


def test_a_csv_cell_never_starts_a_spreadsheet_formula(tmp_path, data_dir):
    import csv

    sweep = tmp_path / "sweep"
    job(sweep, "0_teacher", result("teacher", None, 0.1, protocol={"dataset": "=HYPERLINK(1)"}))
    job(sweep, "1_r", result("r", None, 0.3, protocol={"dataset": "=HYPERLINK(1)"}))
    run_report(tmp_path, data_dir, str(sweep))
    rows = list(csv.DictReader((tmp_path / "rep" / "report.csv").read_text().splitlines()))
    assert [r["dataset"] for r in rows] == ["'=HYPERLINK(1)"] * 2
    assert all(not v.startswith(("=", "+", "@")) for r in rows for v in r.values() if v)
    assert float(rows[0]["abs_rel"]) == pytest.approx(0.1)  # metrics stay numbers


# ----- one seed: its value alone, no spread ----------------------------------------------------------------
def test_one_seed_shows_its_value_alone_and_records_no_std(tmp_path, data_dir):
    sweep = tmp_path / "sweep"
    for seed, rel in enumerate((0.3, 0.2, 0.25)):
        job(sweep, f"{seed}_r_seed{seed}", result("r", seed, rel))
    job(sweep, "3_t_seed0", result("t", 0, 0.22))
    table = run_report(tmp_path, data_dir, str(sweep))["table"]
    (t_row,) = [line for line in table.splitlines() if line.startswith("| T | 1 |")]
    assert "±" not in t_row and "| 0.220 |" in t_row
    summary = json.loads((tmp_path / "rep/report.json").read_text())
    t = next(g for g in summary["seeds"] if g["regime"] == "t")
    assert set(t["std"].values()) == {None}  # one value has no spread: null, not 0
    assert t["paired_vs_r"]["abs_rel"]["std"] is None and t["paired_vs_r"]["abs_rel"]["ci95"] == [None, None]
    r = next(g for g in summary["seeds"] if g["regime"] == "r")
    assert r["std"]["abs_rel"] == pytest.approx(0.05)


def test_a_curve_point_of_one_seed_has_no_plus_minus():
    table = curve_table({"r": [Point("r", 10, np.array([0.3])), Point("r", 40, np.array([0.2, 0.3]))]})
    assert "0.300 (1 seed)" in table and "± 0.000" not in table and "0.250 ± 0.071 (2)" in table


# ----- a figure that cannot be written: one warning, the tables are written --------------------------------
def test_an_unwritable_figure_is_one_warning_and_the_tables_are_written(tmp_path, data_dir, caplog):
    sweep = tmp_path / "sweep"
    for n, (labelled, rel) in enumerate(((10, 0.4), (40, 0.3))):
        job(sweep, f"{n}_r", result("r", 0, rel, frames={"labelled": labelled}))
    out = tmp_path / "rep"
    for name in ("curve.png", "report.png"):  # a folder where the figure goes: its rename fails
        (out / name).mkdir(parents=True)
        (out / name / "keep").write_text("x")
    done = run_report(tmp_path, data_dir, str(sweep))
    assert (out / "report.md").read_text().startswith("| Method |") and (out / "report.csv").is_file()
    assert json.loads((out / "report.json").read_text())["curve"]["r"][0]["std"] is None
    warned = [r.getMessage() for r in caplog.records if "not written" in r.getMessage()]
    assert len(warned) == 2 and all("the tables are written without it" in w for w in warned), warned
    assert "curve.png" not in done["table"]  # the text does not point at a figure that is not there
    assert (out / "curve.png" / "keep").read_text() == "x"


# ----- W&B --------------------------------------------------------------------------------------------------
@pytest.fixture
def no_wandb_key(tmp_path, monkeypatch):
    """No key anywhere: HOME without a .netrc, no WANDB_API_KEY, nothing pointing elsewhere."""
    home = tmp_path / "home"
    home.mkdir()
    mpl = os.environ.get("MPLCONFIGDIR") or str(Path.home() / ".config/matplotlib")
    monkeypatch.setenv("MPLCONFIGDIR", mpl)  # the real font cache: none is rebuilt in the empty HOME
    monkeypatch.setenv("HOME", str(home))
    for var in ("WANDB_API_KEY", "WANDB_IDENTITY_TOKEN_FILE", "NETRC", "WANDB_MODE", "WANDB_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("WANDB_DIR", str(tmp_path / "wandb_dir"))
    monkeypatch.setenv("WANDB_CONFIG_DIR", str(tmp_path / "wandb_config"))
    return home


@pytest.fixture
def dead_server(no_wandb_key, monkeypatch) -> str:
    """A well-formed (fake) key and a W&B host on a local port nothing listens on: never a real host."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"http://127.0.0.1:{port}"
    monkeypatch.setenv("WANDB_BASE_URL", url)
    monkeypatch.setenv("WANDB_API_KEY", "0123456789abcdef" * 2 + "01234567")  # 40 characters
    return url


NO_KEY = "error: W&B online needs a key: run `wandb login`, set WANDB_API_KEY, or use {}.offline=true"


def test_online_without_a_key_is_one_line(no_wandb_key):
    with pytest.raises(CreamError, match=r"W&B online needs a key: .* or use logger\.wandb\.offline=true"):
        check_online(False, 30, "logger.wandb")
    assert check_online(True, 30, "logger.wandb") == 30.0  # offline needs nothing
    netrc = no_wandb_key / ".netrc"
    netrc.write_text("machine api.wandb.ai login user password " + "a" * 40 + "\n")
    netrc.chmod(0o600)
    assert check_online(False, 5, "logger.wandb") == 5.0  # `wandb login` wrote this entry


@pytest.mark.parametrize("value", ["abc", 0, -3, float("nan"), float("inf"), True])
def test_init_timeout_must_be_seconds(value):
    with pytest.raises(CreamError, match=r"logger\.wandb\.init_timeout must be a number of seconds > 0"):
        check_online(True, value, "logger.wandb")


def test_report_online_without_a_key_stops_before_reading(tmp_path, data_dir, capsys, no_wandb_key):
    sweep = tmp_path / "sweep"
    job(sweep, "0_r", result())
    line = refused(tmp_path, data_dir, capsys, str(sweep), "wandb.enabled=true", "wandb.offline=false")
    assert line == NO_KEY.format("wandb")


def one_line_error(proc) -> str:
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-3000:]
    return lines[0]


TRAIN = ["train.py", "debug=fast", "logger=wandb", "logger.wandb.offline=false"]


@pytest.mark.slow
def test_train_online_without_a_key_is_one_line_before_training(tmp_path, data_dir, no_wandb_key):
    proc = run_cli(TRAIN, tmp_path, data_dir, timeout=120)
    assert one_line_error(proc) == NO_KEY.format("logger.wandb")
    assert not list(tmp_path.glob("logs/train/runs/*/metrics.json"))
    assert not list(tmp_path.glob("logs/train/runs/*/checkpoints/*"))


@pytest.mark.slow
def test_train_online_with_a_dead_server_logs_offline_after_a_bounded_wait(tmp_path, data_dir, dead_server):
    proc = run_cli([*TRAIN, "logger.wandb.init_timeout=3"], tmp_path, data_dir, timeout=150)
    assert proc.returncode == 0, proc.stderr[-3000:]
    said = proc.stdout + proc.stderr
    assert said.count("W&B server not reached within 3 s") == 1, said[-3000:]
    assert "Traceback" not in said
    (run,) = (tmp_path / "logs/train/runs").iterdir()
    assert (run / "metrics.json").is_file()
    assert list((run / "wandb").glob("offline-run-*")), "no offline W&B run to sync"


@pytest.mark.slow
def test_report_online_with_a_dead_server_logs_offline(tmp_path, data_dir, dead_server):
    sweep = tmp_path / "sweep"
    job(sweep, "0_teacher", result("teacher", rel=0.1))
    job(sweep, "1_r", result())
    args = ["report.py", f"runs={sweep}", "wandb.enabled=true", "wandb.offline=false", "wandb.init_timeout=3"]
    proc = run_cli(args, tmp_path, data_dir, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    said = proc.stdout + proc.stderr
    assert said.count("W&B server not reached within 3 s") == 1 and "Traceback" not in said, said[-3000:]
    (out,) = (tmp_path / "logs/report/runs").iterdir()
    assert (out / "report.md").is_file() and list((out / "wandb").glob("offline-run-*"))


# ----- python -m cream.lineage: online by nature ------------------------------------------------------------
def _student_run(folder: Path) -> Path:
    folder.mkdir(parents=True)
    result = {"regime": "t", "dataset": "synthetic", "seed": 0, "test": {"abs_rel": 0.2}}
    (folder / "metrics.json").write_text(json.dumps({**result, "teacher": {"path": str(folder / "t.pt")}}))
    (folder / "run.json").write_text(json.dumps({"wandb_id": "abc123", "status": "finished"}))
    return folder


def test_lineage_without_a_key_is_one_line(no_wandb_key, tmp_path, capsys):
    from cream.lineage import link

    run = _student_run(tmp_path / "runs" / "0")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(link)([str(run.parent)])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "error: python -m cream.lineage declares artifacts on the W&B server and needs a key: run "
        "`wandb login` or set WANDB_API_KEY"
    )


@pytest.mark.slow
def test_lineage_with_an_unreachable_server_is_one_line(dead_server, tmp_path):
    """In a child process: W&B reads WANDB_BASE_URL once per process, so only a fresh one is sure to aim at
    the dead local port and never at a real host."""
    import subprocess
    import sys

    run = _student_run(tmp_path / "runs" / "0")
    code = (
        "import sys; from cream.errors import exit_on_error; from cream.lineage import link; "
        "exit_on_error(link)(sys.argv[1:], init_timeout=3)"
    )
    env = {**os.environ, "WANDB_SILENT": "true"}
    proc = subprocess.run([sys.executable, "-c", code, str(run.parent)], capture_output=True, text=True,
                          env=env, timeout=120)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in line, line
    assert line.startswith("error: W&B server not reached within 3 s") and "(0 runs linked)" in line
