"""Every option of every config group composes; typos in the risky groups fail with the valid choices."""

from __future__ import annotations

import pytest
from omegaconf import open_dict

from cream import CONF_DIR
from cream.errors import CreamError
from cream.settings.composed import validate
from helpers.config import compose_cfg, composition_message, group_options

GROUPS = [
    "dataset",
    "model",
    "teacher",
    "regime",
    "loss",
    "optim",
    "trainer",
    "logger",
    "callbacks",
    "experiment",
    "debug",
]


@pytest.mark.slow  # sweeps every shipped option or composes many configs
@pytest.mark.parametrize("group", GROUPS)
def test_every_option_composes(group, make_cfg):
    options = group_options(group)
    assert options, f"conf/{group} is empty"
    for option in options:
        extra = ["regime.tensor_epochs=1"] if group == "regime" and option in ("t", "t_tr") else []
        cfg = make_cfg([f"{group}={option}", *extra])
        validate(cfg)


@pytest.mark.slow  # an exhaustive sweep (datasets x commands): the full suite runs it
@pytest.mark.parametrize("command", ["check_data", "eval", "export", "bench"])
@pytest.mark.parametrize("dataset", sorted(group_options("dataset")))
def test_every_dataset_composes_in_every_command_without_an_optim_group(command, dataset, tmp_path, data_dir):
    cfg = compose_cfg([f"dataset={dataset}"], tmp_path, data_dir, name=command)
    assert cfg.dataset.name == dataset and "optim" not in cfg


def test_a_dataset_recipe_goes_over_the_optim_group_and_the_command_line_wins(make_cfg):
    assert make_cfg(["optim=adam"]).optim.lr == 1e-3  # conf/optim_dataset/synthetic.yaml
    assert make_cfg(["optim.lr=1e-4"]).optim.lr == 1e-4
    assert make_cfg(["dataset=kitti"]).optim.lr == 1e-4  # no recipe of its own: the paper's
    assert make_cfg(["experiment=ablation_paper"]).optim.lr == 1e-4  # an experiment goes over both


def test_defaults_are_the_main_job(make_cfg):
    cfg = validate(make_cfg([]))
    assert cfg.regime.name == "r" and cfg.dataset.name == "synthetic" and cfg.model.arch == "student"
    assert cfg.trainer.precision == "auto" and cfg.channels_last  # bf16-mixed where native (cream.device)
    assert cfg.logger.wandb.offline is True
    assert cfg.loss.name == "l2" and cfg.optim.lr == 1e-3 and cfg.optim.lr_gamma == 0.5  # synthetic recipe
    d = cfg.dataset  # the main job's recipe, sized for 5 minutes on a 2-core AVX2 CPU (issue 28)
    assert (d.height, d.width, d.batch_size, cfg.regime.epochs, cfg.optim.lr_step_epochs) == (72, 96, 6, 3, 1)
    for experiment in ("ablation", "ablation_slurm", "ablation_paper"):  # Table II keeps its own recipe
        ab = make_cfg([f"experiment={experiment}"])
        assert (ab.dataset.height, ab.dataset.width, ab.dataset.batch_size, ab.optim.lr_step_epochs) == (
            120, 160, 12, 2,
        )  # fmt: skip
    assert make_cfg(["experiment=ablation", "dataset=nyu"]).dataset.height == 240  # only the synthetic world
    paper = make_cfg(["dataset=nyu"])  # what the real datasets use: Adam 1e-4, halved every 2 epochs
    assert paper.optim.lr == 1e-4 and paper.optim.lr_step_epochs == 2 and paper.dataset.batch_size == 12


def test_wandb_tags_group_and_job_type(make_cfg):
    cfg = make_cfg(["experiment=ablation", "regime=tr"])
    assert cfg.logger.wandb.group == "ablation"
    assert cfg.logger.wandb.job_type == "tr"


def test_default_teacher_location_per_dataset_experiment_and_seed(make_cfg, tmp_path):
    cfg = make_cfg(["teacher=resnet50"])
    assert cfg.teacher.checkpoint == f"{tmp_path}/logs/teachers/synthetic/default/resnet50-seed42.pt"
    cfg = make_cfg(["experiment=ablation", "seed=3"])  # outside a multirun: the 'single' sweep key
    assert cfg.teacher.checkpoint == f"{tmp_path}/logs/teachers/synthetic/ablation/single/small-seed3.pt"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (
            ["regime=trr"],
            "unknown regime 'trr' (valid: kd, r, r_all, t, t_tr, t_video_kd, teacher, teacher_head, tr, "
            "video, video_given, video_kd)",
        ),
        (["dataset=nyuu"], "unknown dataset 'nyuu' (valid: "),
        (["loss=l3"], "unknown loss 'l3' (valid: berhu, l1, l2, silog)"),
        (["regime.epohcs=3"], "unknown key 'regime.epohcs' (valid regime keys: name, epochs"),
        (["dataset.hieght=3"], "unknown key 'dataset.hieght' (valid dataset keys: name, root"),
        (["dataset=nyu", "dataset.layuot=sync"], "unknown key 'dataset.layuot' (valid dataset keys: name, "),
        (["regime=t", "regime.stage1.rl=1"], "unknown key 'regime.stage1.rl' (valid regime.stage1 keys: lr"),
        (["regime.epochs=abc"], "regime.epochs: Value 'abc' of type 'str' could not be converted to Integer"),
        (["hardware.opsett=13"], "unknown key 'hardware.opsett' (valid hardware keys: name, kind"),
        (["optim.lrr=1"], "unknown key 'optim.lrr': optim has no such key"),
    ],
)
def test_bad_overrides_name_the_valid_choices(argv, needle):
    """Hydra refuses them while composing, against the ConfigStore schemas; cream makes it one line."""
    assert needle in composition_message(argv)


@pytest.mark.slow  # sweeps every shipped option or composes many configs
def test_good_overrides_pass(make_cfg):
    for regime in ("teacher", "r", "t", "tr", "t_tr"):
        validate(make_cfg([f"regime={regime}", "regime.epochs=2", "dataset.height=64", "seed=1"]))
    validate(make_cfg(["regime=t_tr", "regime.stage1.lr=1e-3", "regime.stage2.lr=1e-4"]))


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        (["regime=t", "regime.tensor_epochs=0"], "regime t needs regime.tensor_epochs > 0"),
        (["regime=t_tr", "regime.tensor_epochs=0"], "regime t_tr needs regime.tensor_epochs > 0"),
        (["regime=t_tr", "regime.epochs=0"], "regime t_tr needs regime.epochs > 0 (its depth stage"),
        (["regime=r", "regime.stage2.lr=0.1"], "regime r has one stage: regime.stage2.* applies to t"),
        (["regime=t", "regime.stage2.lr=-1"], "regime.stage2.lr must be a number > 0, got -1.0"),
        (["regime=r", "regime.tensor_epochs=2"], "only used by t and t_tr"),
        (["dataset.height=100"], "divisible by 8"),
    ],
)
def test_validate_rejects_inconsistent_configs(overrides, needle, make_cfg):
    with pytest.raises(CreamError) as err:
        validate(make_cfg(overrides))
    assert needle in str(err.value)


def a_dataset_file(folder, edit) -> str:
    """A user's conf/dataset/mine.yaml (synthetic.yaml, edited) on Hydra's search path: the override."""
    (folder / "dataset").mkdir(parents=True, exist_ok=True)
    lines = (CONF_DIR / "dataset" / "synthetic.yaml").read_text().splitlines(keepends=True)
    (folder / "dataset" / "mine.yaml").write_text("".join(edit(line) for line in lines))
    return f"hydra.searchpath=[file://{folder}]"


def test_unknown_key_in_a_dataset_file_is_caught(tmp_path):
    search = a_dataset_file(tmp_path, lambda line: line.replace("height:", "heigth:"))
    assert composition_message(["dataset=mine", search]).startswith(
        "unknown key 'dataset.heigth' in dataset/mine.yaml (valid dataset keys: name, root, height,"
    )


def test_configs_cannot_build_arbitrary_objects(make_cfg):

    from cream.settings.targets import instantiate_group

    cfg = make_cfg(["callbacks=minimal"])
    assert len(instantiate_group(cfg, "callbacks")) == 2  # best/last and step checkpoints
    with open_dict(cfg):
        cfg.callbacks.evil = {"_target_": "os.system", "command": "echo pwned"}
    with pytest.raises(CreamError, match=r"callbacks.evil: _target_ 'os.system' is not allowed"):
        instantiate_group(cfg, "callbacks")


@pytest.mark.slow  # sweeps every shipped option or composes many configs
@pytest.mark.parametrize("logger", ["csv", "tensorboard", "wandb", "none"])
def test_every_logger_builds_and_logs_offline(logger, make_cfg, tmp_path, monkeypatch):
    from cream.settings.targets import instantiate_group

    monkeypatch.setenv("WANDB_SILENT", "true")
    loggers = instantiate_group(make_cfg([f"logger={logger}"]), "logger")
    assert len(loggers) == (0 if logger == "none" else 1)
    for lg in loggers:
        lg.log_metrics({"val/delta1": 0.5}, step=0)
        lg.finalize("success")
    if logger == "wandb":
        import wandb

        wandb.finish()
        assert list((tmp_path / "run/wandb").glob("offline-run-*"))


def test_the_dataset_file_is_the_one_source_of_its_values(make_cfg, tmp_path):
    """The schema has types only: a key the YAML leaves out is named, never silently defaulted."""
    cfg = make_cfg(
        ["dataset=mine", a_dataset_file(tmp_path, lambda line: "" if line.startswith("hflip") else line)]
    )
    with pytest.raises(CreamError, match=r"dataset 'synthetic' config sets no value for dataset\.hflip"):
        validate(cfg)
    assert validate(make_cfg(["dataset=nyu"])).dataset.height == 240  # conf/dataset/nyu.yaml's
