"""FastDepth beside Table I: the network against its paper, the adapter that T and TR reach it through, the
export's fold, and bench.py's peers."""

from __future__ import annotations

import json
import sys

import numpy as np
import onnx
import pytest
import torch
from omegaconf import OmegaConf

from cream.errors import CreamError
from cream.export.fold import fold_batchnorm
from cream.export.onnx_export import ExportInfo, export_student
from cream.models import STUDENT_ARCHS, FastDepth, NetworkError, Student, Teacher, build_network
from cream.models.peers import PEERS, build_peer, peer_name
from cream.models.stats import count_macs, count_parameters
from cream.regimes.factory import check_distillation_point
from cream.runtime.bench_report import peer_table, to_markdown
from cream.settings.deploy import models_of
from cream.tasks.bench import bench
from cream.transfer.transplant import transplant_solver
from helpers.cli import run_cli
from helpers.config import compose_cfg


def _random_bn(net: torch.nn.Module) -> None:
    gen = torch.Generator().manual_seed(0)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.rand(m.num_features, generator=gen) * 0.2 - 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=gen) + 0.5)
            m.weight.data.copy_(torch.rand(m.num_features, generator=gen) + 0.5)


def test_fastdepth_matches_its_paper():
    net = FastDepth()
    # Wofk et al. 2019: about 3.9 M parameters and 0.74 GMACs at 224x224 before pruning
    assert count_parameters(net) == pytest.approx(3.9e6, rel=0.03)
    assert count_macs(net, 224, 224) == pytest.approx(0.74e9, rel=0.02)
    depthwise = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d) and m.groups > 1]
    assert len(depthwise) == 13 + 5 and {m.kernel_size for m in depthwise[13:]} == {(5, 5)}


@pytest.mark.parametrize("size", [(224, 224), (48, 64), (72, 96), (120, 160)])
def test_any_input_size_gives_full_resolution_depth(size):
    net = FastDepth().eval()
    x = torch.rand(2, 3, *size)
    assert net(x).shape == (2, 1, *size)
    assert net.features(x).shape == (2, 32, *size)


def test_the_adapter_bridges_to_the_teachers_64_channels():
    plain, adapted = FastDepth(), FastDepth(adapter=True)
    assert (plain.feature_channels, adapted.feature_channels) == (32, 64)
    assert adapted.adapter.bias is None and adapted.adapter.kernel_size == (1, 1)
    assert adapted.features(torch.rand(1, 3, 48, 64)).shape == (1, 64, 48, 64)
    teacher = Teacher(layers=(1, 1, 1, 1), width=16)
    transplant_solver(teacher, adapted)  # TR: the teacher's 3x3 solver reads the adapter's 64 channels
    assert torch.equal(adapted.solver.weight, teacher.solver.weight)
    assert not adapted.solver.weight.requires_grad and adapted.adapter.weight.requires_grad
    check_distillation_point(adapted, teacher, "fastdepth")
    with pytest.raises(CreamError, match="32 channels, the teacher's 64; set model.adapter=true"):
        check_distillation_point(plain, teacher, "fastdepth")


def test_a_student_without_a_distillation_point_is_one_line():
    class NoSolver(torch.nn.Module):
        feature_channels = 64

    with pytest.raises(CreamError, match="declares no distillation point"):
        check_distillation_point(NoSolver(), Teacher(layers=(1, 1, 1, 1), width=16), "mine")


@pytest.mark.parametrize("adapter", [False, True])
def test_export_folds_batchnorm_and_the_adapter(adapter, tmp_path):
    net = FastDepth(adapter=adapter).eval()
    _random_bn(net)
    folded = fold_batchnorm(net)
    x = torch.rand(1, 3, 48, 64)
    assert (folded(x) - net(x)).abs().max() < 1e-5
    assert folded.solver.in_channels == 32 and getattr(folded, "adapter", None) is None
    # TensorRT-ready (the op check runs inside) and ONNX Runtime parity within 1e-4 m
    meta = export_student(net, 48, 64, tmp_path / "fd.onnx", 17, ExportInfo(), parity_tol=1e-4)
    ops = meta["ops"]
    assert "BatchNormalization" not in ops and meta["ort_parity_max_abs_diff_m"] < 1e-4
    convs = [n for n in onnx.load(tmp_path / "fd.onnx").graph.node if n.op_type == "Conv"]
    assert len(convs) == 1 + 13 * 2 + 5 * 2 + 1  # the adapter is gone: folded into the solver


def test_build_network_and_student_archs():
    assert set(STUDENT_ARCHS) == {"student", "fastdepth"}
    net = build_network({"arch": "fastdepth", "adapter": True})
    assert isinstance(net, FastDepth) and net.feature_channels == 64
    with pytest.raises(NetworkError, match="bad options for arch 'fastdepth'"):
        build_network({"arch": "fastdepth", "width": [8]})
    with pytest.raises(NetworkError, match="FastDepth widths needs 15 widths"):
        build_network({"arch": "fastdepth", "widths": [8]})


def test_peers_by_name_and_their_errors(monkeypatch):
    assert isinstance(build_peer("fastdepth"), FastDepth) and peer_name(Student()) == "student"
    assert peer_name(Student(widths=[64] * 4 + [8] * 3 + [64, 8])) == "student_pruned"
    assert peer_name(FastDepth()) == "fastdepth"
    assert peer_name(FastDepth(widths=[*FastDepth.FULL_WIDTHS[:-1], 8])) == "fastdepth_pruned"
    with pytest.raises(NetworkError, match="unknown peer 'fastdept' in models"):
        build_peer("fastdept")
    monkeypatch.setitem(sys.modules, "transformers", None)  # as if the optional extra were not installed
    with pytest.raises(NetworkError, match="depth_anything_v2_small needs transformers: pip install"):
        build_peer("depth_anything_v2_small")


def test_depth_anything_v2_small_is_its_published_size():
    pytest.importorskip("transformers")
    net = build_peer("depth_anything_v2_small")
    assert count_parameters(net) == pytest.approx(24.8e6, rel=0.01)
    with torch.no_grad():  # a non-multiple of 14 is resized in and back out
        assert net(torch.rand(1, 3, 48, 64)).shape == (1, 1, 48, 64)


def test_models_key_is_checked():
    assert models_of(OmegaConf.create({"models": None}), peers=PEERS) == [None]
    assert models_of(OmegaConf.create({"models": ["student", "x/best.ckpt"]}), peers=PEERS) == [
        "student",
        "x/best.ckpt",
    ]
    for bad, match in ((["nope"], "unknown peer 'nope'"), (3, "models must be a list"), ([], "a list")):
        with pytest.raises((CreamError, NetworkError), match=match):
            models_of(OmegaConf.create({"models": bad}), peers=PEERS)


def test_peer_table_ratios_are_to_table_i_on_the_same_backend():
    rows = [
        {"resolution": "64x48", "backend": "a", "network_index": i, "fps": {"mean": f}}
        for i, f in enumerate([10.0, 40.0])
    ] + [{"resolution": "64x48", "backend": "b", "network_index": 1, "note": "skipped"}]
    nets = [{"name": "fastdepth", "label": "fd"}, {"name": "student", "label": "s"}]
    table = peer_table(rows, nets)
    assert table["reference"] == "s"
    assert table["cells"][0]["ratio"] == [0.25, 1.0] and table["cells"][1]["ratio"] == [None, None]


@pytest.mark.slow
def test_bench_times_peers_in_one_run(tmp_path, data_dir, monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)
    overrides = [
        "models=[student,fastdepth]",
        "resolutions=[[48,64]]",
        "backends=[torch_fp32,ort_fp32]",
        "runs=2",
        "warmup=1",
        "roofline_size=64",
        "roofline_repeats=1",
        "accuracy=false",
    ]
    cfg = compose_cfg(overrides, tmp_path, data_dir, name="bench")
    report = bench(cfg)
    assert [n["name"] for n in report["networks"]] == ["student", "fastdepth"]
    assert not any(n["trained"] for n in report["networks"])
    cells = report["peers"]["cells"]
    assert [c["backend"] for c in cells] == ["torch_fp32", "ort_fp32"]
    assert all(c["ratio"][0] == 1.0 and c["ratio"][1] > 0 for c in cells)
    md = to_markdown(report)
    assert "## Peers in the same run" in md and "random weights (speed only)" in md
    saved = json.loads(next(tmp_path.rglob("bench.json")).read_text())
    assert saved["peers"]["reference"].startswith("student")


@pytest.mark.slow
def test_fastdepth_trains_every_transfer_regime_and_exports(tmp_path, data_dir):
    """R, then T+TR through the adapter with cream's own teacher; export, eval and slam of that checkpoint
    (teacher=hf into FastDepth: tests/test_hf_archs.py)."""
    proc = run_cli(["train.py", "debug=fast", "regime=teacher"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for regime in ("r", "t_tr"):
        proc = run_cli(["train.py", "debug=fast", "model=fastdepth", f"regime={regime}"], tmp_path, data_dir)
        assert proc.returncode == 0, proc.stderr[-2000:]
    run = sorted((tmp_path / "logs" / "train" / "runs").glob("*_t_tr_*"))[-1]
    ckpt = next((run / "checkpoints").glob("best-*.ckpt"))
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    assert state["hyper_parameters"]["config"]["arch"] == {
        "arch": "fastdepth",
        "adapter": True,
        "widths": None,
    }
    assert "net.adapter.weight" in state["state_dict"]
    proc = run_cli(["export.py", f"ckpt={ckpt}", "resolutions=[[48,64]]"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    side = json.loads(next((tmp_path / "logs" / "export").rglob("student_64x48.json")).read_text())
    assert side["regime"] == "t_tr" and side["ort_parity_max_abs_diff_m"] < side["ort_parity_tol_m"]
    for cmd in (["eval.py", f"ckpt={ckpt}"], ["slam.py", f"ckpt={ckpt}", "sequence.frames=8"]):
        proc = run_cli(cmd, tmp_path, data_dir)
        assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(next((tmp_path / "logs" / "eval").rglob("metrics.json")).read_text())
    assert metrics["checkpoint"]["arch"]["arch"] == "fastdepth" and 0 < metrics["delta1"] <= 1
    # a student without its adapter cannot be reached by TR: one line, exit 2
    proc = run_cli(
        ["train.py", "debug=fast", "model=fastdepth", "model.adapter=false", "regime=tr"], tmp_path, data_dir
    )
    assert proc.returncode == 2 and "set model.adapter=true" in proc.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_unknown_model_is_one_line(tmp_path, data_dir):
    proc = run_cli(["train.py", "model=nope"], tmp_path, data_dir, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == "error: unknown model 'nope' (valid: fastdepth, student)"


def test_peer_names_are_students_or_documented():
    assert set(STUDENT_ARCHS) <= set(PEERS) and all(p.what for p in PEERS.values())
    assert np.all([callable(p.build) for p in PEERS.values()])
