"""The ledger's result files: reading, checking and writing docs/results/*.json, the figures they state,
and the measured-figure rule of the pages (cream.reporting.ledger writes the pages' blocks).
Imports the standard library only; writing a result file goes through cream.io (strict JSON, atomic)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from datetime import date as _date
from pathlib import Path
from typing import Any

RESULTS = Path("docs/results")
PAGES = ("README.md", "docs/*.md")
REQUIRED = ("measurement", "date", "machine", "command", "source")
NOT_MEASURED = "not_measurements.json"  # documented quantities that are settings, not measurements

BLOCK = re.compile(r"(<!-- ledger:(?P<name>[^ ]+) -->\n)(?P<body>.*?)(<!-- /ledger -->)", re.S)

# A measured figure: a number with a unit of time, rate, memory or speed-up, or a number right after a
# metric's name. A number glued to x and then a digit (320x240, 1x1) is a size, not a speed-up.
NUM = r"\d[\d,]*(?:\.\d+)?"
UNITS = "fps|ms|s|min|h|hours|GB|GiB|MB|MiB|KB|images/s|frames/s|samples/s|img/s|GOP/s|GFLOP/s|TOP/s|Mpx/s"
UNIT_FIGURE = re.compile(rf"(?<![\w.])({NUM})(?:\s?-\s?({NUM}))?\s?({UNITS})(?![\w/])")
SPEEDUP = re.compile(rf"(?<![\w.])x?({NUM})(?:\s?-\s?({NUM}))?x(?![\w])")
METRIC_FIGURE = re.compile(rf"\b(abs_rel|delta1|δ1|rmse|RMSE|ATE)(?: RMSE)?:?\s+(-?{NUM})")
METRIC_UNIT = {"abs_rel": "abs_rel", "delta1": "delta1", "δ1": "delta1", "rmse": "rmse", "RMSE": "rmse"}
# A quoted issue number: "issue 12", "Issue-14", "issues 3", "#12" (not an anchor's #heading or a colour).
ISSUE = re.compile(r"(?i:\bissues?[ -]\d+\b)|(?<![\w&/])#\d+\b")
CODE = re.compile(r"`[^`\n]*`")


class LedgerError(ValueError):
    """A result file the ledger cannot read, or a block it does not know."""


def _number(text: str) -> str:
    """'2,400' -> '2400', '0.50' -> '0.50': a figure as the docs write it, without thousands commas."""
    return text.replace(",", "")


def figures_in(text: str) -> list[tuple[str, str]]:
    """The measured figures of a text as (number, unit) pairs, inline code left out (it holds commands)."""
    text = CODE.sub(" ", text)
    out: list[tuple[str, str]] = []
    for m in UNIT_FIGURE.finditer(text):
        unit = {"hours": "h"}.get(m.group(3), m.group(3))
        out += [(_number(n), unit) for n in m.group(1, 2) if n]
    for m in SPEEDUP.finditer(text):
        out += [(_number(n), "x") for n in m.group(1, 2) if n]
    for m in METRIC_FIGURE.finditer(text):
        unit = METRIC_UNIT.get(m.group(1), "ate")
        out.append((_number(m.group(2)).lstrip("-"), unit))
    return out


def outside_blocks(text: str) -> str:
    """A page with its generated blocks' bodies left out."""
    return BLOCK.sub(lambda m: m.group(1) + m.group(4), text)


def issue_numbers(text: str) -> list[str]:
    return [m.group(0) for m in ISSUE.finditer(CODE.sub(" ", text))]


# -- result files --------------------------------------------------------------------------------------


def read(path: Path) -> dict[str, Any]:
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LedgerError(f"{path}: not a readable JSON result file ({err})") from None
    if not isinstance(entry, dict):
        raise LedgerError(f"{path}: a result file is a JSON object")
    missing = [k for k in REQUIRED if k not in entry]
    if missing:
        raise LedgerError(f"{path}: missing {', '.join(missing)} (every result file carries {REQUIRED})")
    if not re.fullmatch(r"\d{4}-\d\d-\d\d|not recorded", str(entry["date"])):
        raise LedgerError(f"{path}: date {entry['date']!r} is not YYYY-MM-DD or 'not recorded'")
    machine = entry["machine"]
    if not (isinstance(machine, dict) and "cpu" in machine and "isa" in machine):
        raise LedgerError(f"{path}: machine needs cpu and isa")
    bad = _absolute_paths(entry)
    if bad:
        raise LedgerError(f"{path}: an absolute path {bad[0]!r}: trim it (ledger.trim)")
    return {**entry, "file": path.stem}


def load(root: Path = Path(".")) -> list[dict[str, Any]]:
    """Every result file of the ledger, oldest first (then by file name)."""
    paths = sorted((root / RESULTS).glob("*.json"))
    entries = [read(p) for p in paths if p.name != NOT_MEASURED]
    return sorted(entries, key=lambda e: (_when(e), e["file"]))


def _when(entry: dict[str, Any]) -> str:
    d = str(entry["date"])
    return ("0000-00-00" if d == "not recorded" else d) + " " + str(entry.get("time", ""))[:5]


def latest(entries: Iterable[dict[str, Any]], measurement: str) -> dict[str, Any]:
    runs = [e for e in entries if e["measurement"] == measurement]
    if not runs:
        raise LedgerError(f"no result file of measurement {measurement!r} under {RESULTS}")
    return max(runs, key=_when)


def by_file(entries: Iterable[dict[str, Any]], stem: str) -> dict[str, Any]:
    for e in entries:
        if e["file"] == stem:
            return e
    raise LedgerError(f"no result file {RESULTS / (stem + '.json')}")


def figure(entry: dict[str, Any], key: str) -> Any:
    try:
        value = entry["figures"][key]
    except KeyError:
        raise LedgerError(f"{entry['file']}.json has no figure {key!r}") from None
    return value["value"] if isinstance(value, dict) else value


def _strings(obj: Any, skip: frozenset[str] = frozenset()) -> Iterable[str]:
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in skip:
                yield from _strings(v, skip)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v, skip)
    elif isinstance(obj, str):
        yield obj


def _absolute_paths(obj: Any) -> list[str]:
    return [m.group(0) for s in _strings(obj) for m in ABSOLUTE.finditer(s)]


def known_figures(root: Path = Path(".")) -> set[tuple[str, str]]:
    """The (number, unit) pairs the ledger states: its quoted sentences, its figures, the settings list."""
    pairs: set[tuple[str, str]] = set()
    for entry in load(root):
        for text in _strings(entry.get("quoted", [])):
            pairs.update(figures_in(text))
        for value in (entry.get("figures") or {}).values():
            if isinstance(value, dict) and "value" in value:
                pairs.add((_number(str(value["value"])).lstrip("-"), str(value.get("unit", ""))))
                pairs.update(figures_in(str(value.get("text", ""))))
        for table in (entry.get("tables") or {}).values():
            for text in _strings(table):
                pairs.update(figures_in(text))
    settings = root / RESULTS / NOT_MEASURED
    if settings.is_file():
        for text in _strings(json.loads(settings.read_text(encoding="utf-8")).get("quantities", [])):
            pairs.update(figures_in(text))
    return pairs


def unledgered(text: str, known: set[tuple[str, str]]) -> list[tuple[int, str, str]]:
    """(line, number, unit) of each measured figure outside generated blocks that no result file states."""
    out = []
    for i, line in enumerate(outside_blocks(text).splitlines(), 1):
        if line.lstrip().startswith("<!--"):
            continue
        out += [(i, n, u) for n, u in figures_in(line) if (n, u) not in known]
    return out


# -- paths ---------------------------------------------------------------------------------------------

# An absolute path of a machine's file system (a user's, a work or scratch folder), not /usr/bin/time
ABSOLUTE = re.compile(
    r"(?<![\w.:/~])/(?:home|work|tmp|root|Users|mnt|data|scratch|opt|var|srv|media|run|private)(?:/[\w.+*@-]+)+"
)


def trim(obj: Any, root: Path) -> Any:
    """obj with every absolute path made relative to root, or cut to its last two parts outside it."""
    top = str(root.resolve())

    def one(m: re.Match[str]) -> str:
        p = m.group(0)
        if p == top:
            return "."
        if p.startswith(top + "/"):
            return p[len(top) + 1 :]
        parts = Path(p).parts[-2:]
        return "<outside>/" + "/".join(parts)

    if isinstance(obj, dict):
        return {k: trim(v, root) for k, v in obj.items()}
    if isinstance(obj, list):
        return [trim(v, root) for v in obj]
    if isinstance(obj, str):
        return ABSOLUTE.sub(one, obj)
    return obj


def record(
    result: dict[str, Any],
    *,
    measurement: str,
    command: str,
    machine: dict[str, Any] | None = None,
    root: Path = Path("."),
    when: str | None = None,
) -> Path:
    """Write a run's result into the ledger as docs/results/<date>_<measurement>[_n].json; its path."""
    if not re.fullmatch(r"[a-z0-9][a-z0-9_-]*", measurement):
        raise LedgerError(f"measurement {measurement!r}: lower-case letters, digits, - and _ only")
    machine = machine or result.get("machine")
    if not (isinstance(machine, dict) and "cpu" in machine and "isa" in machine):
        raise LedgerError("the result names no machine (cpu, isa): pass machine=cream.device.describe()")
    day = when or _date.today().isoformat()
    entry = {
        "measurement": measurement,
        "date": day,
        "machine": machine,
        "command": command,
        "source": "measured",
        **{
            k: v
            for k, v in result.items()
            if k not in ("machine", "measurement", "date", "command", "source")
        },
    }
    entry = trim(entry, root)
    folder = root / RESULTS
    folder.mkdir(parents=True, exist_ok=True)
    path, n = folder / f"{day}_{measurement}.json", 1
    while path.exists():
        n += 1
        path = folder / f"{day}_{measurement}_{n}.json"
    from cream.io import (
        atomic_write_bytes,
        dumps_json,
    )  # strict JSON, written atomically (cream.io loads torch)

    atomic_write_bytes(path, (dumps_json(entry, indent=1, ensure_ascii=False) + "\n").encode())
    return path


# -- what blocks share ----------------------------------------------------------------------------


def machine_line(entry: dict[str, Any]) -> str:
    m = entry["machine"]
    isa = m["isa"] if isinstance(m["isa"], str) else ", ".join(m["isa"]) or "no AVX2"
    return f"{m['cpu']}: {isa}"


def when_line(entry: dict[str, Any]) -> str:
    t = entry.get("time")
    return f"{entry['date']} {t}" if t else str(entry["date"])


def markdown_table(columns: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join("" if c is None else str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
