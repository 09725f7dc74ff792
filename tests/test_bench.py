"""bench.py on a tiny input with few runs: the table's structure, skipped backends, accuracy deltas."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from cream.errors import CreamError
from cream.export.backends import make_backend
from cream.export.timing import fps_stats
from cream.models import Student
from cream.tasks.bench import bench
from helpers.config import compose_cfg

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


@pytest.mark.slow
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
    acc = report["accuracy"]
    cuda = rows[("48x32", "cuda_fp16")]
    if torch.cuda.is_available():  # timed like the CPU backends, and within fp16's rounding of fp32
        assert cuda["runs"] == 2 and cuda["fps"]["mean"] > 0 and not cuda["note"]
        assert abs(acc["backends"]["cuda_fp16"]["rmse_change_m"]) < 0.05
    else:
        assert cuda["note"].startswith("skipped: no CUDA GPU") and "fps" not in cuda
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


STREAM_CHECK = """
import json, sys
import numpy as np
from cream.export.backends import make_backend
from cream.export.onnx_export import ExportInfo, export_student
from cream.models import Student

net = Student().eval()
export_student(net, 32, 48, sys.argv[1], 17, ExportInfo(regime="untrained"), graph="cpu")
calib = np.random.default_rng(0).random((2, 3, 32, 48), dtype=np.float32)
stream = make_backend("openvino_int8_stream", net, sys.argv[1], threads=2, calib=calib)
sync = make_backend("openvino_int8", net, sys.argv[1], threads=2, calib=calib)
diff = float(np.abs(stream.run(calib[:1]) - sync.run(calib[:1])).max())
print(json.dumps({"note": stream.note, "diff": diff, "ms": stream.timer(calib[:1], 2, 7)}))
"""


@pytest.mark.slow
def test_openvino_stream_backend_times_a_pipeline(tmp_path):
    """In a child process: OpenVINO's stream threads, once started, can crash this process's later forks."""
    pytest.importorskip("openvino")
    pytest.importorskip("nncf")
    out = subprocess.run(
        [sys.executable, "-c", STREAM_CHECK, str(tmp_path / "s.onnx")], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert "2 streams, 3 frames in flight" in got["note"] and got["diff"] < 1e-3  # the same quantized model
    assert len(got["ms"]) == 7 and all(m > 0 for m in got["ms"])
