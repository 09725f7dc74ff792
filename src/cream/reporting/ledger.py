"""The ledger of measurements: result files under docs/results/ and the doc blocks generated from them.

    python -m cream.reporting.ledger            # rewrite every generated block of README.md and docs/*.md
    python -m cream.reporting.ledger --check    # exit 1, naming each stale block, if one differs
    python -m cream.reporting.ledger add logs/bench/runs/<time>_x86_cpu/bench.json --measurement NAME \
        --command "python bench.py ..."          # a result file into the ledger, trimmed of paths

A result file is one measurement run: the JSON a command or a benchmark wrote (bench.json, report.json, a
benchmarks/*.py --out file) with, at its top, `measurement` (what was measured: the name the docs quote it
by), `date` (YYYY-MM-DD, and `time` HH:MM where known), `machine` (`cpu` and `isa` at least), `command`
and `source` ("measured" for a file a run wrote, or where in the docs a figure was transcribed from). Its
figures live in `figures` (named values a block quotes), `tables` (columns and rows a block renders), the
run's own keys (bench.json's `rows`, ...), and `quoted` (the sentences of the docs that state a figure, as
transcribed). The latest file of a measurement is the one its date and time put last.

A generated block is `<!-- ledger:NAME -->` ... `<!-- /ledger -->` in a page; NAME is a renderer of
BLOCKS or `table:FILE:KEY` (the table KEY of the result file FILE, without .json). Imports the standard
library only (cream.io, which loads torch, only to write a result file; cream.device only to name a machine).
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import sys
from pathlib import Path
from typing import Any

from cream.reporting import ledger_blocks
from cream.reporting.ledger_files import (
    BLOCK,
    NOT_MEASURED,
    PAGES,
    RESULTS,
    LedgerError,
    _when,
    by_file,
    figure,
    figures_in,
    issue_numbers,
    known_figures,
    latest,
    load,
    machine_line,
    markdown_table,
    outside_blocks,
    read,
    record,
    trim,
    unledgered,
    when_line,
)

__all__ = [
    "BLOCK",
    "NOT_MEASURED",
    "PAGES",
    "RESULTS",
    "LedgerError",
    "by_file",
    "figure",
    "figures_in",
    "issue_numbers",
    "known_figures",
    "latest",
    "load",
    "machine_line",
    "markdown_table",
    "outside_blocks",
    "read",
    "record",
    "trim",
    "unledgered",
    "when_line",
    "main",
    "pages",
    "render",
    "stale",
    "write",
    "add_ledger_flag",
    "to_ledger",
    "checkout",
    "machine_of",
]


# -- blocks --------------------------------------------------------------------------------------------


def table_block(entries: list[dict[str, Any]], stem: str, key: str) -> str:
    entry = by_file(entries, stem)
    try:
        table = entry["tables"][key]
    except KeyError:
        raise LedgerError(f"{stem}.json has no table {key!r}") from None
    return markdown_table(table["columns"], table["rows"])


def index_block(entries: list[dict[str, Any]]) -> str:
    """Every result file, newest first: the measurement, when, the machine, where its figures came from."""
    rows = [
        [
            f"[{e['measurement']}](results/{e['file']}.json)",
            when_line(e),
            machine_line(e),
            e["source"].split(" (")[0],
        ]
        for e in sorted(entries, key=_when, reverse=True)
    ]
    return markdown_table(["measurement", "date", "machine", "source"], rows)


def _blocks() -> dict[str, Any]:
    return {"index": index_block, **dict(ledger_blocks.BLOCKS.items())}


def render_block(name: str, entries: list[dict[str, Any]]) -> str:
    if name.startswith("table:"):
        _, stem, key = (name.split(":") + ["", ""])[:3]
        return table_block(entries, stem, key)
    blocks = _blocks()
    if name not in blocks:
        raise LedgerError(
            f"unknown ledger block {name!r} (known: {', '.join(sorted(blocks))}, table:FILE:KEY)"
        )
    return blocks[name](entries)


def render(text: str, entries: list[dict[str, Any]]) -> str:
    """A page with every generated block written from the ledger."""
    return BLOCK.sub(lambda m: m.group(1) + render_block(m.group("name"), entries) + m.group(4), text)


def pages(root: Path) -> list[Path]:
    out: list[Path] = []
    for pattern in PAGES:
        out += sorted(root.glob(pattern))
    return out


def stale(root: Path = Path(".")) -> list[str]:
    """'page: block NAME' for each generated block that differs from what the ledger makes."""
    entries = load(root)
    out = []
    for page in pages(root):
        text = page.read_text(encoding="utf-8")
        for m in BLOCK.finditer(text):
            if render_block(m.group("name"), entries) != m.group("body"):
                out.append(f"{page.relative_to(root)}: block {m.group('name')}")
    return out


def write(root: Path = Path(".")) -> list[Path]:
    entries = load(root)
    changed = []
    for page in pages(root):
        text = page.read_text(encoding="utf-8")
        new = render(text, entries)
        if new != text:
            page.write_text(new, encoding="utf-8")
            changed.append(page)
    return changed


def checkout() -> Path:
    """The checkout whose docs/results/ a benchmark writes into: this source tree's, else the current one."""
    here = Path(__file__).resolve().parents[3]
    return here if (here / "docs" / "results").is_dir() else Path.cwd()


def add_ledger_flag(parser: argparse.ArgumentParser) -> None:
    """--ledger MEASUREMENT on a benchmark: also write its result into the ledger as a run of MEASUREMENT."""
    parser.add_argument(
        "--ledger",
        metavar="MEASUREMENT",
        default=None,
        help="also write the result into docs/results/ as a run of MEASUREMENT (the ledger; paths trimmed)",
    )


def machine_of(result: dict[str, Any]) -> dict[str, Any]:
    """The result's own machine line (bench.json's), else this machine's: cream.device.describe()."""
    machine = result.get("machine")
    if isinstance(machine, dict) and "cpu" in machine and "isa" in machine:
        return machine
    from cream import device  # torch's oneDNN check: only where a result names no machine

    return device.describe()


def to_ledger(measurement: str | None, result: Any, argv: list[str] | None = None) -> Path | None:
    """A benchmark's result into docs/results/ with this machine, today and its command line; None without
    --ledger. What the benchmark measured and wrote is unchanged."""
    if not measurement:
        return None
    body = result if isinstance(result, dict) else {"rows": result}
    argv = list(sys.argv if argv is None else argv)
    root = checkout()
    script = Path(argv[0]).resolve() if argv else None
    source = Path(__file__).resolve().parents[3]  # the source tree: benchmarks/ sits at its top
    if script is not None and script.is_relative_to(source):
        argv[0] = str(script.relative_to(source))
    command = shlex.join(["python", *argv])
    path = record(body, measurement=measurement, command=command, machine=machine_of(body), root=root)
    print(f"ledger: {path} (python -m cream.reporting.ledger rewrites the blocks that quote it)", flush=True)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cream.reporting.ledger", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--root", type=Path, default=Path("."), help="the checkout (default: here)")
    parser.add_argument("--check", action="store_true", help="fail if a generated block is stale")
    sub = parser.add_subparsers(dest="action")
    add = sub.add_parser("add", help="a result file into docs/results/, trimmed of paths")
    add.add_argument("result", type=Path)
    add.add_argument("--measurement", required=True)
    add.add_argument("--command", required=True, help="the command that produced the result")
    add.add_argument("--date", default=None, help="YYYY-MM-DD (default: today)")
    add.add_argument(
        "--tables-from",
        type=Path,
        default=None,
        help="a Markdown file (report.md): its tables as t1, t2, ...",
    )
    args = parser.parse_args(argv)
    try:
        if args.action == "add":
            result = read_any(args.result)
            if args.tables_from is not None:
                result["tables"] = markdown_tables(args.tables_from.read_text(encoding="utf-8"))
            path = record(
                result,
                measurement=args.measurement,
                command=args.command,
                machine=machine_of(result),
                root=args.root,
                when=args.date,
            )
            print(f"{path}: written; run python -m cream.reporting.ledger to update the docs")
            return 0
        if args.check:
            bad = stale(args.root)
            for line in bad:
                print(f"stale: {line} (python -m cream.reporting.ledger rewrites it)")
            return 1 if bad else 0
        for page in write(args.root):
            print(f"{page}: blocks rewritten")
        return 0
    except LedgerError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1


def markdown_tables(text: str) -> dict[str, dict[str, list]]:
    """The Markdown tables of a page (report.md) as t1, t2, ...: columns and rows of cell text."""
    tables, block = {}, []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            cells = re.split(r"(?<!\\)\|", line.strip()[1:-1] if line.strip().endswith("|") else line[1:])
            block.append([c.strip() for c in cells])
            continue
        if len(block) > 2:  # a header, its rule and rows
            tables[f"t{len(tables) + 1}"] = {"columns": block[0], "rows": block[2:]}
        block = []
    return tables


def read_any(path: Path) -> dict[str, Any]:
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LedgerError(f"{path}: not a readable JSON file ({err})") from None
    if not isinstance(result, dict):
        raise LedgerError(f"{path}: a result is a JSON object")
    return result


if __name__ == "__main__":
    raise SystemExit(main())
