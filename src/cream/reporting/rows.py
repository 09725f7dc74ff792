"""One report row (a train.py or eval.py result, read and checked by read_result), the paper's columns, the
table layout, and Markdown-safe text of what a result file holds."""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cream.errors import CreamError
from cream.io import read_regular
from cream.metrics import METRIC_KEYS
from cream.protocol import COMPARED as PROTOCOL_KEYS
from cream.protocol import protocol_line
from cream.regime_table import REGIMES, is_teacher

# The paper's columns: errors (lower is better), then inlier fractions printed as percentages.
COLUMNS = (
    ("abs_rel", "Rel"),
    ("rmse", "RMS"),
    ("rmse_log", "RMSlog"),
    ("delta1", "δ"),
    ("delta2", "δ²"),
    ("delta3", "δ³"),
)


@dataclass(kw_only=True)
class Run:
    """One row: a train.py or eval.py result."""

    name: str
    regime: str
    metrics: dict[str, float]
    protocol: dict[str, Any]
    path: Path
    extra: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None  # the training seed (train.py results; eval.py results of its checkpoint)
    experiment: str | None = None
    labelled: int | None = None  # training frames with depth (train.py results)
    steps: int | None = None  # optimiser steps taken
    duration_s: float | None = None
    teacher: str | None = None  # the teacher file a student read
    median_scaled: dict[str, float] | None = None  # the same predictions median-scaled per image, if recorded

    @classmethod
    def from_result(cls, name: str, result: dict[str, Any], path: Path) -> Run:
        """From a metrics.json (read_result checks a file's): eval.py's (metrics at the top) or train.py's
        (metrics under "test")."""
        metrics = result.get("test") if "test" in result else result
        metrics = metrics if isinstance(metrics, dict) else {}
        if not all(isinstance(metrics.get(k), int | float) for k in METRIC_KEYS):
            raise CreamError(
                f"{path}/metrics.json has no test metrics (train with test_after_fit=true, or score the "
                "checkpoint with python eval.py ckpt=...)"
            )
        # train.py never flips nor median-scales; what a file does not record is left out (matches any)
        proto = {
            "dataset": result.get("dataset"),
            "split": "test",
            "median_scaling": False,
            "flip_tta": False,
        }
        proto.update(result.get("protocol") or {})
        if proto.get("crop") is not None:
            proto["crop"] = [float(c) for c in proto["crop"]]
        seed = result.get("seed")
        frames = result.get("frames") or {}
        scaled = result.get("test_median_scaled", result.get("median_scaled"))  # train.py's, eval.py's
        teacher = result.get("teacher") or {}
        return cls(
            name=name,
            regime=str(result.get("regime", "?")),
            metrics={k: float(metrics[k]) for k in METRIC_KEYS},
            protocol=proto,
            path=path,
            seed=int(seed) if isinstance(seed, int | float) else None,
            experiment=result.get("experiment"),
            labelled=_int(frames.get("labelled")),
            steps=_int(result.get("global_step")),
            duration_s=result.get("duration_s")
            if isinstance(result.get("duration_s"), int | float)
            else None,
            teacher=teacher.get("path") if isinstance(teacher.get("path"), str) else None,
            median_scaled={k: float(scaled[k]) for k in METRIC_KEYS} if _scores(scaled) else None,
        )


# ----- reading a result file: every field the report uses, of its type, or one line naming the file -------
MAX_RESULT_BYTES = 64 << 20  # a metrics.json is kilobytes: a file this large is no result of cream's
MAX_NESTING = 32  # a result nests a few levels; far deeper would recurse past Python's limit when written
FIX = "rerun that job, or leave its folder out of runs"


class _NotJson(ValueError):
    """NaN or Infinity: Python's json reads them, JSON (and every file cream writes: null) has none."""


def _refuse_constant(name: str) -> Any:
    raise _NotJson(name)


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _scores(value: Any) -> bool:
    return isinstance(value, dict) and all(_finite(value.get(k)) for k in METRIC_KEYS)


def _crop(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 4 and all(_finite(c) for c in value)


NUMBER = "a finite number"
# key -> (the test of a present, non-null value; what it should be, in words); absent and null always pass
TOP_FIELDS: dict[str, tuple[Any, str]] = {
    "dataset": (str, "a dataset name"),
    "experiment": (str, "an experiment name"),
    "seed": (_finite, NUMBER),
    "global_step": (_finite, NUMBER),
    "duration_s": (_finite, NUMBER),
    "protocol": (dict, "an object"),
    "frames": (dict, "an object"),
    "teacher": (dict, "an object"),
}
NESTED_FIELDS: dict[tuple[str, str], tuple[Any, str]] = {
    ("frames", "labelled"): (_finite, NUMBER),
    ("teacher", "path"): (str, "a file path"),
    **{("protocol", k): (str, "a name") for k in ("dataset", "split", "averaging", "gt_source")},
    **{("protocol", k): (_finite, NUMBER) for k in ("min_depth", "max_depth", "images")},
    **{("protocol", k): (bool, "true or false") for k in ("crop_fractional", "median_scaling", "flip_tta")},
    ("protocol", "crop"): (_crop, "four finite numbers [top, bottom, left, right]"),
    ("protocol", "pretrained_source"): (dict, "an object"),
}


def _nesting(value: Any) -> int:
    """How deep lists and objects nest in a parsed JSON value (iterative: no recursion of its own)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict | list) and level > deepest:
            deepest = level
        if isinstance(node, dict | list) and level <= MAX_NESTING:
            stack.extend((child, level + 1) for child in (node.values() if isinstance(node, dict) else node))
    return deepest


def show(value: Any, limit: int = 60) -> str:
    """A value read from a file, as an error line shows it: its repr, at most `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check(value: Any, rule: tuple[Any, str], key: str, path: Path) -> None:
    test, what = rule
    if value is not None and not (isinstance(value, test) if isinstance(test, type) else test(value)):
        raise CreamError(f"{path}: '{key}' is {show(value)}, expected {what}: {FIX}")


def read_result(path: Path) -> dict[str, Any]:
    """A train.py or eval.py metrics.json, checked: a regular file of strict UTF-8 JSON holding an object, a
    regime of cream's regime table, finite metrics, and each other field the report reads of its type.
    Anything else is one CreamError naming the file: a report is never built from a part of the runs."""
    if path.stat().st_size > MAX_RESULT_BYTES:
        raise CreamError(f"{path} is over {MAX_RESULT_BYTES >> 20} MiB, no train.py/eval.py result: {FIX}")
    data = read_regular(path)  # a FIFO or a device in its place is one line, not a hang
    deep = f"{path} is nested more than {MAX_NESTING} levels deep (no result file is): {FIX}"
    try:
        result = json.loads(data.decode("utf-8"), parse_constant=_refuse_constant)
    except UnicodeDecodeError as err:
        raise CreamError(f"{path} is not UTF-8 text (byte {err.start}): {FIX}") from None
    except json.JSONDecodeError as err:
        raise CreamError(f"{path} is not valid JSON (line {err.lineno}): {FIX}") from None
    except _NotJson as err:
        raise CreamError(f"{path} holds {err}, which JSON has not (cream writes null): {FIX}") from None
    except RecursionError:  # deeper than Python's json reads
        raise CreamError(deep) from None
    if _nesting(result) > MAX_NESTING:  # read, but writing report.json would recurse past the limit
        raise CreamError(deep)
    if not isinstance(result, dict):
        kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(type(result))
        raise CreamError(f"{path} holds {kind or 'a number'} at its top level, expected a JSON object: {FIX}")
    regime = result.get("regime")
    if not isinstance(regime, str) or regime not in REGIMES:
        raise CreamError(
            f"{path}: 'regime' is {show(regime)}, not one of cream's regimes ({', '.join(REGIMES)}): {FIX}"
        )
    for key, rule in TOP_FIELDS.items():
        _check(result.get(key), rule, key, path)
    for (node, key), rule in NESTED_FIELDS.items():
        _check((result.get(node) or {}).get(key), rule, f"{node}.{key}", path)
    metrics, where = (result["test"], "test.") if "test" in result else (result, "")
    _check(metrics, (dict, "an object of test metrics"), "test", path)
    for key in METRIC_KEYS:
        if key in (metrics or {}):
            _check(metrics[key], (_finite, NUMBER), where + key, path)
    for node in ("test_median_scaled", "median_scaled"):  # train.py's and eval.py's median-scaled scores
        _check(result.get(node), (_scores, f"an object of the {len(METRIC_KEYS)} finite metrics"), node, path)
    return result


# ----- text from a file, in a Markdown table and on a terminal -------------------------------------------
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")  # line breaks, tabs, terminal escapes
_MARKUP = re.compile(r"([\\`|<>\[\]])")  # a cell's end, code spans, HTML tags, links and images


def plain_text(value: Any) -> str:
    """One line without control characters (no new table row, no terminal escape sequence)."""
    return _CONTROL.sub(" ", str(value))


def md_text(value: Any) -> str:
    """Text read from a result file or a folder name, safe in a Markdown table cell: plain_text with the
    characters that would end the cell or start a tag, a link or a code span backslash-escaped."""
    return _MARKUP.sub(r"\\\1", plain_text(value))


def protocol_md(proto: dict[str, Any]) -> str:
    """protocol_line of a recorded protocol, its names escaped for Markdown (md_text)."""

    def safe(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: safe(v) for k, v in value.items()}
        return md_text(value) if isinstance(value, str) else value

    return protocol_line(safe(proto))


def _int(value: Any) -> int | None:
    return int(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def cell(key: str, value: float) -> str:
    """One metric as the tables print it: deltas as percentages, errors to 3 decimals."""
    return f"{100 * value:.1f}%" if key.startswith("delta") else f"{value:.3f}"


def table_lines(head: list[str], rows: list[tuple[str, list[str]]]) -> list[str]:
    """Markdown lines of Table II: the head, then (regime, cells) rows in order, with the paper's
    "Real-time networks" divider between the teacher rows and the students."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, (regime, cells) in enumerate(rows):
        if i > 0 and is_teacher(rows[i - 1][0]) and not is_teacher(regime):
            lines.append("| Real-time networks |" + " |" * (len(head) - 1))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


__all__ = [
    "COLUMNS", "PROTOCOL_KEYS", "Run", "cell", "md_text", "plain_text", "protocol_md", "read_result", "show",
    "table_lines",
]  # fmt: skip
