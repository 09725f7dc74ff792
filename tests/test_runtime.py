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


def test_a_predictor_moves_to_another_backend_with_its_settings():
    from cream.models.student import Student
    from cream.runtime.predictor import DepthPredictor

    one = DepthPredictor(
        net=Student().eval(), min_depth=1e-3, max_depth=10.0, label="untrained", calib_images=8, opset=13
    )
    one.backend_for(16, 16)  # torch_fp32, built on first use
    other = one.on("ort_fp32")
    assert (other.backend, other.calib_images, other.opset, other.net) == ("ort_fp32", 8, 13, one.net)
    assert other.calib_cache is one.calib_cache and not other._runners and one._runners
