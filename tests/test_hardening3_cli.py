"""Hardening III (issue 37), bench, eval, predict and latency-table settings: each bad value is one line, exit
2, before anything is built or written. In-process checks first; a few child processes (slow) last."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from cream.device import resolve_device
from cream.errors import CreamError, exit_on_error
from cream.export.profiles import check_resolutions
from cream.models.peers import PEERS
from cream.netadapt.latency_table import TableError, read_table
from cream.settings.deploy import models_of
from cream.settings.scoring import check_eval_settings, check_positions, eval_settings
from cream.tasks.bench import bench, settings_of
from cream.tasks.evaluate import evaluate
from cream.tasks.predict import folder_images, predict
from helpers.cli import run_cli
from helpers.config import compose_cfg

ALL_BACKENDS = (
    "cuda_fp16, openvino_bf16, openvino_fp32, openvino_int8, openvino_int8_avx2, openvino_int8_avx2_stream, "
    "openvino_int8_stream, ort_fp32, torch_cl_bf16, torch_fp32"
)


def one_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in lines[0], lines
    return lines[0]


def child_line(proc) -> str:
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-3000:]
    return lines[0]


# ----- bench.py's settings ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "override, needle",
    [
        ("backends=[]", "backends must be a non-empty list of backends, got [] (valid: cuda_fp16,"),
        ("backends=torch_fp32", "backends must be a non-empty list of backends, got 'torch_fp32'"),
        ("backends=[ort_fp32,ort_fp32]", "backends lists ort_fp32 twice"),
        ("backends=[torch_fp33]", f"unknown backend 'torch_fp33' in backends (valid: {ALL_BACKENDS})"),
        ("warmup=-3", "warmup must be an integer >= 0, got -3 (e.g. warmup=10)"),
        ("threads=-2", "threads must be an integer >= 0 (0: each library's default, all cores), got -2"),
        ("runs=0", "runs must be an integer >= 1, got 0 (e.g. runs=50)"),
        ("runs=-5", "runs must be an integer >= 1, got -5"),
        ("runs=abc", "runs must be an integer >= 1, got 'abc'"),
        ("roofline_repeats=0", "roofline_repeats must be an integer >= 1"),
        ("accuracy_images=0", "accuracy_images must be an integer >= 1"),
        ("accuracy=yes", "accuracy must be true or false, got 'yes'"),
        (
            "resolutions=[[0,0]]",
            "resolutions: resolution 0x0 (HxW) must be positive multiples of 8 "
            "(e.g. resolutions=[[240,320]])",
        ),  # fmt: skip
        ("resolutions=[[4,4]]", "not divisible by 8; use e.g. resolutions=[[8,8]]"),
        (
            "resolutions=[[50,64]]",
            "resolution 50x64 (HxW) is not divisible by 8; use e.g. resolutions=[[48,64]]",
        ),
        ("resolutions=[48,64]", "resolutions must be a non-empty list of [H, W] pairs, got [48, 64]"),
        ("resolutions=[]", "resolutions must be a non-empty list of [H, W] pairs, got []"),
        ("resolutions=[[48,a]]", "resolutions: a resolution is a pair [H, W] of integers, got [48, 'a']"),
        (
            "resolutions=[[100000,100000]]",
            "resolution 100000x100000 (HxW) is 10000.0 Mpixel, above the 16.8 Mpixel (4096x4096)",
        ),  # fmt: skip
    ],
)
def test_bench_settings_are_one_line(override, needle, tmp_path, data_dir):
    cfg = compose_cfg(["ckpt=null", override], tmp_path, data_dir, name="bench")
    with pytest.raises(CreamError) as err:
        settings_of(cfg)
    assert needle in str(err.value) and "\n" not in str(err.value)
    assert "0x0;" not in str(err.value)  # never a hint that is itself invalid


def test_bench_refuses_before_anything_is_built(tmp_path, data_dir, capsys):
    cfg = compose_cfg(["ckpt=null", "runs=0"], tmp_path, data_dir, name="bench")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(bench)(cfg)
    assert stop.value.code == 2 and "runs must be an integer >= 1, got 0" in one_line(capsys)
    assert not (tmp_path / "run").exists()  # not even the output folder


def test_the_shipped_bench_settings_pass(tmp_path, data_dir):
    settings_of(compose_cfg(["ckpt=null"], tmp_path, data_dir, name="bench"))  # hardware.resolutions too
    assert check_resolutions([[np.int64(48), 64]], "x") == [(48, 64)]  # numpy sizes are sizes


def test_bench_models_each_once():
    with pytest.raises(CreamError, match=r"models lists student twice: name each network once"):
        models_of(OmegaConf.create({"models": ["student", "student"]}), peers=PEERS)
    with pytest.raises(
        CreamError, match=r"models lists x/best.ckpt and ./x/best.ckpt \(the same file\) twice"
    ):
        models_of(OmegaConf.create({"models": ["x/best.ckpt", "./x/best.ckpt"]}), peers=PEERS)
    assert models_of(OmegaConf.create({"models": ["student", "fastdepth"]}), peers=PEERS) == [
        "student",
        "fastdepth",
    ]


# ----- eval.py's settings ----------------------------------------------------------------------------------
def eval_cfg(tmp_path, data_dir, *overrides: str):
    return compose_cfg([f"ckpt={tmp_path / 'missing.ckpt'}", *overrides], tmp_path, data_dir, name="eval")


@pytest.mark.parametrize(
    "override, needle",
    [
        (
            "figure.indices=[a]",
            "figure.indices must be a list of image positions (integers >= 0), got ['a'] "
            "(e.g. figure.indices=[0,1])",
        ),  # fmt: skip
        ("figure.indices=[-1]", "figure.indices must be a list of image positions (integers >= 0), got [-1]"),
        ("figure.indices=3", "figure.indices must be a list of image positions (integers >= 0), got 3"),
        ("diagnostics.indices=[1.5]", "diagnostics.indices must be a list of image positions"),
        ("diagnostics.images=0", "diagnostics.images must be an integer >= 1 or null (all images), got 0"),
        ("device=gpu", "device=gpu is not a device: use auto, cpu, cuda or cuda:<index>"),
        ("device=meta", "device=meta: cream runs on auto, cpu, cuda or cuda:<index> (or mps), not meta"),
    ],
)
def test_eval_settings_are_one_line(override, needle, tmp_path, data_dir):
    with pytest.raises(CreamError) as err:
        check_eval_settings(eval_cfg(tmp_path, data_dir, override))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_eval_figure_indices_checked_before_the_checkpoint_is_read(tmp_path, data_dir, capsys):
    with pytest.raises(SystemExit) as stop:  # the checkpoint does not exist: the settings are checked first
        exit_on_error(evaluate)(eval_cfg(tmp_path, data_dir, "figure.indices=[a]"), [])
    assert stop.value.code == 2 and "figure.indices must be a list" in one_line(capsys)


def test_eval_figure_positions_inside_the_split(tmp_path, data_dir):
    cfg = eval_cfg(tmp_path, data_dir, "figure.indices=[0,9]")
    with pytest.raises(
        CreamError, match=r"figure.indices: position 9 is outside the test split's 4 images \(0..3\)"
    ):
        check_positions(eval_settings(cfg), 4)
    check_positions(eval_settings(eval_cfg(tmp_path, data_dir, "figure.indices=[0,3]")), 4)
    check_positions(eval_settings(eval_cfg(tmp_path, data_dir, "figure.indices=[9]", "figure.indices=[]")), 4)


def test_a_cuda_device_this_machine_lacks_is_one_line(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(CreamError) as err:
        resolve_device("cuda:7")
    assert str(err.value) == (
        "device=cuda:7: this machine has no CUDA GPU (torch.cuda.is_available() is False); use device=cpu"
    )
    assert resolve_device("auto") == torch.device("cpu") and resolve_device("cpu") == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    with pytest.raises(CreamError) as err:
        resolve_device("cuda:7")
    assert str(err.value) == (
        "device=cuda:7: this machine has 2 CUDA GPUs (cuda:0..cuda:1); use device=cuda:0 or device=auto"
    )
    assert resolve_device("cuda:1") == torch.device("cuda:1")


# ----- predict.py: one output name per input -------------------------------------------------------------
def _png(path: Path) -> Path:
    cv2.imwrite(str(path), np.full((48, 64, 3), 128, np.uint8))
    return path


def test_predict_refuses_two_images_of_one_stem(tmp_path, data_dir, capsys):
    src = tmp_path / "images"
    src.mkdir()
    _png(src / "a.png"), _png(src / "a.jpg"), _png(src / "b.png")
    with pytest.raises(CreamError) as err:
        folder_images(src)
    assert str(err.value) == (
        f"folder {src}: a.jpg and a.png would both write a_depth.png and a_jet.png; move one of them to "
        "another folder (or rename it) and run again"
    )
    out = tmp_path / "out"
    cfg = compose_cfg([f"input={src}", f"output={out}"], tmp_path, data_dir, name="predict")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(predict)(cfg)
    assert stop.value.code == 2 and "a.jpg and a.png would both write a_depth.png" in one_line(capsys)
    assert not out.exists() or not any(
        out.iterdir()
    )  # refused before the network is loaded or anything written
    (src / "a.jpg").unlink()
    (src / "sub.png").mkdir()  # a folder named like an image is not an input
    assert [p.name for p in folder_images(src)] == ["a.png", "b.png"]


def test_predict_stems_collide_case_insensitively(tmp_path):
    _png(tmp_path / "A.png"), _png(tmp_path / "a.jpg")
    with pytest.raises(CreamError, match="A.png and a.jpg would both write A_depth.png"):
        folder_images(tmp_path)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("depth_scale=0", "depth_scale must be a number > 0, got 0"),
        ("jet_max=-1", "jet_max must be a number > 0, got -1"),
        ("video_fps=nan", "video_fps must be a finite number > 0, got nan"),
        ("max_frames=0", "max_frames must be an integer >= 1, got 0"),
        ("max_image_pixels=0", "max_image_pixels must be an integer >= 1, got 0"),
    ],
)
def test_predict_settings_are_one_line_before_the_input_is_opened(
    override, needle, tmp_path, data_dir, capsys
):
    cfg = compose_cfg([f"input={tmp_path / 'missing.png'}", override], tmp_path, data_dir, name="predict")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(predict)(cfg)
    assert stop.value.code == 2 and one_line(capsys).startswith(f"error: {needle}")


def test_predict_input_that_is_a_fifo_is_one_line_not_a_hang(tmp_path):
    import os

    from cream.tasks.predict import input_kind

    fifo = tmp_path / "clip.mp4"
    os.mkfifo(fifo)
    with pytest.raises(CreamError, match=r"^input .*clip.mp4 is not a regular file \(a FIFO\)"):
        input_kind(fifo)  # stat only: a regression that opens it would block, not pass


def test_predict_caps_the_decoded_size_of_an_input_image(tmp_path, data_dir, capsys):
    src = _png(tmp_path / "big.png")  # 64x48 = 3072 pixels
    overrides = [f"input={src}", "max_image_pixels=3000", f"output={tmp_path / 'out'}"]
    cfg = compose_cfg(overrides, tmp_path, data_dir, name="predict")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(predict)(cfg)
    line = one_line(capsys)
    assert stop.value.code == 2 and f"{src} is 64x48 pixels" in line and "max_image_pixels=3000" in line
    assert not list((tmp_path / "out").glob("*_depth.png"))


# ----- prune.py's latency tables: one value per key --------------------------------------------------------
HEAD = "# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\nnetwork,student,0,2\n"


def test_a_conflicting_duplicate_latency_row_is_one_line(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text(
        HEAD + "block,c64_k3x3_8x6,64,0.5\nblock,c64_k3x3_8x6,32,0.3\nblock,c64_k3x3_8x6,64,0.7\n"
    )
    with pytest.raises(TableError) as err:
        read_table(str(path))
    assert str(err.value) == (
        f"latency table {path} lines 5 and 7: c64_k3x3_8x6 at 64 channels is timed twice with different ms "
        "(0.5 and 0.7); keep one of the two rows"
    )
    path.write_text(HEAD + "network,student,0,3\n")
    with pytest.raises(
        TableError, match=r"lines 4 and 5: network is timed twice with different ms \(2 and 3\)"
    ):
        read_table(str(path))


def test_an_identical_duplicate_latency_row_is_accepted(tmp_path):
    path = tmp_path / "twice.csv"
    path.write_text(
        HEAD + "block,c64_k3x3_8x6,64,0.5\nblock,c64_k3x3_8x6,64,0.50000\nnetwork,student,0,2.0\n"
    )
    table = read_table(str(path))
    assert table.blocks == {"c64_k3x3_8x6": {64: 0.5}} and table.network_ms == 2.0


# ----- through the root scripts, as a user runs them -------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(
    "override, needle",
    [
        ("runs=0", "error: runs must be an integer >= 1, got 0"),
        ("backends=[]", "error: backends must be a non-empty list of backends, got []"),
        ("resolutions=[48,64]", "error: resolutions must be a non-empty list of [H, W] pairs, got [48, 64]"),
    ],
)
def test_bench_py_bad_settings(override, needle, tmp_path, data_dir):
    proc = run_cli(["bench.py", "ckpt=null", override], tmp_path, data_dir)
    assert child_line(proc).startswith(needle)
    assert not list(tmp_path.rglob("bench.json")) and not list(tmp_path.rglob("*.onnx"))


@pytest.mark.slow
@pytest.mark.parametrize(
    "override, needle",
    [
        ("figure.indices=[a]", "error: figure.indices must be a list of image positions (integers >= 0)"),
        ("device=cuda:7", "error: device=cuda:7: this machine has "),
    ],
)
def test_eval_py_bad_settings(override, needle, tmp_path, data_dir):
    if override.startswith("device") and torch.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    proc = run_cli(["eval.py", f"ckpt={tmp_path / 'missing.ckpt'}", override], tmp_path, data_dir)
    line = child_line(proc)
    assert line.startswith(needle)
    if override.startswith("device") and not torch.cuda.is_available():
        assert line.endswith("(torch.cuda.is_available() is False); use device=cpu")
    assert not list(tmp_path.rglob("metrics.json"))


@pytest.mark.slow
def test_predict_py_two_images_of_one_stem(tmp_path, data_dir):
    src = tmp_path / "images"
    src.mkdir()
    _png(src / "a.png"), _png(src / "a.jpg")
    out = tmp_path / "out"
    proc = run_cli(["predict.py", f"input={src}", f"output={out}"], tmp_path, data_dir)
    assert "a.jpg and a.png would both write a_depth.png and a_jet.png" in child_line(proc)
    assert not list(tmp_path.rglob("*_depth.png")) and not list(tmp_path.rglob("predict.json"))
