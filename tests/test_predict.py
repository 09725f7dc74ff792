"""predict.py on an image, a folder and a tiny video; a camera that does not open fails with one line."""

from __future__ import annotations

import importlib.util
import json

import cv2
import numpy as np
import pytest
import torch

import cream.device
from cream.data.readers import read_depth
from cream.errors import CreamError
from cream.runtime.predictor import load_predictor
from cream.tasks.predict import predict
from helpers.cli import run_cli
from helpers.config import compose_cfg

pytestmark = pytest.mark.slow  # predict.py in a child process, or a network exported and run per backend


def _image(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.resize(
        rng.integers(0, 255, (6, 8, 3), dtype=np.uint8), (64, 48), interpolation=cv2.INTER_LINEAR
    )


def test_predict_image_and_folder(tmp_path, data_dir):
    src = tmp_path / "images"
    src.mkdir()
    for i in range(2):
        cv2.imwrite(str(src / f"im{i}.png"), _image(i))
    out = tmp_path / "out_one"
    predict(compose_cfg([f"input={src / 'im0.png'}", f"output={out}"], tmp_path, data_dir, name="predict"))
    scale = json.loads((out / "depth_scale.json").read_text())["depth_scale"]
    depth = read_depth(out / "im0_depth.png", scale)
    assert depth.shape == (48, 64) and depth.max() <= 10.0 + 1 / scale and depth.min() > 0
    assert cv2.imread(str(out / "im0_jet.png")).shape == (48, 64, 3)
    info = predict(
        compose_cfg([f"input={src}", f"output={tmp_path / 'out_dir'}"], tmp_path, data_dir, name="predict")
    )
    assert info["images"] == 2 and "warning" in info
    assert sorted(p.name for p in (tmp_path / "out_dir").glob("*_depth.png")) == [
        "im0_depth.png",
        "im1_depth.png",
    ]


def test_predict_video_side_by_side(tmp_path, data_dir):
    video = tmp_path / "in.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    for i in range(4):
        writer.write(_image(i))
    writer.release()
    out = tmp_path / "out"
    info = predict(compose_cfg([f"input={video}", f"output={out}"], tmp_path, data_dir, name="predict"))
    assert info["frames"] == 4 and info["network_fps"] > 0
    cap = cv2.VideoCapture(str(out / "depth.mp4"))
    ok, frame = cap.read()
    assert ok and frame.shape == (48, 128, 3)  # RGB | depth
    assert not list(out.glob(".depth.partial*"))


def test_bad_inputs_fail_with_one_line(tmp_path, data_dir):
    proc = run_cli(["predict.py", "input=99"], tmp_path, data_dir)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "camera 99 does not open" in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr
    for value, text in (
        (tmp_path / "nope.png", "input not found"),
        (tmp_path / "a.txt", "unknown file type"),
    ):
        (tmp_path / "a.txt").write_text("x")
        with pytest.raises(CreamError, match=text):
            predict(compose_cfg([f"input={value}"], tmp_path, data_dir, name="predict"))


def test_predict_backends_run_the_same_network(tmp_path):
    rgb = _image(3)
    torch_depth = load_predictor(None)(rgb)
    ort = load_predictor(None, backend="ort_fp32", work_dir=tmp_path)
    assert np.allclose(ort(rgb), torch_depth, atol=1e-4)
    assert (tmp_path / "onnx" / "student_64x48.onnx").is_file()  # cream's one ONNX name (onnx_file)
    with pytest.raises(CreamError, match="unknown backend 'tensorrt'"):
        load_predictor(None, backend="tensorrt")
    with pytest.raises(CreamError, match="calibrates on the checkpoint's training images"):
        load_predictor(None, backend="openvino_int8", work_dir=tmp_path)(rgb)
    if not cream.device.bf16_supported():  # last: the checks above run on every CPU
        pytest.skip("torch_cl_bf16: this CPU has no native bf16 (AVX512-BF16/AMX); oneDNN would refuse it")
    bf16 = load_predictor(None, backend="torch_cl_bf16", work_dir=tmp_path / "bf16")
    assert np.abs(bf16(rgb) - torch_depth).max() < 0.1 and not (tmp_path / "bf16").exists()  # no ONNX written


@pytest.mark.skipif(importlib.util.find_spec("openvino") is None, reason="OpenVINO (optional) not installed")
def test_predict_with_openvino_int8(runs, tmp_path, data_dir):
    """A child process (OpenVINO's threads can crash this process's later forks): int8 on a trained run."""
    cv2.imwrite(str(tmp_path / "im.png"), _image(4))
    ckpt = next((runs["r"] / "checkpoints").glob("best-*.ckpt"))
    out = tmp_path / "out"
    args = [f"ckpt={ckpt}", f"input={tmp_path / 'im.png'}", f"output={out}"]
    proc = run_cli(["predict.py", *args, "backend=openvino_int8"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((out / "predict.json").read_text())["backend"] == "openvino_int8"
    assert list((out / "onnx").glob("student_*_cpu.onnx"))
    scale = json.loads((out / "depth_scale.json").read_text())["depth_scale"]
    int8 = read_depth(out / "im_depth.png", scale)
    proc = run_cli(["predict.py", *args[:2], f"output={tmp_path / 'ref'}"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    ref = read_depth(tmp_path / "ref" / "im_depth.png", scale)
    assert int8.shape == ref.shape and np.median(np.abs(int8 - ref) / ref) < 0.05  # int8 near fp32


def test_every_pytorch_path_follows_one_bf16_rule_and_one_flip_rule(monkeypatch):
    """bench's and predict's torch_cl_bf16 backend, eval's Predictor and DepthPredictor.batch give the same
    depth: the body in bf16, the solver in fp32 (its output is not rounded to bf16), flip TTA as one mean."""
    from cream.export.fold import fold_batchnorm
    from cream.models import Student
    from cream.runtime.backends import make_backend
    from cream.runtime.predictor import DepthPredictor, torch_predictor

    monkeypatch.setattr(
        cream.device, "bf16_supported", lambda: True
    )  # emulated here if not native: tiny input
    torch.manual_seed(0)
    net = Student().eval()
    x = torch.rand(2, 3, 16, 24)
    eval_path = torch_predictor(fold_batchnorm(net), torch.device("cpu"), "bf16", True).batch(x)
    run = make_backend("torch_cl_bf16", net, None, 0, None).run
    backend_path = torch.from_numpy(np.concatenate([run(x[i : i + 1].numpy()) for i in range(2)]))
    assert torch.allclose(eval_path, backend_path, atol=1e-5)
    assert not torch.equal(backend_path, backend_path.bfloat16().float())  # the solver ran in fp32
    fp32 = DepthPredictor(net=net, min_depth=0.0, max_depth=10.0, label="test", backend="torch_fp32")
    flipped = torch_predictor(net, torch.device("cpu"), "fp32", False).batch(x, flip=True)
    assert torch.allclose(fp32.batch(x, flip=True), flipped, atol=1e-5)
