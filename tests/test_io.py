"""Every JSON file cream writes is strict JSON (issue 23, item 9): no NaN or Infinity, which strict readers
refuse; numpy scalars become numbers."""

from __future__ import annotations

import ast
import json
import math

import numpy as np
import pytest

from cream.io import atomic_write_json, dumps_json
from helpers.config import ROOT


def strict_load(text: str):
    def refuse(name: str):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_non_finite_numbers_are_written_as_null(tmp_path):
    obj = {
        "nan": math.nan,
        "inf": [math.inf, -math.inf, 1.5],
        "np": np.float64("nan"),
        "f32": np.float32(2.5),
    }
    obj |= {"i": np.int64(3), "b": np.bool_(True), "nested": {"x": (np.float32("inf"),)}}
    path = atomic_write_json(tmp_path / "m.json", obj)
    loaded = strict_load(path.read_text())
    assert loaded == {
        "nan": None, "inf": [None, None, 1.5], "np": None, "f32": 2.5, "i": 3, "b": True,
        "nested": {"x": [None]},
    }  # fmt: skip
    with pytest.raises(ValueError, match="not JSON: NaN"):
        strict_load(json.dumps({"x": math.nan}))  # what json.dumps alone would have written


def test_every_json_writer_goes_through_the_strict_one():
    """A json.dump(s) call in cream writes only through cream.io (strict) or names no file (a digest key, a
    table cell, stdout); the Jetson bundle's stdlib-only scripts write only finite timings."""
    allowed = {"io.py", "tables.py", "report.py", "onnx_export.py", "synthetic.py", "vocabulary_cache.py",
               "teachers.py", "trtexec_log.py", "orbslam3.py", "slam.py"}  # fmt: skip
    writers = set()
    for path in (ROOT / "src/cream").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and node.attr in ("dump", "dumps")
                and ast.unparse(node.value) == "json"
            ):
                writers.add(path.name)
    assert writers <= allowed, writers - allowed
    assert dumps_json({"x": float("nan")}) == '{"x": null}'
