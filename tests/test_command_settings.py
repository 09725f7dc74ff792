"""The settings of prune.py, slam.py, predict.py, bench.py, export.py and report.py (cream.settings): each
composed config becomes frozen settings once; a bad key is one line naming it."""

from __future__ import annotations

import dataclasses

import pytest
from omegaconf import OmegaConf

from cream.data.synthetic import GAZES as synthetic_gazes
from cream.errors import CreamError
from cream.pose.sources import SOURCES as source_registry
from cream.runtime.backends import BACKENDS
from cream.settings.deploy import export_settings, models_of, predict_settings
from cream.settings.prune_keys import prune_settings
from cream.settings.report_keys import report_settings
from cream.settings.slam_keys import (
    GAZES,
    SOURCES,
    VocabularyParams,
    sequence_settings,
    slam_settings,
)
from cream.tasks.bench import settings_of
from helpers.config import compose_cfg


def frozen(obj) -> None:
    """No field of a settings object can be set (nor any nested settings object's)."""
    for field in dataclasses.fields(obj):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, field.name, None)
        value = getattr(obj, field.name)
        if dataclasses.is_dataclass(value):
            frozen(value)


# ----- prune.py ---------------------------------------------------------------------------------------------
def test_prune_settings_are_frozen_and_typed(tmp_path, data_dir):
    cfg = compose_cfg(["target_fps=30", "resolution=[48,64]", "prune.lr=1"], tmp_path, data_dir, name="prune")
    s = prune_settings(cfg, backends=tuple(BACKENDS))
    frozen(s)
    assert s.resolution == (48, 64) and s.goal_ms == pytest.approx(1000 / 30) and s.local
    assert s.search.lr == 1.0 and isinstance(s.search.lr, float) and s.search.val_images == 16
    assert s.config["loss"] == "depth"
    with pytest.raises(TypeError):
        s.config["loss"] = "tensor"  # the prune.* keys as given, read-only


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["backend=tensorrt", "target_fps=30"], "unknown backend 'tensorrt' (valid: cuda_fp16,"),
        (["target_fps=30", "target_ms=10"], "give exactly one of target_fps"),
        (["target_fps=30", "resolution=[50,64]"], "multiples of 8"),
        (["target_fps=30", "resolution=[48]"], "resolution must be [H, W] in pixels"),
        (["target_fps=30", "prune.loss=kl"], "unknown prune.loss 'kl' (valid: depth, tensor)"),
        (["target_fps=30", "prune.step_fraction=1"], "prune.step_fraction must be in (0, 1), got 1"),
        (["target_fps=30", "prune.granularity=0"], "prune.granularity must be at least 1 channel"),
        (["target_fps=30", "prune.table_points=1"], "prune.table_points must be at least 2"),
    ],
)
def test_bad_prune_settings_are_one_line(extra, needle, tmp_path, data_dir):
    with pytest.raises(CreamError) as err:
        prune_settings(compose_cfg(extra, tmp_path, data_dir, name="prune"), backends=tuple(BACKENDS))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_latency_table_needs_no_known_backend(tmp_path, data_dir):
    cfg = compose_cfg(
        ["target_ms=5", "backend=nope", "latency_table=t.csv"], tmp_path, data_dir, name="prune"
    )
    s = prune_settings(cfg, backends=tuple(BACKENDS))
    assert s.latency_table == "t.csv" and not s.local and s.goal_ms == 5.0


# ----- slam.py ----------------------------------------------------------------------------------------------
def test_slam_settings_are_frozen_and_typed(tmp_path, data_dir):
    cfg = compose_cfg(["slam.vocab.k=4", "odometry.max_depth=8"], tmp_path, data_dir, name="slam")
    s = slam_settings(cfg)
    frozen(s)
    assert s.vocab == VocabularyParams(k=4) and s.odometry.max_depth == 8.0 and s.odometry.max_speed is None
    assert s.sequence.source == "synthetic" and s.sequence.gaze == "objects" and s.sequence.frames == 60
    assert dict(s.orb) == dict.fromkeys(("features", "scale_factor", "levels", "ini_fast", "min_fast"))
    with pytest.raises(TypeError):
        s.orb["features"] = 500  # type: ignore[index]


def test_the_gazes_are_the_synthetic_world_s():
    assert GAZES == synthetic_gazes


def test_the_checked_sources_are_the_registry_s():
    """slam_keys sits below cream.pose, so it keeps the source names as a tuple: the registry's names."""
    assert set(SOURCES) == set(source_registry)


@pytest.mark.parametrize(
    "override, needle",
    [
        (
            "sequence.source=euroc",
            "unknown sequence.source 'euroc' (valid: bag, kitti_odometry, synthetic, tum)",
        ),
        ("sequence.frames=1", "sequence.frames must be an integer >= 2 (odometry needs two frames), got 1"),
        ("sequence.gaze=up", "unknown sequence.gaze 'up' (valid: sweep, objects)"),
    ],
)
def test_bad_slam_settings_are_one_line(override, needle, tmp_path, data_dir):
    with pytest.raises(CreamError) as err:
        slam_settings(compose_cfg([override], tmp_path, data_dir, name="slam"))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_tum_sequence_checks_its_depth_scale():
    node = {"source": "tum", "root": "/data", "name": "x", "depth_scale": -1, "max_dt": 0.02}
    with pytest.raises(CreamError, match=r"^sequence.depth_scale must be a number > 0, got -1"):
        sequence_settings(node)
    s = sequence_settings(node | {"depth_scale": 5000, "intrinsics": [1, 2, 3, 4]})
    assert s.depth_scale == 5000.0 and s.intrinsics == (1.0, 2.0, 3.0, 4.0) and s.limit is None


# ----- predict.py, bench.py, export.py ----------------------------------------------------------------------
def test_predict_settings_are_frozen_and_keep_each_default(tmp_path, data_dir):
    cfg = compose_cfg(["input=0", "video_fps=25", "max_frames=9"], tmp_path, data_dir, name="predict")
    s = predict_settings(cfg)
    frozen(s)
    assert s.input == "0" and s.video_fps == 25.0 and s.max_frames == 9 and s.depth_scale is None
    assert s.out == str(tmp_path / "run") and s.max_image_pixels == 50_000_000 and s.pixel_cap_given


@pytest.mark.parametrize(
    "override, needle",
    [
        ("depth_scale=0", "depth_scale must be a number > 0, got 0"),
        ("max_frames=1.5", "max_frames must be an integer >= 1, got 1.5"),
    ],
)
def test_bad_predict_settings_are_one_line(override, needle, tmp_path, data_dir):
    with pytest.raises(CreamError) as err:
        predict_settings(compose_cfg(["input=0", override], tmp_path, data_dir, name="predict"))
    assert str(err.value).startswith(needle) and "\n" not in str(err.value)


def test_bench_settings_are_frozen_and_name_the_sizes(tmp_path, data_dir):
    cfg = compose_cfg(
        ["ckpt=null", "resolutions=[[48,64]]", "models=[student]"], tmp_path, data_dir, name="bench"
    )
    s = settings_of(cfg)
    frozen(s)
    assert s.sizes == ((48, 64),) and s.models == ("student",) and s.out_key == "paths.log_dir"
    assert s.backends == tuple(cfg.backends) and s.config["ckpt"] is None
    with pytest.raises(TypeError):
        s.dataset["name"] = "nyu"  # type: ignore[index]


def test_bench_settings_check_the_names_they_are_given():
    cfg = OmegaConf.create({"models": ["student", "nope"]})
    with pytest.raises(CreamError, match=r"^unknown peer 'nope' in models \(valid: student, or a train.py"):
        models_of(cfg, peers=("student",))


def test_export_settings_are_frozen(tmp_path, data_dir):
    cfg = compose_cfg(["ckpt=null", "resolutions=[[48,64]]", "out_dir=x"], tmp_path, data_dir, name="export")
    s = export_settings(cfg)
    frozen(s)
    assert s.resolutions == ((48, 64),) and (s.out, s.out_key) == ("x", "out_dir") and s.opset is None


# ----- report.py --------------------------------------------------------------------------------------------
def test_report_settings_are_frozen(tmp_path, data_dir):
    cfg = compose_cfg(["runs=a", "title=T"], tmp_path, data_dir, name="report")
    s = report_settings(cfg)
    frozen(s)
    assert s.runs == ("a",) and s.title == "T" and not s.allow_mixed and s.wandb.group is None
    assert s.wandb.init_timeout == 30 and s.wandb.project == "cream"
    many = report_settings(compose_cfg(["runs=[a,b]", "wandb.group=g"], tmp_path, data_dir, name="report"))
    assert many.runs == ("a", "b") and many.wandb.group == "g"


def test_settings_and_the_slam_job_take_keywords_only(tmp_path, data_dir):
    from pathlib import Path

    from cream.pose.slam_backends import BACKENDS as SLAM_BACKENDS
    from cream.pose.slam_backends import SlamJob

    s = slam_settings(compose_cfg([], tmp_path, data_dir, name="slam"))
    backend = SLAM_BACKENDS["odometry"]
    with pytest.raises(TypeError):
        SlamJob(s, Path("out"), backend, "line", 10.0)  # type: ignore[misc]
    job = SlamJob(settings=s, out=Path("out"), backend=backend, line="line", max_depth=10.0)
    frozen(job)
    assert job.vocabulary is None
    with pytest.raises(TypeError):
        VocabularyParams(10)  # type: ignore[misc]
