"""ONNX export: BN folding, TensorRT op/opset checks, ONNX Runtime parity, metadata, callback, bad input."""

from __future__ import annotations

import json
from types import SimpleNamespace

import onnx
import pytest
import torch
from onnx import TensorProto, helper

from cream import CONF_DIR
from cream.callbacks import ExportOnTrainEnd
from cream.errors import CreamError
from cream.export.cpu_graph import cpu_graph
from cream.export.fold import fold_batchnorm
from cream.export.onnx_checks import check_trt_ops
from cream.export.onnx_export import ExportInfo, export_student
from cream.export.profiles import check_profile, load_profile
from cream.models import Student
from cream.runtime.checkpoint import resolve_student
from cream.settings.targets import instantiate_group

H, W = 48, 64


@pytest.fixture(scope="module")
def student() -> Student:
    torch.manual_seed(0)
    net = Student().eval()
    with torch.no_grad():  # trained-looking BN statistics, so folding has something to fold
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    return net


def test_fold_batchnorm_matches_and_leaves_no_bn(student):
    folded = fold_batchnorm(student)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded.modules())
    x = torch.rand(1, 3, H, W)
    with torch.no_grad():
        assert torch.allclose(folded(x), student(x), atol=1e-4)
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in student.modules())  # original untouched


def test_export_for_tx2_parity_ops_metadata(student, tmp_path):
    info = ExportInfo(regime="r", dataset="synthetic", min_depth=1e-3, max_depth=10.0, tensorrt="8.2")
    side = export_student(student, H, W, tmp_path / "s.onnx", 13, info)
    model = onnx.load(tmp_path / "s.onnx")
    onnx.checker.check_model(model, full_check=True)
    assert model.opset_import[0].version == 13
    assert "BatchNormalization" not in side["ops"] and side["ops"]["Conv"] > 0
    check_trt_ops(model, "8.2")
    assert side["ort_parity_max_abs_diff_m"] <= 1e-4
    shape = [d.dim_value for d in model.graph.input[0].type.tensor_type.shape.dim]
    assert shape == [1, 3, H, W]
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["output_units"] == "metres" and meta["input_name"] == "image" and meta["regime"] == "r"
    assert json.loads(meta["caps_m"]) == {"min_depth": 1e-3, "max_depth": 10.0}
    assert json.loads((tmp_path / "s.json").read_text())["opset"] == 13


def test_cpu_graph_is_the_same_function(student):
    net = student
    with torch.no_grad():  # negative BN scales too: the pooled channels' affine must stay after the max-pool
        net = type(student)().eval()
        net.load_state_dict(student.state_dict())
        net.encoder[0].bn.weight[-3:] = torch.tensor([-1.0, 0.7, -0.4])
    cpu = cpu_graph(fold_batchnorm(net))
    for h, w in [(H, W), (40, 56), (8, 8)]:
        x = torch.rand(2, 3, h, w)
        with torch.no_grad():
            assert torch.allclose(cpu(x), net(x), atol=1e-4), (h, w)
    assert cpu.solver.conv.out_channels == 16  # the one-channel solver now fills 16 output lanes
    assert cpu.first.conv.in_channels == 12  # the first layer runs on the space-to-depth image
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in cpu.modules())


def test_export_cpu_graph(student, tmp_path):
    cpu = export_student(student, H, W, tmp_path / "c.onnx", 17, ExportInfo(), graph="cpu")
    trt = export_student(student, H, W, tmp_path / "t.onnx", 17, ExportInfo())
    assert cpu["graph"] == "cpu" and trt["graph"] == "tensorrt"
    assert cpu["ort_parity_max_abs_diff_m"] <= 1e-4
    assert cpu["ops"]["DepthToSpace"] == 1 and "DepthToSpace" not in trt["ops"]
    onnx.checker.check_model(onnx.load(tmp_path / "c.onnx"), full_check=True)
    with pytest.raises(CreamError, match="graph must be one of tensorrt, cpu"):
        export_student(student, H, W, tmp_path / "x.onnx", 17, ExportInfo(), graph="gpu")
    profile = load_profile("x86_cpu")
    assert profile.graph == "cpu" and load_profile("tx2").graph == "tensorrt"
    profile.graph = "fast"
    with pytest.raises(CreamError, match="hardware.graph must be one of tensorrt, cpu, got 'fast'"):
        check_profile(profile)


def _graph_with(op: str, **attrs) -> onnx.ModelProto:
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [4])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [None])
    node = helper.make_node(op, ["x"], ["y"], name="bad_node", **attrs)
    return helper.make_model(
        helper.make_graph([node], "g", [x], [y]), opset_imports=[helper.make_opsetid("", 13)]
    )


def test_rejected_op_is_named():
    with pytest.raises(CreamError, match=r"op Unique \(node 'bad_node'\).*TensorRT 8.2"):
        check_trt_ops(_graph_with("Unique"), "8.2")
    with pytest.raises(CreamError, match="antialiased Resize"):
        check_trt_ops(_graph_with("Resize", antialias=1), "10.3")


def test_opset_the_profile_cannot_read():
    profile = load_profile("tx2")
    assert check_profile(profile) == 13
    with pytest.raises(CreamError, match=r"opset 17 cannot be read by TensorRT 8.2.*hardware.opset=13"):
        check_profile(profile, opset=17)


def test_resolution_not_divisible_by_8(student, tmp_path):
    with pytest.raises(CreamError, match="50x64 .* not divisible by 8"):
        export_student(student, 50, 64, tmp_path / "x.onnx", 13, ExportInfo())
    assert not (tmp_path / "x.onnx").exists()


def test_missing_checkpoint(tmp_path):
    with pytest.raises(CreamError, match="checkpoint not found"):
        resolve_student(str(tmp_path / "none.ckpt"), tmp_path)
    with pytest.raises(CreamError, match="no train.py checkpoint under"):
        resolve_student("latest", tmp_path)


def test_callback_exports_students_only(student, tmp_path):
    cb = ExportOnTrainEnd(hardware="tx2", resolutions=[[H, W]], parity_tol=None)
    trainer = SimpleNamespace(
        is_global_zero=True, sanity_checking=False, checkpoint_callback=None, default_root_dir=str(tmp_path)
    )
    data = {"name": "synthetic", "min_depth": 1e-3, "max_depth": 10.0}
    teacher = SimpleNamespace(hparams={"regime": "teacher", "config": {"dataset": data}}, net=student)
    cb.on_fit_end(trainer, teacher)
    assert not (tmp_path / "export").exists()
    module = SimpleNamespace(hparams={"regime": "r", "config": {"dataset": data}}, net=student)
    cb.on_fit_end(trainer, module)
    out = tmp_path / "export" / "tx2"
    assert (out / "student_64x48.onnx").is_file() and (out / "run.sh").is_file()
    assert json.loads((out / "student_64x48.json").read_text())["regime"] == "r"


@pytest.mark.slow
def test_export_cli(tmp_path, data_dir):
    from helpers.cli import run_cli

    ds = [
        "dataset.height=48",
        "dataset.width=64",
        "dataset.frames_per_scene=2",
        "dataset.scenes={train:2,val:1,test:1}",
    ]
    args = [
        "export.py",
        "ckpt=null",
        "hardware=xavier_nx",
        "resolutions=[[48,64]]",
        "calib_images=4",
        f"out_dir={tmp_path / 'out'}",
        *ds,
    ]
    res = run_cli(args, tmp_path, data_dir)
    assert res.returncode == 0, res.stderr[-2000:]
    out = tmp_path / "out"
    summary = json.loads((out / "export.json").read_text())
    assert summary["opset"] == 17 and summary["models"][0]["qdq"] == "student_64x48_int8qdq.onnx"
    assert (out / "calib_64x48.npy").is_file() and (out / "run.sh").is_file()


def test_export_errors_are_one_line(tmp_path, data_dir, capsys):
    from cream.errors import exit_on_error
    from cream.tasks.export import export
    from helpers.config import compose_cfg, composition_message

    cfg = compose_cfg([f"ckpt={tmp_path / 'missing.ckpt'}"], tmp_path, data_dir, name="export")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(export)(cfg)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: checkpoint not found") and "\n" not in err
    assert "valid hardware keys" in composition_message(["hardware.opsett=13"], name="export")
    assert composition_message(["hardware=tx3"], name="export").startswith("unknown hardware 'tx3'")


def test_train_s_hardware_group_chooses_the_export_callback_s_profile(make_cfg):
    cfg = make_cfg(["hardware=xavier_nx", "hardware.opset=11"])
    cb = next(c for c in instantiate_group(cfg, "callbacks") if isinstance(c, ExportOnTrainEnd))
    assert (cb.profile.name, cb.profile.opset) == ("xavier_nx", 11)
    assert (
        next(
            c for c in instantiate_group(make_cfg([]), "callbacks") if isinstance(c, ExportOnTrainEnd)
        ).profile.name
        == "tx2"
    )


def test_a_hardware_profile_sets_every_key():
    """HardwareConfig has types only: conf/hardware/<name>.yaml is the one source of the values."""
    from omegaconf import OmegaConf

    from cream.export.profiles import load_profile

    node = OmegaConf.load(CONF_DIR / "hardware" / "tx2.yaml")
    node.pop("defaults")
    del node["workspace_mib"]
    with pytest.raises(CreamError, match="hardware profile 'tx2' sets no value for hardware.workspace_mib"):
        load_profile(node)
