"""bench.py on a tiny input with few runs: the table's structure, skipped backends, accuracy deltas."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

import cream.device
from cream.errors import CreamError
from cream.export.cpu_graph import PhaseSpaceSolver, PhaseUpsample, cpu_graph
from cream.export.fold import fold_batchnorm
from cream.models import Student
from cream.runtime.backends import BACKENDS, FRAME_BACKENDS, GRAPH, PRECISION, make_backend
from cream.runtime.bench_report import to_markdown
from cream.runtime.timing import fps_stats, machine, matmul_roofline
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
from cream.runtime.backends import make_backend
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


def run_child(script: str, onnx_path) -> dict:
    """A check script in a child process (OpenVINO's stream threads, once started, can crash this process's
    later forks): the JSON of its last stdout line."""
    out = subprocess.run([sys.executable, "-c", script, str(onnx_path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_openvino_stream_backend_times_a_pipeline(tmp_path):
    """In a child process: OpenVINO's stream threads, once started, can crash this process's later forks."""
    pytest.importorskip("openvino")
    pytest.importorskip("nncf")
    got = run_child(STREAM_CHECK, tmp_path / "s.onnx")
    assert "2 streams, 3 frames in flight" in got["note"] and got["diff"] < 1e-3  # the same quantized model
    assert len(got["ms"]) == 7 and all(m > 0 for m in got["ms"])


def _no_bf16(monkeypatch) -> None:
    monkeypatch.setattr(cream.device, "bf16_supported", lambda: False)


@pytest.mark.parametrize("native", [False, True])
def test_roofline_per_precision_on_the_cpus_own_instructions(monkeypatch, native):
    monkeypatch.setattr(cream.device, "bf16_supported", lambda: native)
    roof = matmul_roofline(64, 1)
    assert roof["fp32"]["gflops"] > 0 and roof["int8"]["gflops"] > 0
    assert "u8s8" in roof["int8"]["how"]  # OpenVINO's quantized conv or ONNX Runtime's MatMulInteger
    if native:  # measured (here maybe emulated in fact: the mock only decides which path runs)
        assert roof["bf16"]["gflops"] > 0 and "bf16" in roof["bf16"]["how"]
    else:  # an emulated bf16 figure is no roofline: reported as such, not measured
        assert roof["bf16"]["gflops"] is None and roof["bf16"]["emulated"]


def test_machine_and_table_name_the_isa(monkeypatch):
    flags = frozenset({"avx2", "fma", "avx512f", "avx512_vnni", "amx_int8", "sse4_2"})
    monkeypatch.setattr(cream.device, "cpu_flags", lambda: flags)
    monkeypatch.setattr(cream.device, "cpu_model", lambda: "Test CPU 9000")
    _no_bf16(monkeypatch)
    m = machine()
    assert m["cpu"] == "Test CPU 9000" and m["isa"] == ["avx2", "fma", "avx512f", "avx512_vnni", "amx_int8"]
    assert m["native_int8_dot"] and not m["native_bf16"]
    roof = {
        "fp32": {"gflops": 100.0, "how": "torch.mm 64^3 fp32"},
        "int8": {"gflops": 200.0, "how": "ONNX Runtime MatMulInteger 64^3 u8s8"},
        "bf16": {"gflops": None, "emulated": True, "how": "not measured"},
    }
    row = {"resolution": "64x48", "backend": "openvino_int8_avx2", "precision": "int8", "graph": "avx2"}
    row |= {"note": "", "gflops": 50.0, "roofline_fraction": 0.25, "mpix_per_s": 1.0}
    row["fps"] = {"mean": 10.0, "min": 9.0, "max": 11.0, "mean_ms": 100.0}
    skipped = {"resolution": "64x48", "backend": "openvino_bf16", "precision": "bf16", "graph": "cpu"}
    skipped["note"] = "skipped: this CPU has no bf16 support"
    report = {"machine": m, "student": "untrained", "runs": 2, "warmup": 1, "roofline": roof}
    md = to_markdown({**report, "rows": [row, skipped], "accuracy": None})
    assert "avx2 fma avx512f avx512_vnni amx_int8; native bf16: no" in md and "Test CPU 9000" in md
    assert "bf16 emulated, not measured" in md and "int8 200 (ONNX Runtime MatMulInteger" in md
    assert "| 64x48 | openvino_int8_avx2 | 10.0 (9.0, 11.0) | 100.00 | 50 | 25.0 |" in md
    assert "| 64x48 | openvino_bf16 | skipped: this CPU has no bf16 support |" in md  # one line, no traceback


def test_bf16_backends_are_skipped_without_native_bf16(monkeypatch, tmp_path):
    _no_bf16(monkeypatch)
    for name in ("torch_cl_bf16", "openvino_bf16"):
        be = make_backend(name, Student(), tmp_path / "none.onnx")
        assert be.run is None and be.note.startswith("skipped: ") and "\n" not in be.note


def test_avx2_backends_in_the_table(tmp_path):
    for name in ("openvino_int8_avx2", "openvino_int8_avx2_stream"):
        assert name in BACKENDS and GRAPH[name] == "avx2" and PRECISION[name] == "int8"
        assert name in OmegaConf.load("conf/bench.yaml").backends
        assert make_backend(name, Student(), tmp_path / "none.onnx", calib=None).note.startswith("skipped")
    assert "openvino_int8_avx2" in FRAME_BACKENDS and "openvino_int8_avx2_stream" not in FRAME_BACKENDS


@pytest.mark.parametrize(
    "widths, size", [(None, (48, 64)), (None, (40, 56)), ([64, 24, 24, 24, 16, 16, 8, 24, 8, 8, 8], (32, 48))]
)
def test_avx2_graph_upsamples_by_phase_convs_exactly(widths, size):
    net = Student(widths=widths).eval()
    gen = torch.Generator().manual_seed(0)
    for bn in (m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)):  # non-trivial folds
        bn.running_mean.normal_(generator=gen)
        bn.running_var.uniform_(0.5, 2.0, generator=gen)
        bn.weight.data.normal_(generator=gen)
        bn.bias.data.normal_(generator=gen)  # phases whose padding the deconv never reads must still be exact
    x = torch.rand(1, 3, *size, generator=gen)
    graph = cpu_graph(fold_batchnorm(net), phase_upsample=True)
    assert not any(isinstance(m, torch.nn.ConvTranspose2d) for m in graph.modules())
    assert isinstance(graph.solver, PhaseSpaceSolver)  # the full-resolution 64-channel map is never formed
    with torch.no_grad():
        assert float((graph(x) - net(x)).abs().max()) < 1e-4


def test_avx2_phase_convs_each_have_their_own_bias():
    # OpenVINO merges equal constants and does not fuse a bias shared by several convs into them
    net = Student().eval()
    for bn in (m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)):
        bn.bias.data.uniform_(-1.0, 1.0)
    graph = cpu_graph(fold_batchnorm(net), phase_upsample=True)
    ups = [m for m in graph.modules() if isinstance(m, PhaseUpsample)]
    assert len(ups) == 3
    for up in ups:
        biases = [conv.bias.detach() for conv in up.convs]
        for i in range(4):
            for j in range(i):
                assert not torch.equal(biases[i], biases[j])
            assert torch.allclose(biases[i], biases[0], rtol=1e-6, atol=1e-30)


AVX2_CHECK = """
import json, sys
import numpy as np
from cream.runtime.backends import make_backend
from cream.export.onnx_export import ExportInfo, export_student
from cream.models import Student

net = Student().eval()
side = export_student(net, 32, 48, sys.argv[1], 17, ExportInfo(regime="untrained"), graph="avx2")
calib = np.random.default_rng(0).random((2, 3, 32, 48), dtype=np.float32)
be = make_backend("openvino_int8_avx2", net, sys.argv[1], threads=2, calib=calib)
out = be.run(calib[:1])
print(json.dumps({"ops": side["ops"], "shape": list(out.shape), "finite": bool(np.isfinite(out).all())}))
"""


@pytest.mark.slow
def test_openvino_int8_avx2_backend_runs(tmp_path):
    pytest.importorskip("openvino")
    pytest.importorskip("nncf")
    got = run_child(AVX2_CHECK, tmp_path / "a.onnx")
    assert "ConvTranspose" not in got["ops"] and got["shape"] == [1, 1, 32, 48] and got["finite"]
