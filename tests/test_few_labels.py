"""Transfer with few labels: unlabelled frames, the kd and r_all regimes, compute matching, the pool teacher,
the paired statistics and the label-efficiency curve, on a tiny world."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from omegaconf import open_dict

from cream.data.resumable import ResumableSampler
from cream.data.unlabelled import TrainingFrames, labelled_count, read_unlabelled
from cream.errors import CreamError
from cream.losses import L2Loss
from cream.metrics import METRIC_KEYS
from cream.models import Student
from cream.regimes import REGIME_MODULES, REGIMES
from cream.regimes.depth_module import align_scale_shift
from cream.reporting.curve import Point, labels_needed, points
from cream.reporting.paired import holm, paired, wilcoxon_p
from cream.reporting.rows import Run
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.data import write_png

FEW = ["experiment=few_labels", "debug=fast", "dataset.scenes.pool=2", "dataset.scenes.train=4"]
FEW += ["dataset.labelled_fraction=0.25", "steps_per_epoch=2", "teacher.pool.epochs=1"]


# ----- unlabelled frames -----------------------------------------------------------------------------------
def test_a_folder_of_images_is_read_in_name_order_resized_and_said_once(tmp_path, caplog):
    for i in range(5):
        write_png(tmp_path / f"f{i:02d}.png", np.full((30, 40, 3), 40 * i, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    with caplog.at_level("INFO", logger="cream.data.unlabelled"):
        frames = read_unlabelled(tmp_path, 16, 24, step=2)
    assert frames.shape == (3, 16, 24, 3) and frames.dtype == np.uint8
    assert [int(f[0, 0, 0]) for f in frames] == [0, 80, 160]  # every 2nd, in name order
    assert sum("resized to the training input 24x16" in m for m in caplog.messages) == 1


def test_a_video_file_is_read_frame_by_frame(tmp_path):
    path = tmp_path / "robot.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24))
    for i in range(6):
        writer.write(np.full((24, 32, 3), 30 * i, np.uint8))
    writer.release()
    frames = read_unlabelled(path, 24, 32)
    assert frames.shape == (6, 24, 32, 3)
    assert abs(int(frames[5].mean()) - 150) < 8  # MJPG is lossy


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda d: d / "missing", "does not exist: give a folder of images, a video file or a bag"),
        (lambda d: d, "holds no images"),
        (lambda d: (d / "x.png").write_bytes(b"garbage") and d, "corrupt or unreadable image: .*x.png"),
        (
            lambda d: (d / "clip.mp4").write_bytes(b"\0" * 64) and d / "clip.mp4",
            "clip.mp4: (OpenCV|no frame)",
        ),
    ],
    ids=["missing", "no-images", "corrupt-image", "not-a-video"],
)
def test_bad_unlabelled_input_is_one_line(tmp_path, make, match):
    folder = tmp_path / "frames"
    folder.mkdir()
    with pytest.raises(CreamError, match=match) as err:
        read_unlabelled(make(folder), 16, 24)
    assert "\n" not in str(err.value) and "dataset.unlabelled" in str(err.value)


def test_labelled_part_is_whole_units_and_at_least_one():
    assert labelled_count(120, 0.1, unit=12) == 12  # 10 scenes of 12 frames: 1 scene
    assert labelled_count(120, 0.3, unit=12) == 36
    assert labelled_count(120, 0.01, unit=12) == 12  # never none
    assert labelled_count(50, 1.0) == 50 and labelled_count(50, 0.5) == 25


class Split(torch.utils.data.Dataset):
    def __len__(self):
        return 6

    def __getitem__(self, i):
        depth = torch.full((1, 4, 6), 2.0 + i)
        return {"image": torch.rand(3, 4, 6), "depth": depth, "valid": depth > 0, "K": torch.eye(3)}


def test_training_frames_hide_the_depth_of_unlabelled_frames():
    extra = np.zeros((3, 4, 6, 3), np.uint8)
    ds = TrainingFrames(Split(), labelled=2, extra=extra)
    assert len(ds) == 9 and ds.pool("labelled") == [0, 1] and ds.pool("all") == list(range(9))
    for i in range(9):
        s = ds[i]
        assert set(s) == {"image", "depth", "valid", "index", "labelled"} and s["index"] == i
        assert s["labelled"] == (i < 2) and bool(s["valid"].any()) == (i < 2)
        assert s["depth"].shape == (1, 4, 6) and (s["depth"].sum() > 0) == (i < 2)
    revealed = TrainingFrames(Split(), labelled=2, extra=extra, reveal=True)  # r_all: the split's labels
    assert (
        revealed.pool("labelled") == list(range(6))
        and revealed[5]["labelled"]
        and not revealed[7]["labelled"]
    )


def test_the_sampler_draws_a_fixed_number_from_the_pool_of_the_epoch():
    ds = TrainingFrames(Split(), labelled=2, extra=np.zeros((4, 4, 6, 3), np.uint8))
    epoch = [0]
    frames = {0: "labelled", 1: "all"}
    sampler = ResumableSampler(
        ds, seed=3, pool=lambda: ds.pool(frames[epoch[0]]), samples=12, epoch=lambda: epoch[0]
    )
    first = list(sampler)
    assert len(sampler) == 12 and len(first) == 12 and set(first) == {0, 1}  # cycles the 2 labelled frames
    assert list(sampler) == first  # a pure function of (seed, epoch)
    epoch[0] = 1
    second = list(sampler)
    assert len(second) == 12 and set(second) <= set(range(10)) and len(set(second)) == 10  # one pass + 2
    sampler.resume_at = (1, 5)
    assert list(sampler) == second[5:]


# ----- the losses ------------------------------------------------------------------------------------------
class Teacher(torch.nn.Module):
    def forward(self, x):
        return torch.full_like(x[:, :1], 3.0)

    def features(self, x):
        return torch.ones(x.shape[0], 64, *x.shape[-2:])


def _module(regime: str, **kwargs):
    optim = {"lr": 1e-3, "weight_decay": 0.0, "lr_step_epochs": 1, "lr_gamma": 0.5}
    return REGIME_MODULES[regime](
        net=Student(),
        depth_loss=L2Loss(),
        optim=optim,
        metric_kwargs={"min_depth": 1e-3, "max_depth": 10.0},
        epochs=1,
        tensor_epochs=1 if REGIMES[regime].tensor_stage else 0,
        teacher=Teacher(),
        channels_last=False,
        **kwargs,
    )


def _unlabelled_batch(n: int = 2) -> dict:
    return {
        "image": torch.rand(n, 3, 16, 24),
        "depth": torch.zeros(n, 1, 16, 24),
        "valid": torch.zeros(n, 1, 16, 24, dtype=torch.bool),
        "index": torch.arange(n),
        "labelled": torch.zeros(n, dtype=torch.bool),
    }


def test_unlabelled_frames_reach_the_tensor_and_kd_losses_and_never_the_depth_loss():
    batch = _unlabelled_batch()
    r = _module("r")
    depth = r._depth_loss(batch)
    depth.backward()
    assert depth.item() == 0 and all(p.grad is None or not p.grad.any() for p in r.net.parameters())
    kd = _module("kd")
    teacher_part = kd._distil_loss(batch)
    assert teacher_part.item() > 0  # only the teacher's depth speaks for these frames
    teacher_part.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in kd.net.parameters())
    assert _module("t")._tensor_loss(batch).item() > 0
    assert [REGIMES[n].frames(s) for n in ("r", "t", "kd", "r_all") for s in REGIMES[n].stages] == [
        "labelled", "all", "labelled", "all", "all",
    ]  # fmt: skip


def test_scale_shift_alignment_fits_a_relative_teacher_to_the_student():
    pred = torch.rand(2, 1, 8, 8) * 5 + 0.5
    relative = (pred - 0.2) / 3.0  # an affine copy, in other units
    aligned = align_scale_shift(relative, pred)
    assert torch.allclose(aligned, pred, atol=1e-4)


# ----- compute matching, the pool teacher, end to end ------------------------------------------------------
def test_every_few_labels_student_takes_the_same_steps(tmp_path, data_dir):
    from cream.settings.composed import validate

    sweep = compose_cfg(["experiment=few_labels"], tmp_path, data_dir, hydra=True).hydra.sweeper.params.regime
    totals = {}
    for regime in sweep.split(","):
        cfg = validate(compose_cfg(["experiment=few_labels", f"regime={regime}"], tmp_path, data_dir))
        totals[regime] = (cfg.regime.epochs + cfg.regime.tensor_epochs) * cfg.steps_per_epoch
        assert cfg.dataset.batch_size == 12 and cfg.dataset.labelled_fraction == 0.05
    assert (
        set(totals) == {"r", "r_all", "kd", "t", "tr", "t_tr", "video", "video_given", "video_kd"}
        and len(set(totals.values())) == 1
    ), totals


@pytest.mark.slow
def test_students_train_the_pool_teacher_once_and_match_steps(tmp_path, data_dir):
    from cream.tasks.train import train

    results = {}
    epochs = {
        "kd": ["regime.epochs=2"],
        "r": ["regime.epochs=2"],
        "t": ["regime.tensor_epochs=1", "regime.epochs=1"],
    }
    for regime in ("kd", "t", "r"):
        cfg = compose_cfg([*FEW, f"regime={regime}", *epochs[regime]], tmp_path, data_dir)
        with open_dict(cfg):
            cfg.paths.output_dir = str(tmp_path / regime)
        results[regime] = train(cfg)
    kd, t, r = results["kd"], results["t"], results["r"]
    assert kd["teacher"]["trained_here_s"] > 0 and "trained_here_s" not in t["teacher"]  # trained once
    assert kd["teacher"]["sha256"] == t["teacher"]["sha256"]
    assert kd["frames"] == {"labelled": 6, "unlabelled": 18, "steps_per_epoch": 2}  # 1 of 4 scenes of 6
    assert kd["global_step"] == t["global_step"] == r["global_step"] == 4  # 2 epochs x 2 steps, any pool
    assert kd["distillation"]["align"] == "none"
    frames = (
        tmp_path / "robot"
    )  # a folder of frames of another size: resized, read by kd, cached with the rest
    frames.mkdir()
    for i in range(5):
        write_png(frames / f"{i}.png", np.full((60, 80, 3), 50 * i, np.uint8))
    cfg = compose_cfg(
        [*FEW, "regime=kd", "regime.epochs=2", f"dataset.unlabelled={frames}"], tmp_path, data_dir
    )
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "kd_frames")
    extra = train(cfg)
    assert extra["frames"]["unlabelled"] == 18 + 5 and extra["global_step"] == 4
    teacher_run = Path(kd["teacher"]["path"]).with_name(Path(kd["teacher"]["path"]).stem + "-run")
    teacher = json.loads((teacher_run / "metrics.json").read_text())
    assert teacher["regime"] == "teacher" and teacher["frames"]["labelled"] == 12  # its pool: 2 scenes of 6


@pytest.mark.slow
def test_kd_without_a_teacher_and_a_bad_unlabelled_path_are_one_line(tmp_path, data_dir):
    out = run_cli(["train.py", "debug=fast", "regime=kd"], tmp_path, data_dir)
    assert out.returncode == 2 and "python train.py regime=teacher" in out.stderr.strip().splitlines()[-1]
    out = run_cli(["train.py", "debug=fast", f"dataset.unlabelled={tmp_path}/none"], tmp_path, data_dir)
    assert out.returncode == 2 and f"dataset.unlabelled={tmp_path}/none does not exist" in out.stderr


# ----- statistics and the curve -----------------------------------------------------------------------------
def test_paired_statistics_against_a_hand_computed_case():
    d = paired(np.array([-0.05, -0.04, -0.06]), higher_is_better=False)
    half = 4.302653 * 0.01 / np.sqrt(3)  # t(0.975, 2) * sd / sqrt(n)
    assert (
        d.mean == pytest.approx(-0.05)
        and d.lo == pytest.approx(-0.05 - half)
        and d.hi == pytest.approx(-0.05 + half)
    )
    assert d.better == 3 and d.p == pytest.approx(0.25) and d.excludes_zero  # exact: 2 / 2**3
    assert wilcoxon_p(np.array([0.0, 0.0])) == 1.0
    assert wilcoxon_p(np.array([1.0, 2.0, 3.0, 4.0, 5.0])) == pytest.approx(0.0625)  # never below 2/2^5
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])


def _run(regime: str, seed: int, labelled: int, rel: float) -> Run:
    metrics = {k: rel for k in METRIC_KEYS}
    return Run(
        name=regime,
        regime=regime,
        metrics=metrics,
        protocol={},
        path=Path(f"{regime}-{seed}-{labelled}"),
        seed=seed,
        labelled=labelled,
    )


def test_label_efficiency_reads_off_the_labels_r_needs():
    base = [Point("r", 10, np.array([0.4])), Point("r", 100, np.array([0.2]))]
    m, how = labels_needed(base, 0.3)
    assert how == "at" and m == pytest.approx(np.sqrt(10 * 100))  # half-way in log frames
    assert labels_needed(base, 0.1) == (None, "more") and labels_needed(base, 0.5) == (10.0, "fewer")
    noisy = [
        Point("r", 10, np.array([0.4])),
        Point("r", 40, np.array([0.3])),
        Point("r", 100, np.array([0.35])),
    ]
    assert labels_needed(noisy, 0.33) == (pytest.approx(np.exp(np.log(10) + 0.7 * np.log(4))), "at")
    assert labels_needed(noisy, 0.29) == (None, "more")  # R's worse point at 100 never counts as better
    runs = [_run("r", s, n, rel) for s in (0, 1) for n, rel in ((10, 0.4), (40, 0.3))]
    runs += [_run("r_all", s, 100, 0.2) for s in (0, 1)] + [_run("kd", s, 10, 0.3) for s in (0, 1)]
    curves = points(runs)
    assert [p.labelled for p in curves["r"]] == [10, 40, 100]  # r_all is R's last point
    assert [p.labelled for p in curves["kd"]] == [10]


@pytest.mark.slow
def test_report_of_a_label_sweep_writes_the_curve_and_the_teacher_row(tmp_path, data_dir):
    from cream.io import atomic_torch_save

    teacher_run = tmp_path / "teacher-run"
    teacher_run.mkdir()
    file = tmp_path / "teacher.pt"
    atomic_torch_save({"format": "cream-teacher-v1", "info": {"run": str(teacher_run)}}, file)
    proto = {"dataset": "synthetic", "split": "test"}
    sweep = tmp_path / "sweep"

    def job(name, regime, seed, labelled, rel, **extra):
        test = {k: rel for k in METRIC_KEYS} | {f"delta{i}": 1 - rel for i in (1, 2, 3)}
        result = {"regime": regime, "seed": seed, "test": test, "protocol": proto, "global_step": 200}
        result |= {
            "frames": {"labelled": labelled, "unlabelled": 120 - labelled},
            "duration_s": 60.0,
            **extra,
        }
        folder = sweep / name if regime != "teacher" else teacher_run
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "metrics.json").write_text(json.dumps(result))

    job("t", "teacher", 0, 360, 0.15, duration_s=600.0, global_step=1200)
    teacher = {"teacher": {"path": str(file), "sha256": "x"}}
    n = 0
    for seed in range(3):
        for regime, labelled, rel in (
            ("r", 12, 0.40),
            ("r", 48, 0.30),
            ("r_all", 120, 0.22),
            ("kd", 12, 0.25),
        ):
            job(f"{n}_{regime}", regime, seed, labelled, rel + 0.01 * seed, **teacher)
            n += 1
    out = run_cli(["report.py", f"runs={sweep}", "wandb.enabled=false"], tmp_path, data_dir)
    assert out.returncode == 0, out.stderr
    report = next((tmp_path / "logs/report/runs").iterdir())
    md = (report / "report.md").read_text()
    assert (report / "curve.png").read_bytes()[:4] == b"\x89PNG"
    assert "| Teacher (baseline) | 1 |" in md  # found through the teacher file, trained once
    assert "Compute-matched: every student took 200 optimiser steps." in md
    assert "Teacher (teacher-run): 10.0 min, 1200 steps, trained once." in md
    assert "KD with 12 labelled frames (abs_rel 0.260) does what R does with about" in md
    table_rows = [line for line in md.splitlines() if line.startswith("| R | 3 |")]
    assert len(table_rows) == 1  # the table holds the 12-label students; 48 goes to the curve only
    summary = json.loads((report / "report.json").read_text())
    assert [p["labelled"] for p in summary["curve"]["r"]] == [12, 48, 120]


@pytest.mark.slow
def test_paired_students_start_from_the_same_weights(tmp_path, data_dir, monkeypatch):
    """Per seed, every regime's student starts from the same initialisation, whatever frames or teacher it
    reads (the solver aside: R, T and kd start its bias at the labelled median, TR and T+TR transplant)."""
    import hashlib

    import lightning as L

    from cream.settings.training import teacher_run_config, teacher_settings
    from cream.tasks.train import train
    from cream.transfer.teacher_supply import ensure_pool_teacher

    def train_pool(cfg):
        ensure_pool_teacher(teacher_settings(cfg), lambda run: train(teacher_run_config(cfg, run)))

    class Stop(Exception):
        pass

    seen = {}

    def fit(self, module, *args, **kwargs):
        state = module.net.state_dict()  # the solver aside: TR and T+TR replace it with the teacher's
        blob = b"".join(v.numpy().tobytes() for k, v in state.items() if not k.startswith("solver."))
        seen[module.regime] = hashlib.sha256(blob).hexdigest()
        raise Stop

    for regime in ("r", "kd", "t_tr"):
        cfg = compose_cfg([*FEW, f"regime={regime}"], tmp_path, data_dir)
        with open_dict(cfg):
            cfg.paths.output_dir = str(tmp_path / regime)
        if regime == "kd":  # the first that needs it trains the pool teacher, for real
            train_pool(cfg)
        monkeypatch.setattr(L.Trainer, "fit", fit)
        with pytest.raises(Stop):
            train(cfg)
        monkeypatch.undo()
    assert len(seen) == 3 and len(set(seen.values())) == 1, seen


def test_a_real_dataset_takes_unlabelled_frames_too(tmp_path):
    from helpers.data import datamodule, make_folder

    root = make_folder(tmp_path / "folder", per_split=4)
    frames = tmp_path / "video_frames"
    frames.mkdir()
    for i in range(3):
        write_png(frames / f"{i}.png", np.full((50, 70, 3), 60 * i, np.uint8))
    dm = datamodule("folder", root, "dataset.labelled_fraction=0.5", f"dataset.unlabelled={frames}")
    dm.setup()
    assert dm.frame_counts() == {"labelled": 2, "unlabelled": 2 + 3}
    train = dm.datasets["train"]
    sample = train[len(train) - 1]  # one of the folder's frames, at the training size, without depth
    assert sample["image"].shape[-2:] == (int(dm.cfg.height), int(dm.cfg.width)) and not sample["valid"].any()
    assert train[0]["labelled"] and train[0]["valid"].any()


@pytest.mark.slow
def test_without_fixed_steps_each_epoch_is_one_pass_over_its_stage_s_frames(tmp_path, data_dir):
    """steps_per_epoch=null: T's tensor epoch passes once over every frame, its depth epoch over the labelled
    ones (the loader is rebuilt each epoch, as the length changes)."""
    from cream.tasks.train import train

    args = [*FEW, "steps_per_epoch=null", "regime=t", "regime.tensor_epochs=1", "regime.epochs=1"]
    cfg = compose_cfg(args, tmp_path, data_dir)
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "t")
    result = train(cfg)
    assert result["frames"] == {"labelled": 6, "unlabelled": 18, "steps_per_epoch": None}
    assert result["global_step"] == 24 // 4 + 6 // 4  # batch 4, the last partial batch dropped


def test_video_only_students_are_compute_matched_and_the_video_ones_have_no_label(tmp_path, data_dir):
    from cream.settings.composed import validate

    sweep = compose_cfg(["experiment=video_only"], tmp_path, data_dir, hydra=True).hydra.sweeper.params.regime
    steps, fractions = {}, {}
    for regime in sweep.split(","):
        cfg = validate(compose_cfg(["experiment=video_only", f"regime={regime}"], tmp_path, data_dir))
        steps[regime] = (cfg.regime.epochs + cfg.regime.tensor_epochs) * cfg.steps_per_epoch
        fractions[regime] = cfg.dataset.labelled_fraction
    assert set(steps) == {"r", "video", "video_given", "video_kd"} and set(steps.values()) == {240}
    assert fractions == {"r": 0.05, "video": 0.0, "video_given": 0.0, "video_kd": 0.0}
    few = compose_cfg(["experiment=few_labels", "regime=kd"], tmp_path, data_dir)
    only = compose_cfg(["experiment=video_only", "regime=video_kd"], tmp_path, data_dir)
    assert only.teacher.checkpoint == few.teacher.checkpoint  # one world, one teacher


def test_no_labels_at_all_only_for_regimes_that_learn_without_them(tmp_path, data_dir):
    from cream.settings.composed import validate

    assert labelled_count(120, 0.0, 12) == 0 and labelled_count(120, 0.01, 12) == 12  # at least one scene
    validate(compose_cfg(["debug=fast", "regime=video", "dataset.labelled_fraction=0"], tmp_path, data_dir))
    for regime in ("r", "t", "tr", "t_tr"):
        cfg = compose_cfg(
            ["debug=fast", f"regime={regime}", "dataset.labelled_fraction=0"], tmp_path, data_dir
        )
        with pytest.raises(
            CreamError, match=rf"labelled_fraction=0 keeps no depth label, but regime={regime}'s"
        ):
            validate(cfg)
    cfg = compose_cfg(["debug=fast", "dataset.labelled_fraction=-0.1"], tmp_path, data_dir)
    with pytest.raises(CreamError, match=r"labelled_fraction must be"):
        validate(cfg)
