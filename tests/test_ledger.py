"""The ledger of measurements (cream.reporting.ledger): the generated blocks of README.md and docs/*.md are
what the result files under docs/results/ make, every measured figure outside them is stated by a result
file, and no page quotes an issue number. The rule for "measured figure" is docs/testing.md's."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from cream.reporting import ledger
from helpers.config import ROOT

PAGES = ledger.pages(ROOT)
STANDARD = {
    "__future__",
    "argparse",
    "collections",
    "datetime",
    "json",
    "pathlib",
    "re",
    "shlex",
    "statistics",
    "sys",
}
STANDARD |= {"typing"}


def test_every_result_file_reads_and_carries_its_run():
    entries = ledger.load(ROOT)
    assert len(entries) >= 30
    for e in entries:
        assert e["machine"]["cpu"] and e["machine"]["isa"], e["file"]
        assert e["command"] and e["source"], e["file"]
        assert e["file"].startswith(e["date"] if e["date"] != "not recorded" else "undated"), e["file"]


def test_generated_blocks_are_what_the_ledger_makes():
    assert ledger.stale(ROOT) == []
    assert sum(len(ledger.BLOCK.findall(p.read_text())) for p in PAGES) >= 20


def test_check_fails_on_a_stale_block(tmp_path):
    (tmp_path / "docs" / "results").mkdir(parents=True)
    for p in (ROOT / "docs" / "results").glob("*.json"):
        (tmp_path / "docs" / "results" / p.name).write_text(p.read_text())
    readme = (ROOT / "README.md").read_text()
    (tmp_path / "README.md").write_text(readme)
    assert ledger.main(["--root", str(tmp_path), "--check"]) == 0
    (tmp_path / "README.md").write_text(readme.replace("median 32.4 fps", "median 33.0 fps", 1))
    assert ledger.stale(tmp_path) == ["README.md: block readme-tour"]
    assert ledger.main(["--root", str(tmp_path), "--check"]) == 1
    assert ledger.main(["--root", str(tmp_path)]) == 0  # rewrites it
    assert (tmp_path / "README.md").read_text() == readme


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_measured_figure_is_in_a_result_file(page):
    known = ledger.known_figures(ROOT)
    missing = ledger.unledgered(page.read_text(), known)
    assert not missing, f"{page.name}: figures no result file under docs/results/ states: {missing}"


@pytest.mark.parametrize("page", [*PAGES, ROOT / "CHANGELOG.md"], ids=lambda p: str(p.relative_to(ROOT)))
def test_no_page_quotes_an_issue_number(page):
    assert ledger.issue_numbers(page.read_text()) == []


def test_the_readme_quotes_the_latest_int8_run_with_its_machine_and_date():
    text = (ROOT / "README.md").read_text()
    latest = ledger.latest(ledger.load(ROOT), "table5-epyc-avx2")
    assert latest["date"] == "2026-12-21"
    assert "median 32.4 fps at 320x240" in text and "(2026-12-21 22:03-22:22;" in text
    for stale_figure in ("29.9-35.2 fps (median 32.4)", "medians 32.0", "2.5-4x", "| 30.8 |", "4.64", "2.75"):
        assert stale_figure not in text


def test_measured_figure_rule():
    figures = ledger.figures_in(
        "32.4 fps at 320x240, 2 min 16 s, 0.90 GB, 4.79x and 2.5-4x, a 1x1 conv, 13.1 images/s, "
        "abs_rel 0.285, delta1 -0.03, `runs=30 s`, 8.4 ms, 87.9 min, ATE 0.018"
    )
    assert figures == [
        ("32.4", "fps"),
        ("2", "min"),
        ("16", "s"),
        ("0.90", "GB"),
        ("13.1", "images/s"),
        ("8.4", "ms"),
        ("87.9", "min"),
        ("4.79", "x"),
        ("2.5", "x"),
        ("4", "x"),
        ("0.285", "abs_rel"),
        ("0.03", "delta1"),
        ("0.018", "ate"),
    ]
    assert ledger.figures_in("320x240 and 640x480, a 3x3 kernel, 64 x H x W") == []


def test_a_figure_outside_the_ledger_is_named():
    known = {("32.4", "fps")}
    text = "median 32.4 fps\n<!-- ledger:x -->\n99.9 fps\n<!-- /ledger -->\nand 31.0 fps\n"
    assert ledger.unledgered(text, known) == [(4, "31.0", "fps")]


def test_issue_numbers_are_found_and_anchors_are_not():
    assert ledger.issue_numbers("after issue 28 and Issue-14, see #12") == ["issue 28", "Issue-14", "#12"]
    assert ledger.issue_numbers("[x](a.md#few-labels) `python x.py #1` colour #fff") == []


def test_add_trims_paths_and_names_the_run(tmp_path):
    result = {
        "machine": {"cpu": "Test CPU", "isa": ["avx2"]},
        "student": f"r ({tmp_path}/logs/train/runs/a/best.ckpt)",
        "rows": [{"backend": "torch_fp32", "fps": {"mean": 9.5}, "onnx": "/tmp/elsewhere/net.onnx"}],
    }
    src = tmp_path / "bench.json"
    src.write_text(json.dumps(result))
    code = ledger.main(
        [
            "--root",
            str(tmp_path),
            "add",
            str(src),
            "--measurement",
            "table5-test",
            "--command",
            "python bench.py",
        ]
    )
    assert code == 0
    (path,) = (tmp_path / "docs" / "results").glob("*_table5-test.json")
    entry = ledger.read(path)
    assert entry["student"] == "r (logs/train/runs/a/best.ckpt)"
    assert entry["rows"][0]["onnx"] == "<outside>/elsewhere/net.onnx"
    assert entry["command"] == "python bench.py" and entry["source"] == "measured"
    assert ledger.latest(ledger.load(tmp_path), "table5-test")["file"] == path.stem


def test_a_bad_result_file_is_one_line(tmp_path, capsys):
    folder = tmp_path / "docs" / "results"
    folder.mkdir(parents=True)
    (folder / "x.json").write_text(json.dumps({"measurement": "m", "date": "2026-12-22"}))
    assert ledger.main(["--root", str(tmp_path), "--check"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "missing machine, command, source" in err and "\n" not in err
    (folder / "x.json").write_text(
        json.dumps({"measurement": "m", "date": "2026-12-22", "machine": {"cpu": "c", "isa": []},
                    "command": "c", "source": "measured", "note": "/home/me/run/bench.json"})
    )  # fmt: skip
    with pytest.raises(ledger.LedgerError, match="absolute path"):
        ledger.load(tmp_path)


@pytest.mark.slow
def test_the_module_runs_as_documented():
    out = subprocess.run(
        [sys.executable, "-m", "cream.reporting.ledger", "--check"], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_the_ledger_imports_only_the_standard_library_and_the_registry_type():
    for name in ("ledger.py", "ledger_blocks.py", "ledger_files.py"):
        source = (ROOT / "src" / "cream" / "reporting" / name).read_text()
        imports = [ln for ln in source.splitlines() if ln.startswith(("import ", "from "))]
        assert all(ln.split()[1].split(".")[0] in STANDARD | {"cream"} for ln in imports), imports
        assert all(
            ln.split()[1] in {"cream.reporting", "cream.reporting.ledger_files", "cream.registry"}
            for ln in imports
            if "cream" in ln
        )


def test_results_folder_holds_only_json(tmp_path):
    assert {p.suffix for p in (ROOT / "docs" / "results").iterdir()} == {".json"}
    assert Path(ledger.RESULTS) == Path("docs/results")


def _benchmark(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_benchmark_writes_straight_into_the_ledger(tmp_path, monkeypatch):
    sweep = tmp_path / "sweep"
    for i, regime in enumerate(("r", "t")):
        (sweep / f"{i}_{regime}").mkdir(parents=True)
        metrics = {"regime": regime, "seed": 0, "duration_s": 60.0, "cpu_s": 100.0, "epochs": 3}
        (sweep / f"{i}_{regime}" / "metrics.json").write_text(json.dumps(metrics))
    monkeypatch.setattr(ledger, "checkout", lambda: tmp_path)
    machine = {"cpu": "Test CPU", "isa": ["avx2"], "cores": 2}
    monkeypatch.setattr("cream.device.describe", lambda: machine)
    script = ROOT / "benchmarks" / "ablation_times.py"
    monkeypatch.setattr(sys, "argv", [str(script), str(sweep), "--ledger", "ablation-times-test"])
    _benchmark("ablation_times").main()
    (path,) = (tmp_path / "docs" / "results").glob("*_ablation-times-test.json")
    entry = ledger.read(path)
    assert entry["total_wall_min"] == 2.0 and entry["machine"] == machine and entry["source"] == "measured"
    assert entry[
        "command"
    ] == f"python benchmarks/ablation_times.py {sweep} --ledger ablation-times-test".replace(
        str(tmp_path) + "/", ""
    )
    assert str(tmp_path) not in path.read_text()


@pytest.mark.parametrize("path", sorted((ROOT / "benchmarks").glob("*.py")), ids=lambda p: p.name)
def test_every_benchmark_that_writes_json_takes_ledger(path):
    source = path.read_text()
    if '"--out"' in source:
        assert "add_ledger_flag(" in source and "to_ledger(" in source, path.name


def test_add_names_this_machine_where_the_result_has_none(tmp_path, monkeypatch):
    machine = {"cpu": "This CPU", "isa": ["avx2", "fma"], "cores": 2}
    monkeypatch.setattr("cream.device.describe", lambda: machine)
    src = tmp_path / "report.json"
    src.write_text(json.dumps({"rows": [{"regime": "r", "abs_rel": 0.3}]}))
    argv = [
        "--root",
        str(tmp_path),
        "add",
        str(src),
        "--measurement",
        "report-test",
        "--command",
        "python report.py",
    ]
    assert ledger.main([*argv, "--date", "2026-12-30"]) == 0
    entry = ledger.read(tmp_path / "docs" / "results" / "2026-12-30_report-test.json")
    assert entry["machine"] == machine and entry["date"] == "2026-12-30"
    assert ledger.main([*argv, "--date", "2026-12-30"]) == 0  # a second run the same day: its own file
    assert (tmp_path / "docs" / "results" / "2026-12-30_report-test_2.json").is_file()


def test_a_reports_tables_go_into_a_result_file_as_t1_t2():
    from cream.reporting.ledger import markdown_tables

    page = (
        "# x\n\n| Method | Rel |\n|---|---|\n| R | 0.3 \\| 1 |\n| T | 0.2 |\n\ntext\n\n| a |\n|---|\n| 4 |\n"
    )
    assert markdown_tables(page) == {
        "t1": {"columns": ["Method", "Rel"], "rows": [["R", "0.3 \\| 1"], ["T", "0.2"]]},
        "t2": {"columns": ["a"], "rows": [["4"]]},
    }
