"""The settings layer: the composed config turned once into frozen settings, never changed in place, and the
objects below the tasks built with their settings in their constructors."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import pytest
from omegaconf import OmegaConf

from cream.data import build_datamodule
from cream.regime_table import REGIMES, EpochFrames
from cream.regimes.factory import build_module
from cream.settings.composed import validate_dataset
from cream.settings.nodes import FrozenNode, frozen, to_dict
from cream.settings.training import TeacherRun, teacher_run_config, teacher_settings, train_settings


def test_a_frozen_node_reads_like_the_node_and_cannot_be_changed():
    node = frozen(OmegaConf.create({"a": 1, "b": {"c": [1, 2]}, "d": "${a}"}))
    assert node.a == node["a"] == node.get("a") == 1 and node.d == 1  # interpolations resolved
    assert node.b.c == [1, 2] and isinstance(node.b, FrozenNode) and node.get("x") is None
    with pytest.raises(AttributeError, match="read-only"):
        node.a = 2
    with pytest.raises(TypeError):
        node["a"] = 2  # type: ignore[index]
    assert to_dict(node) == {"a": 1, "b": {"c": [1, 2]}, "d": 1}
    assert to_dict(pickle.loads(pickle.dumps(node))) == to_dict(node)  # DDP spawn pickles the DataModule


def test_typing_the_dataset_leaves_the_config_as_composed(make_cfg):
    cfg = make_cfg(["debug=fast"])
    before = copy.deepcopy(OmegaConf.to_container(cfg))
    dataset = validate_dataset(cfg)
    assert dataset.name == cfg.dataset.name and OmegaConf.to_container(cfg) == before
    assert dataset is not cfg.dataset


def test_train_settings_change_nothing_in_the_config(make_cfg):
    cfg = make_cfg(["debug=fast", "trainer.precision=auto"])
    before = copy.deepcopy(OmegaConf.to_container(cfg))
    s = train_settings(cfg)
    assert OmegaConf.to_container(cfg) == before  # precision stays auto there; no node typed in place
    assert s.trainer["precision"] == s.precision["trainer"] != "auto"
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 1  # type: ignore[misc]
    assert s.key == {
        "experiment": cfg.experiment_name,
        "dataset": "synthetic",
        "regime": "r",
        "network": cfg.model.name,
        "seed": int(cfg.seed),
    }


@pytest.mark.parametrize("regime", sorted(REGIMES))
def test_the_epoch_frames_are_the_module_s(regime, make_cfg):
    epochs = ["regime.tensor_epochs=2"] if REGIMES[regime].tensor_stage else []
    s = train_settings(make_cfg(["debug=fast", f"regime={regime}", "regime.epochs=3", *epochs]))
    module = build_module(s, metric_kwargs={}, teacher=None)
    assert module.epoch_frames == s.epoch_frames == EpochFrames(regime, 3, 2 if epochs else 0)
    assert [module.frames_for(e) for e in range(7)] == [s.epoch_frames(e) for e in range(7)]
    assert module.stages() == s.epoch_frames.stages()


def test_the_datamodule_gets_its_run_settings_when_built(make_cfg):
    s = train_settings(make_cfg(["debug=fast", "regime=r_all", "steps_per_epoch=3"]))
    dm = build_datamodule(
        s.dataset,
        seed=s.seed,
        frames_for=s.epoch_frames,
        reveal_labels=s.spec.all_labels,
        steps_per_epoch=s.steps_per_epoch,
    )
    assert (dm.seed, dm.frames_for, dm.reveal_labels, dm.steps_per_epoch) == (s.seed, s.epoch_frames, True, 3)
    assert dm.cfg is s.dataset and isinstance(dm.cfg, FrozenNode)


def test_a_teacher_s_run_is_a_new_config(make_cfg):
    cfg = make_cfg(["experiment=few_labels", "regime=kd"])
    before = copy.deepcopy(OmegaConf.to_container(cfg))
    run = TeacherRun(
        regime={"name": "teacher", "epochs": 2, "tensor_epochs": 0, "tensor_loss_weight": 1.0, "stage1": {}},
        output_dir="/tmp/elsewhere",
        dataset={"limit": {"train": 4}},
        top={"seed": 7},
    )
    t = teacher_run_config(cfg, run)
    assert OmegaConf.to_container(cfg) == before  # the student's config is not changed
    assert (t.regime.name, t.seed, t.paths.output_dir, t.resume) == ("teacher", 7, "/tmp/elsewhere", None)
    assert t.dataset.limit.train == 4 and t.dataset.name == cfg.dataset.name
    assert teacher_settings(cfg).pool is not None and teacher_settings(t).regime == "teacher"
