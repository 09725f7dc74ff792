"""`python eval.py`: scoring a trained checkpoint, its protocol, the figures, the diagnostics, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf, open_dict

from cream.data import build_datamodule
from cream.errors import CreamError
from cream.figures.eval_panels import Pearson, band_height, tensor_maps
from cream.metrics import METRIC_KEYS
from cream.resolvers import eval_label
from cream.runtime.checkpoint import load_trained
from cream.runtime.predictor import torch_predictor
from cream.runtime.teachers import load_any_teacher
from cream.tasks.evaluate import evaluate, resolve_dataset
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.metrics import reference_metrics


def ckpt_of(run: Path) -> Path:
    return next((run / "checkpoints").glob("best-*.ckpt"))


def run_eval(runs: dict, data_dir: Path, out: str, *extra: str) -> dict:
    overrides = [f"ckpt={ckpt_of(runs['r'])}", *extra]
    cfg = compose_cfg(overrides, runs["root"], data_dir, name="eval")
    with open_dict(cfg):
        cfg.paths.output_dir = str(runs["root"] / out)
    evaluate(cfg, overrides=overrides)
    return json.loads((runs["root"] / out / "metrics.json").read_text())


def image_metrics(pred: np.ndarray, gt: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The 8 metrics of one image over its valid pixels (float64), by the shared numpy reference."""
    mask = (gt > lo) & (gt < hi)
    return reference_metrics(pred[mask].astype(np.float64), gt[mask].astype(np.float64), lo, hi)


@pytest.mark.slow
def test_metrics_json_equals_metrics_recomputed_from_saved_predictions(runs, data_dir):
    result = run_eval(
        runs, data_dir, "ev_fp32", "precision=fp32", "save_predictions=true", "figure.indices=[]"
    )
    saved = np.load(runs["root"] / "ev_fp32/predictions.npz")
    config = load_trained(ckpt_of(runs["r"])).config
    dm = build_datamodule(OmegaConf.create(config["dataset"]))
    test = dm.make_dataset("test")
    assert sorted(saved["index"].tolist()) == list(range(len(test)))
    per_image = [
        image_metrics(pred, test[int(i)]["depth"][0].numpy(), 1e-3, 10.0)
        for pred, i in zip(saved["pred"], saved["index"], strict=True)
    ]
    expected = dict(zip(METRIC_KEYS, np.mean(per_image, axis=0), strict=True))
    assert {k: result[k] for k in METRIC_KEYS} == pytest.approx(expected, rel=1e-6, abs=1e-9)
    proto = result["protocol"]
    assert proto["dataset"] == "synthetic" and proto["split"] == "test" and proto["images"] == len(test)
    assert proto["crop"] is None and proto["min_depth"] == 1e-3 and proto["max_depth"] == 10.0
    assert proto["averaging"] == "image" and proto["flip_tta"] is False and proto["gt_source"] is None
    assert proto["input_size"] == [48, 64]  # the checkpoint's own dataset settings
    table = (runs["root"] / "ev_fp32/metrics.md").read_text()
    assert table.splitlines()[0] == "| Method | Rel | RMS | RMSlog | δ | δ² | δ³ |"
    assert f"| {100 * result['delta1']:.1f}%" in table and f"{result['abs_rel']:.3f}" in table
    # train.py's own test pass scores the same checkpoint, under the trainer's bf16-mixed precision
    trained = json.loads((runs["r"] / "metrics.json").read_text())["test"]
    assert {k: result[k] for k in METRIC_KEYS} == pytest.approx(trained, abs=1e-2)


@pytest.mark.slow
def test_an_exported_backend_is_scored_through_the_runtime(runs, data_dir):
    ort = run_eval(runs, data_dir, "ev_ort", "backend=ort_fp32", "figure.indices=[0]", "flip_tta=true")
    ref = run_eval(runs, data_dir, "ev_ref", "precision=fp32", "figure.indices=[]", "flip_tta=true")
    assert ort["backend"] == "ort_fp32" and ref["backend"] == "torch"
    assert {k: ort[k] for k in METRIC_KEYS} == pytest.approx({k: ref[k] for k in METRIC_KEYS}, abs=1e-4)
    assert (runs["root"] / "ev_ort/onnx/student_64x48.onnx").is_file()  # cream's one ONNX file name
    frame = "torch, cuda_fp16, openvino_bf16, openvino_fp32, openvino_int8, openvino_int8_avx2, ort_fp32, "
    with pytest.raises(CreamError) as bad:
        run_eval(runs, data_dir, "ev_bad", "backend=tensorrt")
    assert str(bad.value) == f"unknown backend 'tensorrt' (valid: {frame}torch_cl_bf16, torch_fp32)"
    with pytest.raises(CreamError, match="diagnostics.teacher reads the penultimate tensors in PyTorch"):
        run_eval(runs, data_dir, "ev_bad2", "backend=ort_fp32", f"diagnostics.teacher={runs['teacher_file']}")


@pytest.mark.slow
def test_bf16_and_flip_tta_are_stated_and_close_to_fp32(runs, data_dir):
    bf16 = run_eval(runs, data_dir, "ev_bf16", "precision=bf16", "figure.indices=[]", "flip_tta=true")
    fp32 = run_eval(runs, data_dir, "ev_flip32", "precision=fp32", "figure.indices=[]", "flip_tta=true")
    assert bf16["precision"] == "bf16" and bf16["protocol"]["flip_tta"] is True
    # A 1-epoch model predicts near min_depth in places, where bf16 moves the log terms most; a 5-epoch
    # model stays within 1e-3 (docs/evaluation.md).
    assert {k: bf16[k] for k in METRIC_KEYS} == pytest.approx({k: fp32[k] for k in METRIC_KEYS}, abs=1e-2)


def test_flip_tta_averages_the_unmirrored_prediction_of_the_mirror():
    torch.manual_seed(0)
    from cream.models import Student

    net = Student().eval()
    x = torch.rand(2, 3, 16, 24)
    with torch.inference_mode():
        got = torch_predictor(net, torch.device("cpu"), "fp32", True).batch(x, flip=True)
        want = (net(x) + net(x.flip(-1)).flip(-1)) / 2
    assert torch.allclose(got, want, atol=1e-5)


@pytest.mark.slow
def test_dataset_rule_checkpoint_settings_unless_a_group_is_named(runs, data_dir):
    run = load_trained(ckpt_of(runs["r"]))
    keys = [f"ckpt={run.path}", "dataset.eval_batch_size=2", "dataset.max_depth=8"]
    own = resolve_dataset(compose_cfg(keys, runs["root"], data_dir, name="eval"), run, keys)
    assert (own.height, own.width, own.eval_batch_size, own.max_depth) == (48, 64, 2, 8.0)
    assert own.scenes == run.config["dataset"]["scenes"]
    keys = [f"ckpt={run.path}", "dataset=synthetic", "dataset.max_depth=8"]
    group = resolve_dataset(compose_cfg(keys, runs["root"], data_dir, name="eval"), run, keys)
    assert (group.height, group.width, group.max_depth) == (72, 96, 8.0)  # conf/dataset/synthetic.yaml


@pytest.mark.slow
def test_qualitative_figure_has_one_row_per_image(runs, data_dir):
    run_eval(runs, data_dir, "ev_fig", "figure.indices=[0,2,5]")
    png = cv2.imread(str(runs["root"] / "ev_fig/qualitative.png"))
    assert png.shape == (3 * (48 + band_height(64)), 4 * 64, 3)


@pytest.mark.slow
def test_tensor_diagnostics_write_stats_and_one_row_per_chosen_image(runs, data_dir):
    teacher_file = runs["teacher_file"]
    extra = ["figure.indices=[1,3]", "diagnostics.images=4", f"diagnostics.teacher={teacher_file}"]
    diag = run_eval(runs, data_dir, "ev_diag", *extra)["diagnostics"]
    assert diag["images"] == 4 and -1 <= diag["mean_cosine"] <= 1 and diag["teacher"] == str(teacher_file)
    assert diag["magnitude_ratio"] > 0 and -1 <= diag["cosine_error_corr"] <= 1
    assert -1 <= diag["magnitude_corr"] <= 1 and diag["rmse_student"] > 0 and diag["rmse_teacher"] > 0
    written = json.loads((runs["root"] / "ev_diag/diagnostics.json").read_text())
    assert [p["position"] for p in written["per_image"]] == [0, 1, 2, 3]
    png = cv2.imread(str(runs["root"] / "ev_diag/diagnostics.png"))
    assert png.shape == (2 * (48 + band_height(64)), 7 * 64, 3)


@pytest.mark.slow
def test_teacher_from_a_published_file_or_its_run_checkpoint_is_the_same_network(runs):
    student = load_trained(ckpt_of(runs["r"]))
    by_file, _ = load_any_teacher(str(runs["teacher_file"]), student)
    by_ckpt, _ = load_any_teacher(str(ckpt_of(runs["teacher"])), student)
    ckpt_state = by_ckpt.state_dict()
    assert all(torch.equal(v, ckpt_state[k]) for k, v in by_file.state_dict().items())
    with pytest.raises(CreamError, match="learnt from no teacher"):
        load_any_teacher("auto", student)


def test_tensor_maps_and_pearson():
    a = torch.randn(2, 64, 4, 5)
    same, opposite = tensor_maps(a, 2 * a), tensor_maps(a, -a)
    assert torch.allclose(same["cos"], torch.ones(2, 4, 5), atol=1e-5)
    assert torch.allclose(opposite["cos"], -torch.ones(2, 4, 5), atol=1e-5)
    assert torch.allclose(same["mag_t"], 2 * same["mag_s"])
    x, y = torch.randn(1000), torch.randn(1000)
    p = Pearson()
    p.add(x[:300], y[:300] + x[:300])
    p.add(x[300:], y[300:] + x[300:])
    assert p.value() == pytest.approx(np.corrcoef(x.numpy(), (y + x).numpy())[0, 1], abs=1e-6)


@pytest.mark.slow
def test_output_folder_is_named_after_the_checkpoint_and_the_dataset_rule(runs):
    ckpt = str(ckpt_of(runs["r"]))
    assert eval_label(ckpt, [f"ckpt={ckpt}", "dataset.root=/x"]) == "r_synthetic"
    assert eval_label(ckpt, [f"ckpt={ckpt}", "dataset=nyu"]) == "r_nyu"
    assert eval_label("/no/such.ckpt", []) == "unknown_unknown"  # the task then names the problem


@pytest.mark.slow
def test_checkpoint_of_another_architecture_is_one_line(runs, data_dir, tmp_path):
    ckpt = torch.load(ckpt_of(runs["r"]), weights_only=True)
    ckpt["hyper_parameters"]["config"]["arch"] = {"arch": "teacher", "layers": [1, 1, 1, 1], "width": 16}
    bad = tmp_path / "other.ckpt"
    torch.save(ckpt, bad)
    proc = run_cli(["eval.py", f"ckpt={bad}"], tmp_path, data_dir)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith(f"error: checkpoint {bad} does not fit architecture"), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_dataset_without_a_test_split_is_named(runs, data_dir):
    with pytest.raises(CreamError, match="dataset 'synthetic' has no test split"):
        run_eval(runs, data_dir, "ev_nosplit", "dataset.scenes.test=0")


@pytest.mark.slow
def test_unwritable_output_folder_is_one_line(runs, data_dir, tmp_path):
    (tmp_path / "file").write_text("not a folder")
    args = ["eval.py", f"ckpt={ckpt_of(runs['r'])}", f"paths.log_dir={tmp_path}/file/logs"]
    proc = run_cli(args, tmp_path, data_dir)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: output folder {tmp_path}/file/logs/eval/runs/")
    assert "is not writable" in lines[0] and "paths.log_dir=" in lines[0]
