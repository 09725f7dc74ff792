"""The settings of prune.py, slam.py, predict.py, bench.py, export.py and report.py (cream.settings): each
composed config becomes frozen settings once; a bad key is one line naming it."""

from __future__ import annotations

import dataclasses

import pytest

from cream.errors import CreamError
from cream.runtime.backends import BACKENDS
from cream.settings.prune_keys import prune_settings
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
        (["backend=tensorrt", "target_fps=30"], "unknown backend 'tensorrt' (valid: torch_fp32"),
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
