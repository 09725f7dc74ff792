"""bench.py on a tiny input with few runs: the table's structure, skipped backends, accuracy deltas."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from conftest import compose_cfg
from cream.errors import CreamError
from cream.export.backends import make_backend
from cream.export.timing import fps_stats
from cream.models import Student
from cream.tasks.bench import bench

TINY = [
    "ckpt=null",
    "resolutions=[[32,48],[48,64]]",
    "backends=[torch_fp32,ort_fp32,openvino_bf16,cuda_fp16]",
    "runs=2",
    "warmup=1",
    "roofline_size=64",
    "roofline_repeats=1",
    "calib_images=2",
    "accuracy_images=2",
    "dataset.height=48",
    "dataset.width=64",
    "dataset.frames_per_scene=2",
    "dataset.scenes={train:2,val:1,test:1}",
]


def test_bench_table_structure(tmp_path, data_dir, monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)  # as if the optional extra were not installed
    cfg = compose_cfg(TINY, tmp_path, data_dir, name="bench")
    report = bench(cfg)
    rows = {(r["resolution"], r["backend"]): r for r in report["rows"]}
    assert len(rows) == 8
    timed = rows[("64x48", "ort_fp32")]
    assert timed["runs"] == 2 and timed["fps"]["min"] <= timed["fps"]["mean"] <= timed["fps"]["max"]
    assert timed["gflops"] > 0 and timed["roofline_fraction"] > 0 and timed["pixels"] == 48 * 64
    assert rows[("64x48", "openvino_bf16")]["note"].startswith("skipped: OpenVINO not installed")
    assert rows[("48x32", "cuda_fp16")]["note"].startswith("skipped")
    acc = report["accuracy"]
    assert acc["images"] == 2 and acc["backends"]["torch_fp32"]["delta1_change_pp"] == 0.0
    assert abs(acc["backends"]["ort_fp32"]["rmse_change_m"]) < 1e-3
    assert set(report["roofline"]) >= {"fp32", "bf16", "int8"}
    out = tmp_path / "run"
    assert json.loads((out / "bench.json").read_text())["rows"][0]["backend"] == "torch_fp32"
    md = (out / "bench.md").read_text()
    assert "| 64x48 | openvino_bf16 | skipped: OpenVINO not installed" in md and "% roofline" in md


def test_unknown_backend(tmp_path, data_dir):
    cfg = compose_cfg([*TINY, "backends=[torch_fp33]"], tmp_path, data_dir, name="bench")
    with pytest.raises(CreamError, match="unknown backend 'torch_fp33'"):
        bench(cfg)


def test_fps_stats_and_int8_without_calibration(tmp_path):
    s = fps_stats([10.0, 20.0])
    assert s["mean"] == pytest.approx(1000 / 15) and (s["min"], s["max"]) == (50.0, 100.0)
    be = make_backend("openvino_int8", Student(), tmp_path / "none.onnx", calib=None)
    assert be.run is None and be.note.startswith("skipped")
    x = np.zeros((1, 3, 16, 16), np.float32)
    assert make_backend("torch_fp32", Student(), tmp_path / "none.onnx").run(x).shape == (1, 1, 16, 16)


def test_openvino_stream_backend_times_a_pipeline(tmp_path):
    pytest.importorskip("openvino")
    pytest.importorskip("nncf")
    from cream.export.onnx_export import ExportInfo, export_student

    net = Student().eval()
    onnx_path = tmp_path / "s.onnx"
    export_student(net, 32, 48, onnx_path, 17, ExportInfo(regime="untrained"))
    calib = np.random.default_rng(0).random((2, 3, 32, 48), dtype=np.float32)
    stream = make_backend("openvino_int8_stream", net, onnx_path, threads=2, calib=calib)
    sync = make_backend("openvino_int8", net, onnx_path, threads=2, calib=calib)
    assert stream.timer is not None and "2 frames in flight" in stream.note
    x = calib[:1]
    assert np.allclose(stream.run(x), sync.run(x), atol=1e-3)  # the same quantized model
    ms = stream.timer(x, 2, 7)
    assert len(ms) == 7 and all(m > 0 for m in ms)
