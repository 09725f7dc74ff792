"""Every command README.md and the docs/ pages show runs as written when pasted into a shell, and every link
of those pages leads to a file of the repository.

The pages are README.md (the front door), docs/*.md and CHANGELOG.md. Each `python <root script>.py ...` line
of their fenced code blocks and indented command lines (each command once) is split the way bash splits it
(quotes removed, `# comments` dropped) and handed to what the script does with its arguments before any work:
Hydra's argument parser, cream's pre-check (cream.cli.check_flags) and Hydra's composition of the script's
config, for a multirun every job the basic sweeper would launch, each composed config checked by
cream.settings.targets.check_config as cream.cli does.
Nothing is trained or evaluated: placeholders such as `<run>` or `ckpt=...` become a dummy path, since the
point is that the command line parses and composes, not that the files exist. One cheap command (report.py on
two fake metrics.json files) really runs, pasted through bash. A link (outside code) may not leave the
repository: no URL, no path above the checkout; a relative one names a file that exists, and its `#anchor` a
heading of that page.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from cream.__main__ import COMMANDS as CREAM_COMMANDS
from cream.cli import check_flags
from cream.hydra_private import args_parser
from cream.metrics import METRIC_KEYS
from cream.settings.targets import check_config
from helpers.config import ROOT, hydra_app

README = ROOT / "README.md"
DOCS = ROOT / "docs"
CHANGELOG = ROOT / "CHANGELOG.md"
PAGES = (README, *sorted(DOCS.glob("*.md")), CHANGELOG)  # the front door, the docs pages, the rename log
README_LINES = 300  # the front door's length (issue 25): the reference lives in docs/
SCRIPTS = tuple(CREAM_COMMANDS)  # train, eval, ...: the root scripts, `python -m cream <c>`, `cream-<c>`
COMMAND = re.compile(
    rf"(?:python (?:{'|'.join(SCRIPTS)})\.py|python -m cream (?:{'|'.join(SCRIPTS)})"
    rf"|cream-(?:{'|'.join(s.replace('_', '-') for s in SCRIPTS)}))(?=\s|$)"
)
INDENTED = re.compile(r"^ {4,}(\S.*)$")  # an indented command line outside a fence
DUMMY = "placeholder"  # stands in for `<run>`, `<time>`, `<teacher eval>`, `ckpt=...`
TITLE = "Table II, synthetic"

# README commands that do not compose because of a defect in cream (not in the README line): xfail(strict)
# keeps the suite green while recording the defect; the entry goes once the code is fixed.
KNOWN_DEFECTS: dict[str, str] = {}


def readme_commands(text: str) -> list[str]:
    """The `python <root script>.py ...` lines of the README's fenced code blocks (backslash continuations
    joined) and of its 4-space indented command lines; inline `code` spans and tables never count."""
    commands, fenced, pending = [], False, ""
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced, pending = not fenced, ""
            continue
        if fenced:
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1].strip() + " "
                continue
            command, pending = (pending + line.strip()).strip(), ""
        else:
            match = INDENTED.match(line)
            if match is None:
                continue
            command = match.group(1).strip()
        if COMMAND.match(command):
            commands.append(command)
    return commands


FENCE = re.compile(r"^ *```.*?^ *```[^\n]*$", re.M | re.S)
CODE_SPAN = re.compile(r"`[^`]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(([^()\s]*)\)|^ {0,3}\[[^\]]+\]:\s*(\S+)", re.M)  # inline, reference
URL = re.compile(r"\b[a-z][a-z0-9+.-]*://|\bmailto:|\bwww\.", re.I)  # GitHub links these even bare


def prose(text: str) -> str:
    """The page without its fenced blocks and code spans: where a link can be."""
    return CODE_SPAN.sub("", FENCE.sub("", text))


def links(text: str) -> list[str]:
    """The targets of the markdown links and images of a page, outside code."""
    return [inline or reference for inline, reference in LINK.findall(prose(text))]


def anchors(text: str) -> set[str]:
    """The `#anchor` of every heading of a page, as GitHub makes them: lower case, punctuation dropped,
    spaces to hyphens, a repeated one numbered."""
    seen: dict[str, int] = {}
    for heading in re.findall(r"^#{1,6} +(.+?) *#*$", FENCE.sub("", text), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        seen[slug] = seen.get(slug, -1) + 1
        if seen[slug]:
            seen[f"{slug}-{seen[slug]}"] = 0
    return set(seen)


def link_problem(page: Path, target: str, root: Path = ROOT) -> str | None:
    """Why a link of the page does not lead to a file of the repository at root (None: it does)."""
    if URL.match(target):
        return "points outside the repository"
    path, _, anchor = target.partition("#")
    file, root = (page.parent / path).resolve() if path else page.resolve(), root.resolve()
    if not file.is_relative_to(root):
        return "points above the repository"
    if not file.is_file():
        return f"no such file {file.relative_to(root)}"
    if anchor and file.suffix == ".md" and anchor not in anchors(file.read_text()):
        return f"no heading #{anchor} in {file.relative_to(root)}"
    return None


def substitute_placeholders(command: str) -> str:
    """`<anything>` and a `...` value become a dummy path; a bare `...` (more arguments) is dropped."""
    command = re.sub(r"<[^<>]*>", DUMMY, command)
    command = re.sub(r"(?<==)\.\.\.(?=\s|$)", DUMMY, command)
    return re.sub(r"(?:^|\s)\.\.\.(?=\s|$)", "", command)


def shell_words(command: str) -> list[str]:
    """The argv bash passes for the line: quotes removed, a trailing `# comment` dropped."""
    return shlex.split(substitute_placeholders(command), comments=True)


def config_name(script: str) -> str:
    """The config a root script composes: its command's entry in cream.__main__.COMMANDS."""
    source = (ROOT / script).read_text()
    names = re.findall(r"""^\s*launch\(["'](\w+)["']\)""", source, re.M)
    assert names == [Path(script).stem], f"{script}: expected launch('{Path(script).stem}'), found {names}"
    return CREAM_COMMANDS[names[0]][2]


def import_script_modules(script: str) -> None:
    """Import the task module of the script's command, as the script does (the resolvers its config uses,
    e.g. eval.py's `${cream_eval_label:...}`, are registered by hydra_app, as cream.cli.run does)."""
    importlib.import_module(CREAM_COMMANDS[Path(script).stem][0])


def as_root_script(words: list[str]) -> list[str]:
    """`python -m cream train ...` and `cream-train ...` are `python train.py ...`."""
    if words[:3] == ["python", "-m", "cream"]:
        return ["python", f"{words[3]}.py", *words[4:]]
    if words[0].startswith("cream-"):
        return ["python", f"{words[0].removeprefix('cream-').replace('-', '_')}.py", *words[1:]]
    return words


def page_name(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def page_commands(pages) -> dict[str, str]:
    """Each command of the pages once (lines that differ only in a comment are one) and its first page."""
    first: dict[tuple[str, ...], tuple[str, str]] = {}
    for page in pages:
        for command in readme_commands(page.read_text()):
            first.setdefault(tuple(shell_words(command)), (command, page_name(page)))
    return dict(first.values())


PAGE_OF = page_commands(PAGES)
COMMANDS = list(PAGE_OF)


def _param(command: str):
    reason = KNOWN_DEFECTS.get(command)
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(command, id=command, marks=marks)


def _output_dir(cfg: DictConfig, key: str) -> str:
    """Resolve the output folder Hydra makes first (as cream.cli.CheckWritable does before it exists)."""
    hydra_config = HydraConfig.instance()
    before = hydra_config.cfg
    try:
        hydra_config.set_config(cfg)
        return str(OmegaConf.select(cfg, key, throw_on_resolution_failure=True))
    finally:
        hydra_config.cfg = before


def sweep_jobs(master: DictConfig) -> list[list[str]]:
    """The overrides of every job Hydra's basic sweeper launches for this multirun config (its
    hydra.sweeper.params, then the command line's overrides, which replace a param of the same key)."""
    sweeper = OmegaConf.select(master, "hydra.sweeper._target_")
    assert sweeper == "hydra._internal.core_plugins.basic_sweeper.BasicSweeper", f"sweeper {sweeper}"
    params = [f"{k}={v}" for k, v in (master.hydra.sweeper.params or {}).items()]
    task = list(OmegaConf.to_container(master.hydra.overrides.task, resolve=False))
    parsed = OverridesParser.create().parse_overrides(params + task)
    return [job for batch in BasicSweeper.split_arguments(parsed, max_batch_size=None) for job in batch]


def compose_command(command: str) -> list[DictConfig]:
    """What the README line's script does with its arguments before any work; the composed config of the
    run, or of every job of a multirun. Raises where the script would stop."""
    words = as_root_script(shell_words(command))
    assert words[0] == "python" and words[1].endswith(".py"), words
    name, argv = config_name(words[1]), words[2:]
    import_script_modules(words[1])
    check_flags(argv)  # cream.cli.run's pre-check
    args = args_parser().parse_args(argv)  # hydra.main's own argument parser
    # Every override parses, and a multirun's sweeps expand to their values (a sweep in a single run is
    # refused by Hydra's composition below, with Hydra's message)
    for override in OverridesParser.create().parse_overrides(args.overrides):
        if args.multirun and override.is_sweep_override():
            assert list(override.sweep_string_iterator()), override.input_line
    hydra = hydra_app()
    if not args.multirun:
        cfg = compose(config_name=name, overrides=args.overrides, return_hydra_config=True)
        check_config(cfg)
        assert _output_dir(cfg, "hydra.run.dir")
        return [cfg]
    master = hydra.compose_config(name, args.overrides, run_mode=RunMode.MULTIRUN)
    check_config(master)
    assert _output_dir(master, "hydra.sweep.dir")
    jobs = []
    for job in sweep_jobs(master):
        cfg = hydra.config_loader.load_sweep_config(master_config=master, sweep_overrides=job)
        check_config(cfg)
        jobs.append(cfg)
    assert jobs, "the multirun has no job"
    return jobs


def test_the_readme_shows_commands_of_every_kind():
    """The extraction finds the pages' commands: fenced, continued over lines, indented, multirun."""
    scripts = {as_root_script(shell_words(c))[1] for c in COMMANDS}
    assert scripts == {f"{s}.py" for s in SCRIPTS}, scripts
    assert any(c.startswith("python -m cream ") for c in COMMANDS)
    assert any(c.startswith("cream-train ") for c in COMMANDS)
    assert any(c.startswith("python check_data.py") and "dataset.max_depth=10" in c for c in COMMANDS)
    assert any(c.startswith("python ate.py") for c in COMMANDS)  # an indented block
    assert any(" -m " in c for c in COMMANDS)
    assert not any(c.startswith("python benchmarks/") for c in COMMANDS)


def test_extraction_follows_markdown_and_the_shell():
    text = (
        "Inline `python train.py seed=1` and a table | `python eval.py ckpt=x` | do not count.\n\n"
        "```bash\npython train.py seed=0,1  # a comment\npython check_data.py dataset=folder \\\n"
        "    dataset.max_depth=10\n```\n\n    python ate.py est=a.txt ref=b.txt # SE(3)\n\n"
        "```\n$ python train.py regime=trr\nerror: unknown regime 'trr'\n```\n"
    )
    assert readme_commands(text) == [
        "python train.py seed=0,1  # a comment",
        "python check_data.py dataset=folder dataset.max_depth=10",
        "python ate.py est=a.txt ref=b.txt # SE(3)",
    ]
    assert shell_words("python train.py seed=0,1  # a comment") == ["python", "train.py", "seed=0,1"]
    words = shell_words("python eval.py ckpt=<T or TR student ckpt> x=logs/<run>/a.ckpt ... y=...")
    assert words == ["python", "eval.py", f"ckpt={DUMMY}", f"x=logs/{DUMMY}/a.ckpt", f"y={DUMMY}"]


def test_the_pages_are_the_readme_its_docs_and_the_changelog():
    """Every docs page is read for commands and links, and the front door links each of them."""
    assert README in PAGES and CHANGELOG in PAGES and len(PAGES) > 3
    assert set(PAGES[1:-1]) == set(DOCS.glob("*.md"))
    linked = {(README.parent / t.partition("#")[0]).resolve() for t in links(README.read_text())}
    unlinked = [page_name(p) for p in PAGES[1:] if p.resolve() not in linked]
    assert not unlinked, f"README.md does not link {unlinked}"


def test_the_readme_is_a_front_door():
    """At most README_LINES lines; its set-up is followed by the main job, `python train.py`."""
    text = README.read_text()
    assert len(text.splitlines()) <= README_LINES, len(text.splitlines())
    after_set_up = text.split("\n## Set up\n", 1)[1].split("\n## ", 1)[1]
    assert shell_words(readme_commands(after_set_up)[0]) == ["python", "train.py"]


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_every_link_leads_to_a_file_of_the_repository(page):
    text = page.read_text()
    problems = [f"{t}: {why}" for t in links(text) if (why := link_problem(page, t))]
    assert not problems, f"{page_name(page)}: " + "; ".join(problems)
    bare = URL.findall(prose(text))
    assert not bare, f"{page_name(page)}: a URL outside code {bare}"


def test_links_follow_markdown_and_github_anchors(tmp_path):
    page = tmp_path / "docs" / "a.md"
    page.parent.mkdir()
    page.write_text("# A page\n\n## Compare runs: `report.py` (Tables II / III)\n\n## Notes\n\n## Notes\n")
    (tmp_path / "b.md").write_text("# B\n")
    text = (
        "[a](a.md#notes-1) and ![img](x.png), `[not](a link)`, `[code](span.md)`\n"
        "```\n[inside](fence.md)\n```\n[web](https://example.org)\n[ref]: ../b.md\n"
    )
    assert links(text) == ["a.md#notes-1", "x.png", "https://example.org", "../b.md"]
    assert anchors(page.read_text()) == {"a-page", "compare-runs-reportpy-tables-ii--iii", "notes", "notes-1"}
    for fine in ("#compare-runs-reportpy-tables-ii--iii", "a.md#notes-1", "../b.md", "../b.md#b"):
        assert link_problem(page, fine, tmp_path) is None, fine
    assert link_problem(page, "a.md#nowhere", tmp_path) == "no heading #nowhere in docs/a.md"
    assert link_problem(page, "x.png", tmp_path) == "no such file docs/x.png"
    assert link_problem(page, "https://example.org", tmp_path) == "points outside the repository"
    assert link_problem(page, "../../b.md", tmp_path) == "points above the repository"
    assert URL.findall(prose("`pip install x --index-url https://x.org/whl`")) == []
    assert URL.findall(prose("see https://x.org or www.x.org")) == ["https://", "www."]


@pytest.mark.slow  # an exhaustive sweep (about 25 s): the full suite runs it
@pytest.mark.parametrize("command", [_param(c) for c in COMMANDS])
def test_readme_command_composes(command):
    try:
        configs = compose_command(command)
    except BaseException as err:  # noqa: B036  (argparse exits; a Hydra or cream error names the problem)
        page = PAGE_OF[command]
        pytest.fail(f"{page} command does not run as written:\n  {command}\n{type(err).__name__}: {err}")
    assert configs


def _report_line() -> str:
    lines = [c for c in COMMANDS if c.startswith("python report.py") and "title=" in c]
    assert len(lines) == 1, lines
    return lines[0]


def test_the_report_title_with_a_comma_reaches_hydra_whole():
    """`title="Table II, synthetic"` unquoted by bash is `title=Table II, synthetic`, which Hydra reads as a
    sweep; the page's line keeps the double quotes for Hydra."""
    (cfg,) = compose_command(_report_line())
    assert cfg.title == TITLE


@pytest.mark.slow
def test_the_report_command_runs_pasted_into_bash(tmp_path):
    """The pages' report line, pasted into bash, on a multirun folder of two fake train.py results."""
    sweep = tmp_path / "logs" / "train" / "multiruns" / "2026-01-01_00-00-00"
    protocol = {"dataset": "synthetic", "split": "test", "min_depth": 0.001, "max_depth": 10.0}
    for job, regime in (("0_teacher_seed0", "teacher"), ("1_r_seed0", "r")):
        metrics = {k: 0.5 if k.startswith("delta") else 0.25 for k in METRIC_KEYS}
        result = {"regime": regime, "seed": 0, "experiment": "x", "test": metrics, "protocol": protocol}
        (sweep / job).mkdir(parents=True)
        (sweep / job / "metrics.json").write_text(json.dumps(result))
    line = _report_line()
    assert line.startswith("python report.py ") and "<time>" in line
    pasted = line.replace("<time>", sweep.name).removeprefix("python report.py ")
    python = f"{shlex.quote(sys.executable)} {shlex.quote(str(ROOT / 'report.py'))}"
    env = {**os.environ, "CREAM_ROOT": str(tmp_path), "WANDB_SILENT": "true"}
    proc = subprocess.run(
        ["bash", "-c", f"{python} {pasted} wandb.enabled=false"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (report_md,) = (tmp_path / "logs" / "report" / "runs").glob("*/report.md")
    assert report_md.read_text().startswith(f"# {TITLE}\n")
    assert Path(report_md).parent.joinpath("report.csv").is_file()
