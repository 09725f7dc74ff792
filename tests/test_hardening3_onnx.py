"""Hardening III, item 3: an ONNX file in a work folder is reused only for the network, checkpoint and export
settings its sidecar records (with the file's own sha256); anything else is exported again with one warning,
and external data outside the file's folder is refused in one line before anything opens it."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
import torch

import cream.export.onnx_checks
from cream.errors import CreamError, exit_on_error
from cream.export.onnx_export import onnx_file, sidecar_file
from cream.io import file_hash
from cream.models import Student
from cream.runtime.backends import make_backend
from cream.runtime.predictor import DepthPredictor, load_predictor

H, W = 24, 32  # small: every export runs the network a few times
CACHE_LOG = "cream.export.onnx_cache"


def _checkpoint(path: Path, seed: int) -> Path:
    """A train.py-shaped checkpoint of a Student with its own random weights (what load_trained reads)."""
    torch.manual_seed(seed)
    state = {f"net.{k}": v for k, v in Student().state_dict().items()}
    dataset = {"name": "synthetic", "height": H, "width": W, "min_depth": 0.01, "max_depth": 100.0}
    config = {"arch": {"arch": "student"}, "dataset": dataset, "regime": {"name": "r", "epochs": 1}}
    torch.save({"state_dict": state, "hyper_parameters": {"regime": "r", "config": config}}, path)
    return path


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("ckpts")
    return {name: _checkpoint(root / f"{name}.ckpt", seed) for name, seed in (("a", 1), ("b", 2))}


@pytest.fixture(scope="module")
def rgb() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def fresh(ckpts, rgb, tmp_path_factory) -> dict[str, dict]:
    """Each checkpoint exported into a folder of its own: its depth and its ONNX file's bytes."""
    out = {}
    for name, ckpt in ckpts.items():
        work = tmp_path_factory.mktemp(f"fresh_{name}")
        depth = load_predictor(str(ckpt), backend="ort_fp32", work_dir=work)(rgb)
        out[name] = {"depth": depth, "onnx": onnx_file(work / "onnx", H, W), "work": work}
    assert not np.allclose(out["a"]["depth"], out["b"]["depth"], atol=1e-3)  # two different networks
    return out


@pytest.fixture
def opened(monkeypatch) -> list[str]:
    """The sha256 of every model ONNX Runtime is given (parity checks of fresh exports included)."""
    seen: list[str] = []
    real = cream.export.onnx_checks.ort_session

    def spy(model, *args, **kwargs):
        data = model if isinstance(model, bytes) else Path(model).read_bytes()
        seen.append(hashlib.sha256(data).hexdigest())
        return real(model, *args, **kwargs)

    monkeypatch.setattr(cream.export.onnx_checks, "ort_session", spy)
    return seen


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == CACHE_LOG and r.levelno == logging.WARNING]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_another_checkpoint_in_the_same_folder_is_exported_again(ckpts, fresh, rgb, tmp_path, caplog):
    caplog.set_level(logging.INFO)
    shutil.copytree(fresh["a"]["work"] / "onnx", tmp_path / "onnx")  # A's export, as A's run left it
    depth = load_predictor(str(ckpts["b"]), backend="ort_fp32", work_dir=tmp_path)(rgb)
    path = onnx_file(tmp_path / "onnx", H, W)
    assert np.allclose(depth, fresh["b"]["depth"], atol=1e-6)  # B's own network, not A's
    assert not np.allclose(depth, fresh["a"]["depth"], atol=1e-3)
    (line,) = _warnings(caplog)
    assert line.startswith(f"{path} was exported from another checkpoint (") and "checkpoint_sha256" in line
    assert line.endswith(": exporting again")
    side = json.loads(sidecar_file(path).read_text())
    assert side["export_key"]["checkpoint_sha256"] == file_hash(ckpts["b"]) and side["checkpoint"] == str(
        ckpts["b"]
    )
    assert side["onnx_sha256"] == _sha(path) and side["regime"] == "r"
    caplog.clear()
    stamp = path.stat().st_mtime_ns
    load_predictor(str(ckpts["b"]), backend="ort_fp32", work_dir=tmp_path)(rgb)
    assert _warnings(caplog) == [] and path.stat().st_mtime_ns == stamp  # the same network: reused


@pytest.mark.parametrize("sidecar", ["none", "another_checkpoints", "its_own"])
def test_a_planted_onnx_is_exported_again_never_loaded(ckpts, fresh, rgb, tmp_path, caplog, opened, sidecar):
    """A's ONNX put where B's belongs: with no sidecar, with A's sidecar, or with B's (the bytes differ)."""
    caplog.set_level(logging.INFO)
    path = onnx_file(tmp_path / "onnx", H, W)
    path.parent.mkdir(parents=True)
    if sidecar == "its_own":
        shutil.copyfile(sidecar_file(fresh["b"]["onnx"]), sidecar_file(path))
    shutil.copyfile(fresh["a"]["onnx"], path)
    if sidecar == "another_checkpoints":
        shutil.copyfile(sidecar_file(fresh["a"]["onnx"]), sidecar_file(path))
    planted = _sha(path)
    opened.clear()
    caplog.clear()
    depth = load_predictor(str(ckpts["b"]), backend="ort_fp32", work_dir=tmp_path)(rgb)
    assert np.allclose(depth, fresh["b"]["depth"], atol=1e-6)
    assert planted not in opened and _sha(path) in opened  # the planted file never reached ONNX Runtime
    (line,) = _warnings(caplog)
    why = {
        "none": "has no sidecar student_32x24.json recording its checkpoint",
        "another_checkpoints": "was exported from another checkpoint (",
        "its_own": "is not the file its sidecar student_32x24.json records (its sha256 differs)",
    }[sidecar]
    assert line.startswith(f"{path} {why}") and line.endswith(": exporting again")


def _untrained(seed: int, work: Path, **kwargs) -> DepthPredictor:
    torch.manual_seed(seed)
    return DepthPredictor(
        net=Student().eval(), min_depth=0.0, max_depth=1e3, label="untrained", backend="ort_fp32",
        work_dir=work, **kwargs,
    )  # fmt: skip


@pytest.fixture(scope="module")
def untrained(tmp_path_factory) -> dict:
    """An untrained Student (seed 0) exported once at H x W: its folder, an input and its depth there."""
    work = tmp_path_factory.mktemp("untrained")
    x = torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(0))
    return {"work": work, "x": x, "depth": _untrained(0, work).batch(x)}


def _copy(untrained: dict, to: Path) -> torch.Tensor:
    """The untrained export copied into the folder `to` (the key has no path: it is reused there)."""
    shutil.copytree(untrained["work"] / "onnx", to / "onnx")
    return untrained["x"]


def test_a_changed_setting_exports_again(untrained, tmp_path, caplog):
    caplog.set_level(logging.INFO)
    x = _copy(untrained, tmp_path)
    assert torch.allclose(_untrained(0, tmp_path).batch(x), untrained["depth"], atol=1e-6)
    assert _warnings(caplog) == []  # reused: the key names no folder
    depth = _untrained(0, tmp_path, opset=16).batch(x)  # the same untrained weights, another opset
    path = onnx_file(tmp_path / "onnx", H, W)
    (line,) = _warnings(caplog)
    assert line == f"{path} was exported from other settings (opset 17, now 16): exporting again"
    assert json.loads(sidecar_file(path).read_text())["export_key"]["opset"] == 16
    # another size's file planted under this size's name (with its sidecar): the input shape differs
    small = onnx_file(tmp_path / "onnx", 16, 24)
    shutil.copyfile(path, small)
    shutil.copyfile(sidecar_file(path), sidecar_file(small))
    caplog.clear()
    assert _untrained(0, tmp_path, opset=16).batch(x[..., :16, :24]).shape == (1, 1, 16, 24)
    (line,) = _warnings(caplog)
    assert line.startswith(f"{small} was exported from other settings (input_shape [1, 3, {H}, {W}]")
    # an untrained network of other weights (ckpt=null has no file: the weights are the key)
    caplog.clear()
    other = _untrained(1, tmp_path, opset=16).batch(x)
    assert "was exported from another checkpoint (weights_sha256" in _warnings(caplog)[0]
    assert not torch.allclose(other, depth, atol=1e-3)


def _external(model: onnx.ModelProto, location: str) -> onnx.ModelProto:
    """The model with its first initializer's data said to lie in `location` (the proto only)."""
    model = onnx.ModelProto.FromString(model.SerializeToString())
    tensor = model.graph.initializer[0]
    length = len(tensor.raw_data)
    tensor.ClearField("raw_data")
    tensor.data_location = onnx.TensorProto.EXTERNAL
    for key, value in (("location", location), ("offset", "0"), ("length", str(length))):
        entry = tensor.external_data.add()
        entry.key, entry.value = key, value
    return model


@pytest.mark.parametrize("where", ["dotdot", "absolute", "link"])
def test_external_data_outside_its_folder_is_refused_in_one_line(untrained, tmp_path, capsys, opened, where):
    """Even with a sidecar forged to match (the key is no secret), nothing opens data outside the folder."""
    x = _copy(untrained, tmp_path)
    path = onnx_file(tmp_path / "onnx", H, W)
    secret = tmp_path / "secret.bin"
    secret.write_bytes(b"\0" * 4096)
    location = {"dotdot": "../secret.bin", "absolute": str(secret), "link": "inside.bin"}[where]
    if where == "link":
        (path.parent / "inside.bin").symlink_to(secret)
    path.write_bytes(_external(onnx.load(path), location).SerializeToString())
    side = json.loads(sidecar_file(path).read_text())
    side["onnx_sha256"] = _sha(path)
    sidecar_file(path).write_text(json.dumps(side))
    opened.clear()
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        exit_on_error(lambda: _untrained(0, tmp_path).batch(x))()
    assert stop.value.code == 2 and opened == []
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"error: ONNX file {path}: tensor '") and f"keeps its data at {location!r}" in err
    assert f"outside the file's folder {path.parent}" in err


def test_external_data_inside_its_folder_still_loads(untrained, tmp_path):
    """An ONNX saved with its weights in a file beside it opens from its own folder (by path), on ONNX Runtime
    and OpenVINO alike, wherever the process runs."""
    x, want = _copy(untrained, tmp_path), untrained["depth"].numpy()
    path = onnx_file(tmp_path / "onnx", H, W)
    big = tmp_path / "big" / "model.onnx"
    big.parent.mkdir()
    onnx.save_model(
        onnx.load(path), big, save_as_external_data=True, location="weights.bin", size_threshold=0
    )
    assert (big.parent / "weights.bin").is_file()
    names = ["ort_fp32"] + (["openvino_fp32"] if importlib.util.find_spec("openvino") else [])
    for name in names:
        run = make_backend(name, Student(), big).run
        assert run is not None and np.allclose(run(x.numpy()), want, atol=1e-4), name
    (big.parent / "weights.bin").unlink()  # a missing data file: one line, not ONNX Runtime's traceback
    with pytest.raises(CreamError, match="not a regular file in its folder"):
        make_backend("ort_fp32", Student(), big)


def test_export_outputs_record_the_checkpoint_and_settings(tmp_path):
    from cream.export.onnx_export import ExportInfo
    from cream.export.pipeline import export_all
    from cream.export.profiles import load_profile

    info = ExportInfo(
        regime="r",
        dataset="synthetic",
        checkpoint="run/best.ckpt",
        checkpoint_sha256="0123456789abcdef",
        min_depth=0.01,
        max_depth=10.0,
    )
    summary = export_all(
        Student().eval(), profile=load_profile("tx2"), out_dir=tmp_path, info=info, resolutions=[[H, W]]
    )
    assert summary["checkpoint_sha256"] == "0123456789abcdef" and summary["checkpoint"] == "run/best.ckpt"
    side = json.loads((tmp_path / "student_32x24.json").read_text())
    key = side["export_key"]
    assert key["checkpoint_sha256"] == "0123456789abcdef" and key["input_shape"] == [1, 3, H, W]
    assert side["onnx_sha256"] == _sha(tmp_path / "student_32x24.onnx")
    meta = {p.key: p.value for p in onnx.load(tmp_path / "student_32x24.onnx").metadata_props}
    assert json.loads(meta["export_key"]) == key  # the deployed ONNX file names its source too
    bundle = json.loads((tmp_path / "bundle.json").read_text())
    assert bundle["checkpoint_sha256"] == "0123456789abcdef"
    assert (
        bundle["models"][0]["export_key"] == key and bundle["models"][0]["onnx_sha256"] == side["onnx_sha256"]
    )


@pytest.mark.slow
def test_predict_cli_reports_the_new_checkpoints_depth(ckpts, fresh, rgb, tmp_path, data_dir):
    """predict.py backend=ort_fp32 into an output folder that holds A's export, run for B: B's depth."""
    from cream.data.readers import read_depth
    from helpers.cli import run_cli

    image = tmp_path / "im.png"
    cv2.imwrite(str(image), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    out = tmp_path / "out"
    depths = {}
    for name in ("a", "b"):
        args = [f"ckpt={ckpts[name]}", f"input={image}", f"output={out}", "backend=ort_fp32"]
        proc = run_cli(["predict.py", *args], tmp_path, data_dir)
        assert proc.returncode == 0, proc.stderr[-3000:]
        scale = json.loads((out / "depth_scale.json").read_text())["depth_scale"]
        depths[name] = read_depth(out / "im_depth.png", scale)
        said = [line for line in (proc.stdout + proc.stderr).splitlines() if "exporting again" in line]
        assert len(said) == (name == "b"), proc.stdout[-3000:]  # Hydra logs to stdout
    assert "was exported from another checkpoint" in said[0]
    quantum = 1.0 / scale
    b = np.clip(cv2.resize(fresh["b"]["depth"], (W, H)), 0.01, 100.0)
    assert np.abs(depths["b"] - b).max() <= quantum + 1e-6
    assert np.abs(depths["b"] - depths["a"]).max() > 10 * quantum
