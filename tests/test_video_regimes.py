"""The video regimes (video, video_kd): windows of ordered frames that never span two scenes, mirrored windows
that keep the pose convention, the auto-mask warning, regime.video.* refused in one line, and tiny runs end to
end whose checkpoint is a plain student."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from cream.data.synthetic import SyntheticDepthDataset, WorldSpec, render_scene
from cream.data.unlabelled import TrainingFrames
from cream.data.windows import VideoFrames, windows
from cream.errors import CreamError
from cream.losses import L2Loss
from cream.metrics import METRIC_KEYS
from cream.models import Student
from cream.regimes import REGIME_MODULES, REGIMES
from cream.settings.video_keys import VideoSettings
from cream.video.geometry import relative_pose, warp
from cream.video.photometric import photometric_error
from helpers.cli import run_cli
from helpers.config import compose_cfg, composition_message

TINY = ["debug=fast", "dataset.labelled_fraction=0.5", "steps_per_epoch=2", "regime.epochs=2"]
FEW = ["experiment=few_labels", "debug=fast", "dataset.scenes.pool=2", "dataset.scenes.train=4"]
FEW += ["dataset.labelled_fraction=0.25", "steps_per_epoch=2", "teacher.pool.epochs=1"]


# ----- windows ---------------------------------------------------------------------------------------------
def test_a_window_never_spans_two_scenes():
    scenes = np.array([0, 0, 0, 1, 1, 1, 1])
    assert windows(scenes, (-1, 1)).tolist() == [False, True, False, False, True, True, False]
    assert windows(scenes, (2,)).tolist() == [True, False, False, True, True, False, False]
    assert windows(scenes, (-3, 3)).tolist() == [False] * 7  # longer than any scene


def _world(n_scenes: int = 2, frames: int = 4, hflip: bool = True) -> SyntheticDepthDataset:
    spec = WorldSpec(height=24, width=32, frames_per_scene=frames, fps=4.0)
    parts = [render_scene(spec, "train", i) for i in range(n_scenes)]
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in ("rgb", "depth", "poses")}
    arrays |= {"K": parts[0]["K"], "scene_id": np.repeat(np.arange(n_scenes), frames)}
    return SyntheticDepthDataset(arrays, hflip=hflip, seed=0)


def test_the_pool_holds_only_whole_windows_and_a_mirrored_window_keeps_the_pose_convention():
    split = _world()
    frames = VideoFrames(TrainingFrames(split, labelled=4, extra=None), offsets=(-1, 1))
    assert frames.pool("windows") == [1, 2, 5, 6] and frames.n_windows == 4
    assert frames.pool("labelled") == [0, 1, 2, 3]  # the labelled scene (the solver's median depth)
    flips = {split.flipped(i) for i in frames.pool("windows")}
    assert flips == {True, False}, "seed 0 gives mirrored and plain targets"
    for i in frames.pool("windows"):
        s = frames[i]
        assert s["sources"].shape == (2, 3, 24, 32) and s["window"]
        assert torch.equal(s["image"], split[i]["image"])  # the target as every other regime sees it
        assert torch.equal(s["sources"][1], split.frame(i + 1, split.flipped(i))["image"])
        # the ground-truth depth and the window's poses warp each source onto the target, mirrored or not
        T = relative_pose(s["T_wc"][None, None].double(), s["T_wc_sources"][None].double()).float()[0]
        depth = split.frame(i, split.flipped(i))["depth"][None].expand(2, 1, 24, 32)
        warped, valid = warp(s["sources"], depth, T, s["K"][None].expand(2, 3, 3))
        err = photometric_error(warped, s["image"][None].expand(2, 3, 24, 32))
        wrong = photometric_error(s["sources"], s["image"][None].expand(2, 3, 24, 32))
        assert err[valid].mean() < 0.6 * wrong.mean(), (i, split.flipped(i))


# ----- the module: the static pair, compute ----------------------------------------------------------------
def _module(poses: str = "given", regime: str = "video"):
    video = VideoSettings(offsets=(-1, 1), smoothness=1e-3, poses=poses, teacher_weight=0.1)
    net = Student()
    with torch.no_grad():
        net.solver.bias.fill_(3.0)  # as train.py starts it, at a median depth (metres)
    return REGIME_MODULES[regime](
        net=net,
        depth_loss=L2Loss(),
        optim={"lr": 1e-3, "weight_decay": 0.0, "lr_step_epochs": 10, "lr_gamma": 1.0},
        metric_kwargs={"min_depth": 1e-3, "max_depth": 10.0},
        epochs=1,
        channels_last=False,
        video=video,
    )


def _static_batch(n: int = 2) -> dict:
    image = torch.rand(n, 3, 16, 24)
    eye = torch.eye(4).expand(n, 4, 4)
    K = torch.tensor([[20.0, 0, 11.5], [0, 20.0, 7.5], [0, 0, 1]]).expand(n, 3, 3)
    return {
        "image": image,
        "sources": image[:, None].expand(n, 2, 3, 16, 24).clone(),
        "depth": torch.zeros(n, 1, 16, 24),
        "valid": torch.zeros(n, 1, 16, 24, dtype=torch.bool),
        "K": K,
        "T_wc": eye,
        "T_wc_sources": eye[:, None].expand(n, 2, 4, 4),
        "index": torch.arange(n),
    }


def test_a_static_pair_is_auto_masked_and_said_once(caplog, monkeypatch):
    module = _module()
    monkeypatch.setattr(module, "log", lambda *a, **k: None)  # no trainer to log to
    with caplog.at_level(logging.WARNING, logger="cream.regimes.video_module"):
        for _ in range(2):  # two epochs, one warning
            loss = module.stage_loss("video", _static_batch())
            assert torch.isfinite(loss)
            module.on_train_epoch_end()
    said = [m for m in caplog.messages if "auto-masked" in m]
    assert len(said) == 1 and "100% of the target pixels" in said[0], said
    assert module.automask_history == [1.0, 1.0]


def test_the_pose_network_trains_with_the_student_and_stays_out_of_it():
    module = _module(poses="net")
    opt = module.configure_optimizers()["optimizer"]
    trained = {id(p) for g in opt.param_groups for p in g["params"]}
    assert all(id(p) in trained for p in module.pose_net.parameters())
    assert all(id(p) in trained for p in module.net.parameters())
    assert not any(k.startswith("pose_net.") for k in module.net.state_dict())
    assert _module(poses="given").pose_net is None
    assert REGIMES["video"].frames("video") == "windows" and REGIMES["video_kd"].needs_teacher
    assert not REGIMES["video"].needs_teacher


# ----- bad input --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "overrides, match",
    [
        (["regime.video.offsets=[0]"], r"regime.video.offsets must be a non-empty list of distinct non-zero"),
        (["regime.video.offsets=[]"], r"regime.video.offsets must be a non-empty list"),
        (["regime.video.poses=foo"], r"regime.video.poses must be net .* or given .*, got 'foo'"),
        (["regime.video.smoothness=-1"], r"regime.video.smoothness must be"),
        (["dataset=nyu"], r"regime=video learns from ordered frames .* dataset 'nyu' does not have"),
        (["regime.video.offsets=[-4,4]"], r"need windows of 9 frames, but .* dataset.frames_per_scene=6"),
        (
            ["regime=video_given", "regime.video.poses=net"],
            r"regime=video_given fixes regime.video.poses=given, got 'net': .* choose regime=video",
        ),
    ],
    ids=["zero", "empty", "poses", "smoothness", "nyu", "longer-than-a-scene", "given-fixed"],
)
def test_bad_video_keys_are_one_line(tmp_path, data_dir, overrides, match):
    from cream.settings.composed import validate

    cfg = compose_cfg(["debug=fast", "regime=video", *overrides], tmp_path, data_dir)
    with pytest.raises(CreamError, match=match) as err:
        validate(cfg)
    assert "\n" not in str(err.value)


def test_offsets_that_are_not_integers_are_refused_while_composing():
    line = composition_message(["regime=video", "regime.video.offsets=[a]"])
    assert line.startswith("regime.video.offsets[0]:") and "\n" not in line


# ----- end to end -------------------------------------------------------------------------------------------
def _train(overrides: list[str], root: Path, data_dir: Path, out: str) -> dict:
    from cream.tasks.train import train

    cfg = compose_cfg(overrides, root, data_dir)
    with open_dict(cfg):
        cfg.paths.output_dir = str(root / out)
    return train(cfg)


@pytest.mark.slow
def test_video_trains_end_to_end_and_its_checkpoint_is_a_plain_student(tmp_path, data_dir):
    from cream.runtime.checkpoint import load_trained

    r = _train([*TINY, "regime=r"], tmp_path, data_dir, "r")
    video = _train([*TINY, "regime=video"], tmp_path, data_dir, "video")
    given = _train([*TINY, "regime=video_given"], tmp_path, data_dir, "given")  # regime.video.poses=given
    assert video["global_step"] == given["global_step"] == r["global_step"] == 4  # compute-matched
    assert video["constant_baseline"]["depth_m"] == r["constant_baseline"]["depth_m"]  # one solver start
    assert video["frames"] == {"labelled": 6, "unlabelled": 6, "windows": 8, "steps_per_epoch": 2}
    assert video["scale_source"] == ["labels"] and given["scale_source"] == ["labels", "given_poses"]
    assert set(r["test_median_scaled"]) == set(r["test"]) and "scale_source" not in r  # every regime
    for run in (video, given):
        assert set(run["test_median_scaled"]) == set(run["test"]) and run["test_median_scaled"] != run["test"]
        assert len(run["video"]["automask_share"]) == 2
    assert video["video"]["pose_network"] and given["video"]["pose_network"] is None
    ckpt = next((tmp_path / "video" / "checkpoints").glob("best-*.ckpt"))
    assert any(k.startswith("pose_net.") for k in torch.load(ckpt, weights_only=True)["state_dict"])
    trained = load_trained(ckpt)
    assert trained.regime == "video" and type(trained.net) is Student
    proc = run_cli(["eval.py", f"ckpt={ckpt}", f"paths.output_dir={tmp_path / 'eval'}"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    scored = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert scored["regime"] == "video" and scored["abs_rel"] == pytest.approx(video["test"]["abs_rel"], 1e-4)
    assert scored["median_scaled"]["abs_rel"] == pytest.approx(video["test_median_scaled"]["abs_rel"], 1e-4)
    proc = run_cli(["train.py", "debug=fast", "regime=r", "regime.video.offsets=[1]"], tmp_path, data_dir)
    assert proc.returncode == 2 and "regime.video.* is set by the video regimes alone" in proc.stderr


@pytest.mark.slow
def test_a_video_student_exports_benches_prunes_and_drives_slam_like_any(tmp_path, data_dir):
    from cream.runtime.checkpoint import load_trained
    from cream.tasks.prune import prune
    from helpers.tables import linear_table

    _train([*TINY, "regime=video"], tmp_path, data_dir, "video")
    ckpt = next((tmp_path / "video" / "checkpoints").glob("best-*.ckpt"))
    proc = run_cli(["export.py", f"ckpt={ckpt}", "resolutions=[[48,64]]"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    side = json.loads(next((tmp_path / "logs" / "export").rglob("student_64x48.json")).read_text())
    assert side["regime"] == "video" and side["ort_parity_max_abs_diff_m"] < side["ort_parity_tol_m"]
    bench = ["bench.py", f"ckpt={ckpt}", "backends=[torch_fp32,ort_fp32]", "resolutions=[[48,64]]", "runs=2"]
    for cmd in (bench + ["warmup=1", "accuracy=false"], ["slam.py", f"ckpt={ckpt}", "sequence.frames=8"]):
        proc = run_cli(cmd, tmp_path, data_dir)
        assert proc.returncode == 0, proc.stderr[-2000:]
    overrides = [f"ckpt={ckpt}", "resolution=[48,64]", "prune.proposal_steps=1", "prune.finetune_steps=2",
                 "prune.final_steps=2", "prune.val_images=2", "prune.step_fraction=0.05",
                 f"latency_table={linear_table(tmp_path / 't.csv')}", "target_ms=1.9"]  # fmt: skip
    cfg = compose_cfg(overrides, tmp_path, data_dir, name="prune")
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "prune_run")
    assert prune(cfg)["status"] == "target met"
    pruned = load_trained(tmp_path / "prune_run" / "pruned.ckpt")
    assert type(pruned.net) is Student and not any(k.startswith("pose_net.") for k in pruned.net.state_dict())


@pytest.mark.slow
def test_video_kd_reads_kd_s_teacher_and_matches_its_steps(tmp_path, data_dir):
    kd = _train([*FEW, "regime=kd", "regime.epochs=2"], tmp_path, data_dir, "kd")
    vkd = _train([*FEW, "regime=video_kd", "regime.epochs=2"], tmp_path, data_dir, "video_kd")
    assert vkd["global_step"] == kd["global_step"] == 4
    assert vkd["teacher"]["sha256"] == kd["teacher"]["sha256"]  # the one pool teacher (and its cache)
    assert vkd["scale_source"] == ["labels", "teacher"] and vkd["video"]["teacher_weight"] == 0.1
    assert vkd["frames"]["windows"] == 16  # 4 scenes of 6 frames, 4 whole windows each
    assert set(vkd["test_median_scaled"]) == set(METRIC_KEYS)
    # T's tensor stage, then video_kd: the same teacher, the same 4 steps (1 + 1 epochs of 2)
    t_vkd = _train(
        [*FEW, "regime=t_video_kd", "regime.tensor_epochs=1", "regime.epochs=1"], tmp_path, data_dir, "tv"
    )
    assert t_vkd["global_step"] == 4 and t_vkd["teacher"]["sha256"] == kd["teacher"]["sha256"]
    assert [stage for stage, _ in t_vkd["stages"]] == ["tensor", "video_kd"]
    assert t_vkd["scale_source"] == ["labels", "teacher"] and t_vkd["video"]["teacher_weight"] == 0.1
    assert len(t_vkd["video"]["automask_share"]) == 1 and set(t_vkd["test_median_scaled"]) == set(METRIC_KEYS)


# ----- TUM RGB-D sequences ---------------------------------------------------------------------------------
def test_tum_sequences_give_windows_with_their_groundtruth_poses(tmp_path):
    from cream.video.given_poses import tum_T_wc
    from helpers.data import datamodule, make_tum, tum_sequences

    seq = make_tum(tmp_path / "tum", frames=6, size=(48, 64))  # frame 2 has no depth: 5 paired frames
    make_tum(tmp_path / "tum", name="rgbd_dataset_freiburg2_b", frames=3, size=(48, 64))
    args = ["dataset/augment=none", "dataset.height=48", "dataset.width=64"]
    args += ["dataset.sequences.train=[rgbd_dataset_freiburg1_xyz,rgbd_dataset_freiburg2_b]"]
    dm = datamodule("tum", tmp_path / "tum", *tum_sequences()[1:], *args)
    dm.setup()
    split = dm.datasets["train"]
    frames = VideoFrames(
        TrainingFrames(split, labelled=len(split), extra=None), offsets=(-1, 1), given_poses=True
    )
    # sequence 1: records 0-4 (frames 0, 1, 3, 4, 5); sequence 2: records 5-6 (its frame 2 unpaired)
    assert len(split) == 7 and frames.pool("windows") == [1, 2, 3]
    s = frames[2]
    assert s["sources"].shape == (2, 3, 48, 64) and torch.equal(s["sources"][0], split[1]["image"])
    times, T_wc = tum_T_wc(seq / "groundtruth.txt")
    t = split.records[2].meta["t"]
    near = int(np.argmin(np.abs(times - t)))  # 120 Hz ground truth: within 5 ms of the frame
    assert np.allclose(s["T_wc"].numpy()[:3, 3], T_wc[near][:3, 3], atol=0.01)


def test_tum_windows_share_one_draw_of_the_augmentation(tmp_path, data_dir):
    from cream.data.transforms import Frame
    from cream.settings.composed import validate
    from helpers.data import datamodule, make_tum, tum_sequences

    validate(
        compose_cfg(["debug=fast", "regime=video", "dataset=tum"], tmp_path, data_dir)
    )  # augmented: fine
    make_tum(tmp_path / "tum", frames=6, size=(48, 64))
    seq = ["dataset.sequences.train=[rgbd_dataset_freiburg1_xyz]", "dataset.height=32", "dataset.width=48"]
    dm = datamodule("tum", tmp_path / "tum", *tum_sequences()[1:], *seq)
    dm.setup()
    split = dm.datasets["train"]
    assert split.train and split.spec.rotate_deg > 0 and split.spec.brightness > 0
    one = split.source.load(split.records[0])  # every record the same frame: one view gives equal images
    split.source.load = lambda record: Frame(
        one.rgb.copy(), one.depth.copy(), one.K.copy(), pose=one.pose.copy()
    )
    frames = VideoFrames(TrainingFrames(split, labelled=2, extra=None), offsets=(-1, 1), given_poses=True)
    seen = [frames[2] for _ in range(4)]
    for s in seen:
        assert torch.equal(s["sources"][0], s["image"]) and torch.equal(s["sources"][1], s["image"])
        assert torch.equal(s["T_wc_sources"], s["T_wc"].expand(2, 4, 4)) and torch.isfinite(s["T_wc"]).all()
        assert s["depth"].abs().sum() == 0  # record 2 is past the 2 labelled ones
    assert any(not torch.equal(seen[0]["image"], s["image"]) for s in seen[1:])  # a new draw every time
    assert any(not torch.equal(seen[0]["T_wc"], s["T_wc"]) for s in seen[1:])  # the roll and flip move it


def test_a_window_without_poses_is_one_line():
    split = _world(hflip=False)
    split.poses[5] = np.nan
    with pytest.raises(CreamError, match=r"poses=given needs the camera pose .* 2 window\(s\)"):
        VideoFrames(TrainingFrames(split, labelled=8, extra=None), offsets=(-1, 1), given_poses=True)


# ----- a user's video: dataset.unlabelled with its camera ---------------------------------------------------
def _robot_frames(folder: Path, n: int = 5) -> Path:
    from helpers.data import write_png

    folder.mkdir()
    for i in range(n):
        write_png(folder / f"{i:02d}.png", np.full((96, 128, 3), 40 * i, np.uint8))
    return folder


def test_a_user_video_is_one_more_sequence_with_its_camera_scaled(tmp_path):
    from cream.data import build_datamodule
    from helpers.data import dataset_cfg

    folder = _robot_frames(tmp_path / "robot")
    args = ["dataset.scenes={train: 1, val: 1, test: 1}", "dataset.frames_per_scene=4", "dataset.height=48"]
    args += [
        "dataset.width=64",
        f"dataset.unlabelled={folder}",
        "dataset.unlabelled_intrinsics=[100,90,63.5,47.5]",
    ]
    dm = build_datamodule(dataset_cfg("synthetic", tmp_path / "world", *args), windows=(-1, 1))
    dm.prepare_data()
    dm.setup()
    train = dm.datasets["train"]
    assert train.pool("windows") == [1, 2, 5, 6, 7]  # never across the two sequences
    assert train.pool("labelled") == [0, 1, 2, 3]
    s = train[6]
    assert torch.allclose(
        s["K"], torch.tensor([[50.0, 0, 31.5], [0, 45.0, 23.5], [0, 0, 1]])
    )  # file's px / 2
    assert torch.equal(s["sources"][0], train[5]["image"]) and torch.equal(s["sources"][1], train[7]["image"])
    assert dm.frame_counts() == {"labelled": 4, "unlabelled": 5, "windows": 5}
    with pytest.raises(CreamError, match=r"poses=given needs the camera pose .* 3 window\(s\)"):
        VideoFrames(TrainingFrames(train.split, labelled=4, extra=train.extra), offsets=(-1, 1),
                    given_poses=True, extra_K=np.eye(3))  # fmt: skip


def test_a_user_video_without_its_camera_or_with_one_outside_it_is_one_line(tmp_path, data_dir):
    from cream.data.unlabelled import unlabelled_K
    from cream.settings.composed import validate

    folder = _robot_frames(tmp_path / "robot")
    cfg = compose_cfg(["debug=fast", "regime=video", f"dataset.unlabelled={folder}"], tmp_path, data_dir)
    with pytest.raises(
        CreamError, match=r"needs its camera: set dataset.unlabelled_intrinsics=\[fx,fy,cx,cy\]"
    ):
        validate(cfg)
    with pytest.raises(CreamError, match=r"principal point lies outside the 128x96 frames"):
        unlabelled_K(folder, [100, 100, 500, 47.5], 48, 64)
