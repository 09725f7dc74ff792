"""The runtime: `ckpt` means the same in every command, and exported networks have one name."""

from __future__ import annotations

import os
import time

import pytest

from cream.errors import CreamError
from cream.export.onnx_export import onnx_file
from cream.runtime.checkpoint import resolve_ckpt


def test_ckpt_is_a_path_latest_or_null_everywhere(tmp_path):
    logs = tmp_path / "logs"
    old = logs / "train/runs/a/checkpoints/best-epoch001.ckpt"
    new = logs / "train/multiruns/b/0_r_seed0/checkpoints/best-epoch002.ckpt"
    for path in (old, new):
        path.parent.mkdir(parents=True)
        path.write_bytes(b"")
    os.utime(old, (time.time() - 60, time.time() - 60))
    assert resolve_ckpt("latest", logs) == new
    assert resolve_ckpt(str(old), logs) == old
    assert resolve_ckpt(None, logs) is None
    with pytest.raises(CreamError, match=r"ckpt=null: this command scores a trained network"):
        resolve_ckpt(None, logs, untrained=False)
    with pytest.raises(CreamError, match=r"no train.py checkpoint under .*; pass ckpt=PATH, or ckpt=null"):
        resolve_ckpt("latest", tmp_path / "empty")


def test_exported_networks_have_one_name(tmp_path):
    assert onnx_file(tmp_path, 240, 320) == tmp_path / "student_320x240.onnx"
    assert onnx_file(tmp_path, 240, 320, "cpu") == tmp_path / "student_320x240_cpu.onnx"
