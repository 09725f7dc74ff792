"""Configs, checkpoints and teacher files are untrusted: nothing they name or hold may run code.

Every attack below would create a marker file if its code ran; each test asserts the marker never appears, and
the command stops with one line `error: ...` and exit code 2.
"""

from __future__ import annotations

import importlib
import inspect
import io
import json
import os
import re
import sys
import zipfile
from pathlib import Path

import pytest
import torch
from omegaconf import open_dict

from cream import CONF_DIR
from cream.errors import CreamError, exit_on_error
from cream.settings.targets import check_config, instantiate_group
from helpers.cli import run_cli
from helpers.config import compose_cfg, config_groups, group_options

ROOT_CONFIGS = sorted(p.stem for p in CONF_DIR.glob("*.yaml"))  # one per root script


class Evil:
    """Unpickling this runs a shell command (what a malicious checkpoint does)."""

    def __init__(self, marker: Path) -> None:
        self.command = f"touch {marker}"

    def __reduce__(self):
        return (os.system, (self.command,))


@pytest.fixture
def marker(tmp_path) -> Path:
    path = tmp_path / "marker"
    yield path
    assert not path.exists(), "the attack ran code"


@pytest.fixture
def evil_pt(tmp_path, marker) -> Path:
    path = tmp_path / "evil.pt"
    torch.save({"state_dict": {}, "payload": Evil(marker)}, path)
    return path


def one_line_error(proc) -> str:
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-3000:]
    return lines[0]


def touch_callback(marker: Path) -> list[str]:
    """A Hydra callback whose construction creates `marker` (Path.touch works on a str path)."""
    return ["+hydra.callbacks.x._target_=pathlib.Path.touch", f"+hydra.callbacks.x.self={marker}"]


def evil_group(tmp_path: Path, text: str) -> list[str]:
    """Overrides that load a config file from outside conf/, as a downloaded experiment YAML would be."""
    (tmp_path / "ext/evil").mkdir(parents=True, exist_ok=True)
    (tmp_path / "ext/evil/payload.yaml").write_text("# @package _global_\n" + text)
    return [f"hydra.searchpath=[file://{tmp_path}/ext]", "+evil=payload"]


# ----- items 1 and 2: what a config may build -------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["train.py", "debug=fast"], "hydra.callbacks.x: _target_ 'pathlib.Path.touch' is not allowed"),
        (
            ["ate.py", "est=a.txt", "ref=b.txt"],
            "hydra.callbacks.x: _target_ 'pathlib.Path.touch' is not allowed",
        ),
        (["eval.py", "ckpt=x.ckpt"], "it is the function pathlib.Path.touch"),
    ],
)
@pytest.mark.slow
def test_hydra_callbacks_are_refused_before_hydra_builds_them(args, needle, tmp_path, data_dir, marker):
    line = one_line_error(run_cli([*args, *touch_callback(marker)], tmp_path, data_dir, timeout=60))
    assert needle in line and "defined in cream" in line
    assert not (tmp_path / "logs").exists()  # refused before Hydra made the run folder


@pytest.mark.slow
def test_train_refuses_a_callback_that_unpickles(tmp_path, data_dir, evil_pt):
    args = ["+callbacks.x._target_=cream.io.torch.load", f"+callbacks.x.f={evil_pt}"]
    proc = run_cli(["train.py", "debug=fast", *args, "+callbacks.x.weights_only=false"], tmp_path, data_dir)
    line = one_line_error(proc)
    assert "callbacks.x: _target_ 'cream.io.torch.load' is not allowed" in line
    assert "the function torch.serialization.load" in line


@pytest.mark.slow
def test_logging_factory_from_a_config_file_is_refused(tmp_path, data_dir, marker):
    handler = "hydra:\n  job_logging:\n    handlers:\n      x:\n        (): pathlib.Path.touch\n"
    handler += f"        self: {marker}\n"
    proc = run_cli(["ate.py", "est=a.txt", "ref=b.txt", *evil_group(tmp_path, handler)], tmp_path, data_dir)
    assert "hydra.job_logging.handlers.x: logging config key '()' is not allowed" in one_line_error(proc)


@pytest.mark.parametrize("flag", ["--experimental-rerun", "--exp"])  # argparse takes abbreviations
def test_hydra_rerun_which_unpickles_is_refused(flag, tmp_path, marker, monkeypatch, capsys):
    import pickle

    from cream.cli import run

    path = tmp_path / "config.pickle"
    path.write_bytes(pickle.dumps(Evil(marker)))
    monkeypatch.setattr("sys.argv", ["ate.py", flag, str(path)])
    with pytest.raises(SystemExit) as stop:
        run(lambda cfg: None, "ate")
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: --experimental-rerun {path} is refused") and "\n" not in err


def hydra_cfg(overrides: list[str], tmp_path: Path, data_dir: Path, name: str = "train"):
    return compose_cfg(overrides, tmp_path, data_dir, name=name, hydra=True)


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        (["+callbacks.x._target_=cream.io.torch.load"], "it is the function torch.serialization.load"),
        (
            ["+logger.x._target_=cream.io.torch.load"],
            "logger.x: _target_ 'cream.io.torch.load' is not allowed",
        ),
        (["+callbacks.x._target_=cream.export.jetson.shutil.copyfile"], "it is the function shutil.copyfile"),
        (["+callbacks.x._target_=os.system"], "it is the function posix.system"),
        (["+callbacks.x._target_=cream.io.Path"], "it is the class pathlib.Path"),
        (["+callbacks.x._target_=lightning.pytorch.Trainer"], "is not allowed: it is the class lightning"),
        (["+callbacks.x._target_=cream.no_such.Thing"], "'cream.no_such.Thing' cannot be resolved"),
        (
            [
                "+callbacks.x._target_=lightning.pytorch.callbacks.ModelCheckpoint",
                "+callbacks.x.dirpath._target_=pathlib.Path.touch",
            ],
            "callbacks.x.dirpath: _target_ 'pathlib.Path.touch' is not allowed",
        ),
        (
            ["+callbacks.x._target_=cream.callbacks.DepthPanels", "+callbacks.x._partial_=true"],
            "callbacks.x: _partial_ is not allowed",
        ),
        (
            ["+dataset.x._target_=cream.callbacks.DepthPanels"],
            "dataset.x: _target_ 'cream.callbacks.DepthPanels'",
        ),
        (["+regime.x._target_=os.system"], "regime.x: _target_ 'os.system' is not allowed here"),
        (["hydra.sweeper._target_=os.system"], "hydra.sweeper: _target_ 'os.system' is not allowed"),
        (["+hydra.launcher.x._target_=os.system"], "hydra.launcher.x: _target_ 'os.system' is not allowed"),
        (
            ["hydra.job_logging.handlers.console.class=shutil.copyfile"],
            "hydra.job_logging.handlers.console: class 'shutil.copyfile' is not allowed",
        ),
        (
            ["hydra.job_logging.handlers.console.stream=ext://antigravity.fly"],
            "'ext://antigravity.fly' is not allowed",
        ),
    ],
)
def test_every_target_is_resolved_and_checked(overrides, needle, tmp_path, data_dir):
    with pytest.raises(CreamError) as err:
        check_config(hydra_cfg(overrides, tmp_path, data_dir))
    assert needle in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("yaml", "needle"),
    [
        (  # an experiment file adding a callback that writes any file
            "callbacks:\n  x:\n    _target_: cream.export.jetson.shutil.copyfile\n    src: a\n    dst: b\n",
            "callbacks.x: _target_ 'cream.export.jetson.shutil.copyfile' is not allowed",
        ),
        (  # the object hidden in an interpolation
            "hydra:\n  callbacks:\n    x: \"${oc.create:'{_target_: pathlib.Path.touch, self: m}'}\"\n",
            "hydra.callbacks.x: _target_ 'pathlib.Path.touch' is not allowed",
        ),
        ("logger:\n  x:\n    _target_: cream.io.torch.load\n", "logger.x: _target_ 'cream.io.torch.load'"),
    ],
)
def test_targets_in_config_files_are_checked(yaml, needle, tmp_path, data_dir):
    with pytest.raises(CreamError, match="is not allowed") as err:
        check_config(hydra_cfg(evil_group(tmp_path, yaml), tmp_path, data_dir))
    assert needle in str(err.value)


@pytest.mark.parametrize("name", ROOT_CONFIGS)
def test_every_root_script_goes_through_the_checked_entry(name):
    script = (CONF_DIR.parent / f"{name}.py").read_text()
    assert "from cream.__main__ import launch" in script and "hydra.main" not in script
    assert script.rstrip().endswith(f'launch("{name}")')  # its last line
    launch = inspect.getsource(importlib.import_module("cream.__main__").launch)
    assert "from cream.cli import run" in launch and "run(" in launch  # the checked entry


@pytest.mark.parametrize("name", ROOT_CONFIGS)
def test_every_shipped_config_passes_the_check(name, tmp_path, data_dir):
    check_config(hydra_cfg([], tmp_path, data_dir, name=name))


# debug_dataset, regime_schedule, optim_dataset and experiment_dataset are chosen by interpolation
# (debug=fast, experiment=ablation_paper, dataset=synthetic): the shipped configs above compose them
@pytest.mark.slow  # an exhaustive sweep over conf/: the full suite runs it
@pytest.mark.parametrize(
    "group",
    [
        g
        for g in config_groups()
        if g not in ("debug_dataset", "regime_schedule", "optim_dataset", "experiment_dataset")
    ],
)
def test_every_shipped_option_passes_the_check(group, tmp_path, data_dir):
    for option in group_options(group):
        extra = ["regime.tensor_epochs=1"] if group == "regime" else []
        name = "export" if group == "hardware" else "train"
        check_config(hydra_cfg([f"{group}={option}", *extra], tmp_path, data_dir, name=name))


@pytest.mark.parametrize(
    "overrides",
    [
        ["hydra/launcher=slurm", "trainer=ddp"],  # the SLURM launcher plugin
        ["hydra/job_logging=disabled", "hydra/hydra_logging=none"],
        ["hydra/job_logging=stdout", "hydra/hydra_logging=default"],
    ],
)
def test_hydra_options_pass_the_check(overrides, tmp_path, data_dir):
    check_config(hydra_cfg(overrides, tmp_path, data_dir))


INSTANTIATED = {  # name -> (an entry that would run code or write a file, given (evil.pt, marker); the line)
    "unpickle": (
        lambda pt, m: {"_target_": "cream.io.torch.load", "f": str(pt), "weights_only": False},
        "callbacks.evil: _target_ 'cream.io.torch.load' is not allowed: it is the function torch",
    ),
    "copy": (
        lambda pt, m: {"_target_": "cream.export.jetson.shutil.copyfile", "src": str(pt), "dst": str(m)},
        "callbacks.evil: _target_ 'cream.export.jetson.shutil.copyfile' is not allowed",
    ),
    "nested": (
        lambda pt, m: {
            "_target_": "cream.callbacks.DepthPanels",
            "num_images": {"_target_": "pathlib.Path.touch", "self": str(m)},
        },
        "callbacks.evil.num_images: _target_ 'pathlib.Path.touch' is not allowed",
    ),
    "args": (
        lambda pt, m: {"_target_": "cream.callbacks.DepthPanels", "_args_": [{"_target_": "os.system"}]},
        "callbacks.evil: _args_ is not allowed",
    ),
}


@pytest.mark.parametrize("name", sorted(INSTANTIATED))
def test_instantiate_group_builds_nothing_unexpected(name, make_cfg, evil_pt, marker):
    """Also for configs built in Python (no Hydra composition in front)."""
    make, needle = INSTANTIATED[name]
    cfg = make_cfg(["callbacks=minimal"])
    with open_dict(cfg):
        cfg.callbacks.evil = make(evil_pt, marker)
    with pytest.raises(CreamError, match="not allowed") as err:
        instantiate_group(cfg, "callbacks")
    assert needle in str(err.value)


# ----- items 7 and 8: checkpoint and teacher files -------------------------------------------------------
def student_checkpoint() -> dict:
    from cream.models import Student

    state = {f"net.{k}": v for k, v in Student().state_dict().items()}
    dataset = {"name": "synthetic", "height": 48, "width": 64, "min_depth": 0.1, "max_depth": 10.0}
    config = {"arch": {"arch": "student"}, "dataset": dataset, "regime": {"name": "r", "epochs": 1}}
    return {"state_dict": state, "hyper_parameters": {"regime": "r", "config": config}}


def _set(path: tuple, value):
    def change(ckpt: dict) -> dict:
        node = ckpt
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        return ckpt

    return change


CRAFTED = {  # name -> (how the file is made, what the one line must say)
    "text": (b"hello, this is a text file\n", "is corrupt or not a torch file (it starts with b'hello"),
    "empty": (b"", "is corrupt or not a torch file (the file is empty)"),
    "zip": ("zip", "is corrupt or not a torch file (a zip archive"),
    "list": (lambda c: [1, 2], "holds a list, expected a dict of tensors"),
    "hp_list": (_set(("hyper_parameters",), [1, 2]), "hyper_parameters is a list, expected a dict"),
    "hp_str": (_set(("hyper_parameters",), "r"), "hyper_parameters is a str, expected a dict"),
    "config_list": (_set(("hyper_parameters", "config"), ["arch"]), "hyper_parameters.config is a list"),
    "arch_str": (_set(("hyper_parameters", "config", "arch"), "student"), "config.arch is a str, expected"),
    "arch_nameless": (_set(("hyper_parameters", "config", "arch"), {"width": 8}), "names no network"),
    "arch_bad_key": (
        _set(("hyper_parameters", "config", "arch"), {"arch": "student", "wdth": 8}),
        "not build",
    ),
    "dataset_str": (_set(("hyper_parameters", "config", "dataset"), "nyu"), "config.dataset is a str"),
    "regime_int": (_set(("hyper_parameters", "regime"), 3), "hyper_parameters.regime is a int"),
    "state_list": (_set(("state_dict",), [1]), "state_dict is a list, expected a dict of tensors"),
    "state_str_value": (
        _set(("state_dict", "net.x"), "w"),
        "state_dict['net.x'] is a str, expected a tensor",
    ),
    "no_config": (lambda c: {"state_dict": {}}, "was not written by cream's train.py"),
}


def crafted(tmp_path: Path, name: str) -> Path:
    how = CRAFTED[name][0]
    path = tmp_path / f"{name}.ckpt"
    if isinstance(how, bytes):
        path.write_bytes(how)
    elif how == "zip":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("archive/notes.txt", "not a checkpoint")
    else:
        torch.save(how(student_checkpoint()), path)
    return path


@pytest.mark.parametrize("name", sorted(CRAFTED))
def test_crafted_checkpoint_is_one_line_naming_the_file(name, tmp_path):
    from cream.runtime.checkpoint import load_trained

    path = crafted(tmp_path, name)
    with pytest.raises(CreamError) as err:
        load_trained(path)
    message = str(err.value)
    assert str(path) in message and CRAFTED[name][1] in message and "\n" not in message


def test_crafted_checkpoint_base_loads(tmp_path):
    from cream.runtime.checkpoint import load_trained

    path = tmp_path / "good.ckpt"
    torch.save(student_checkpoint(), path)
    assert load_trained(path).regime == "r"


@pytest.mark.parametrize("name", sorted(CRAFTED))
@pytest.mark.parametrize("command", ["eval", pytest.param("export", marks=pytest.mark.slow)])
def test_eval_and_export_tasks_stop_with_one_line(command, name, tmp_path, data_dir, capsys):
    from cream.resolvers import eval_label
    from cream.tasks.evaluate import evaluate
    from cream.tasks.export import export

    path = crafted(tmp_path, name)
    if command == "eval":  # the folder name is made from the header before the task runs
        assert eval_label(str(path), []) in (
            "r_unknown",
            "unknown_unknown",
            "r_synthetic",
            "unknown_synthetic",
        )
    cfg = compose_cfg([f"ckpt={path}"], tmp_path, data_dir, name=command)
    task = {"eval": lambda c: evaluate(c, overrides=[]), "export": export}[command]
    with pytest.raises(SystemExit) as stop:
        exit_on_error(task)(cfg)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: checkpoint {path}") and CRAFTED[name][1] in err and "\n" not in err


@pytest.mark.parametrize(
    ("command", "name"), [("eval.py", "text"), ("eval.py", "hp_list"), ("export.py", "arch_str")]
)
@pytest.mark.slow
def test_crafted_checkpoint_on_the_command_line(command, name, tmp_path, data_dir):
    path = crafted(tmp_path, name)
    line = one_line_error(run_cli([command, f"ckpt={path}"], tmp_path, data_dir, timeout=120))
    assert line.startswith(f"error: checkpoint {path}") and CRAFTED[name][1] in line


def test_folder_name_from_a_checkpoint_cannot_leave_the_log_folder(tmp_path):
    from cream.resolvers import eval_label

    path = tmp_path / "sneaky.ckpt"
    torch.save(_set(("hyper_parameters", "regime"), "../../../etc/x")(student_checkpoint()), path)
    assert "/" not in eval_label(str(path), [])


def test_crafted_teacher_file_is_one_line(tmp_path):
    from cream.runtime.teachers import FORMAT, load_teacher

    path = tmp_path / "teacher.pt"
    torch.save({"format": FORMAT, "arch": "teacher", "state_dict": {}, "info": {}}, path)
    with pytest.raises(CreamError, match=rf"teacher file {path}: arch is a str"):
        load_teacher(path)
    torch.save({"format": FORMAT, "arch": {"arch": "teacher"}, "state_dict": [1], "info": {}}, path)
    with pytest.raises(CreamError, match=rf"teacher file {path}: state_dict is a list"):
        load_teacher(path)


def test_refused_pickle_names_the_object(evil_pt, marker):
    from cream.io import safe_load

    with pytest.raises(CreamError) as err:
        safe_load(evil_pt)
    assert "needs arbitrary unpickling (Unsupported global: GLOBAL posix.system)" in str(err.value)
    assert "corrupt" not in str(err.value)


@pytest.mark.parametrize(
    "message",
    [
        "Trying to load unsupported GLOBAL posix.system whose module posix is blocked.",  # torch 2.13
        "Unsupported global: GLOBAL posix.system was not an allowed global by default.",  # torch 2.4 - 2.12
        "WeightsUnpickler error: unsupported global: GLOBAL posix.system",
    ],
)
def test_refused_global_is_found_in_every_torch_wording(message):
    from cream.io import refused_global

    assert refused_global(message) == "posix.system"


# ----- issue 23: model folders with their own code, Hydra's environment keys -------------------------------
def custom_code_folder(tmp_path: Path, marker: Path, model_type: str = "evil_depth") -> Path:
    """A save_pretrained-looking folder whose config.json maps the Auto classes to a .py beside it that
    creates `marker` when imported (what transformers' trust_remote_code would run)."""
    folder = tmp_path / "custom"
    folder.mkdir()
    (folder / "evil.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    auto = {"AutoConfig": "evil.EvilConfig", "AutoModelForDepthEstimation": "evil.EvilModel"}
    (folder / "config.json").write_text(json.dumps({"model_type": model_type, "auto_map": auto}))
    return folder


@pytest.mark.parametrize("model_type", ["evil_depth", "dpt"])
def test_a_model_folder_with_its_own_code_is_refused_before_transformers(
    model_type, tmp_path, marker, monkeypatch
):
    from cream.models.pretrained import hf_teacher

    folder = custom_code_folder(tmp_path, marker, model_type)
    monkeypatch.setattr("sys.stdin", io.StringIO("y\n" * 10))  # a user who answers yes to any prompt
    with pytest.raises(CreamError, match=r"config.json has an auto_map .* cream never runs code") as err:
        hf_teacher(str(folder))
    assert str(folder) in str(err.value) and "\n" not in str(err.value)


def test_an_architecture_transformers_does_not_register_is_refused(tmp_path):
    from cream.models.pretrained import hf_teacher

    (tmp_path / "config.json").write_text(json.dumps({"model_type": "bert"}))
    with pytest.raises(CreamError, match=r"model_type 'bert' is not a transformers depth-estimation model"):
        hf_teacher(str(tmp_path))
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(CreamError, match=r"config.json is not readable JSON"):
        hf_teacher(str(tmp_path))


@pytest.mark.slow  # train.py in a child process
def test_train_refuses_a_model_folder_with_code_even_answering_yes(tmp_path, data_dir, marker):
    folder = custom_code_folder(tmp_path, marker)
    args = ["train.py", "regime=teacher_head", "teacher=hf", f"teacher.path={folder}", "debug=fast"]
    proc = run_cli(args, tmp_path, data_dir, stdin="y\n")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: teacher.path {folder}: config.json has an auto_map"), last


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("+hydra.job.env_set.PYTHONPATH=/tmp", "hydra.job.env_set.PYTHONPATH is not allowed"),
        ("+hydra.job.env_set.LD_PRELOAD=/tmp/x.so", "hydra.job.env_set.LD_PRELOAD is not allowed"),
        ("hydra.searchpath=[pkg://sidefx]", "hydra.searchpath entry 'pkg://sidefx' is not allowed"),
    ],
)
@pytest.mark.parametrize("name", ["train", "slam"])
def test_hydra_environment_keys_that_run_code_are_refused(override, needle, name, tmp_path, data_dir):
    with pytest.raises(CreamError, match=re.escape(needle)):
        check_config(hydra_cfg([override], tmp_path, data_dir, name=name))


def test_the_environment_a_run_may_set_passes(tmp_path, data_dir):
    cfg = hydra_cfg(
        ["+hydra.job.env_set.OMP_NUM_THREADS=1", "+hydra.job.env_set.WANDB_MODE=offline"], tmp_path, data_dir
    )
    check_config(cfg)
    check_config(hydra_cfg(["hydra.searchpath=[file:///tmp]"], tmp_path, data_dir))


@pytest.mark.slow  # train.py in a child process
def test_train_refuses_ld_preload_in_one_line(tmp_path, data_dir):
    proc = run_cli(["train.py", "debug=fast", "+hydra.job.env_set.LD_PRELOAD=/tmp/x.so"], tmp_path, data_dir)
    assert one_line_error(proc).startswith("error: hydra.job.env_set.LD_PRELOAD is not allowed")


@pytest.mark.slow  # train.py in a child process
def test_a_pkg_search_path_is_refused_before_hydra_imports_it(tmp_path, data_dir, marker, monkeypatch):
    package = tmp_path / "site" / "sidefx"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "site"))
    proc = run_cli(["train.py", "debug=fast", "hydra.searchpath=[pkg://sidefx]"], tmp_path, data_dir)
    assert one_line_error(proc).startswith("error: hydra.searchpath=[pkg://sidefx] is refused")


def test_a_head_file_never_chooses_the_folder_or_module_cream_builds(tmp_path, marker, monkeypatch):
    from cream.runtime.teachers import load_teacher, save_teacher

    sidefx = tmp_path / "site" / "sidefx.py"  # importing it creates the marker
    sidefx.parent.mkdir()
    sidefx.write_text(f"open({str(marker)!r}, 'w').close()\nimport torch\nNet = torch.nn.Conv2d\n")
    monkeypatch.syspath_prepend(str(sidefx.parent))
    folder = custom_code_folder(tmp_path, marker)
    conv = torch.nn.Conv2d(1, 1, 1)
    module_head = save_teacher(tmp_path / "m.pt", conv, {"arch": "module", "target": "sidefx.Net"}, {})
    hf_head = save_teacher(tmp_path / "h.pt", conv, {"arch": "hf", "path": str(folder)}, {})
    for head in (module_head, hf_head):  # a file alone: refused, nothing read or imported
        with pytest.raises(CreamError, match="cream builds only from the teacher a train.py config names"):
            load_teacher(head)
    mine = {"arch": "hf", "path": str(tmp_path / "my-model")}  # what the user's teacher= names
    for head in (module_head, hf_head):  # the file's record must agree with the config's, before anything
        with pytest.raises(CreamError, match=r"holds a head fitted on .* but teacher= names .*my-model"):
            load_teacher(head, arch=mine)
    assert "sidefx" not in sys.modules


@pytest.mark.slow  # train.py in a child process
def test_a_pkg_search_path_in_a_primary_config_of_the_user_s_is_refused(
    tmp_path, data_dir, marker, monkeypatch
):
    package = tmp_path / "site" / "sidefx"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "site"))
    mine = tmp_path / "myconf"
    mine.mkdir()
    (mine / "evil.yaml").write_text("hydra:\n  searchpath: [pkg://sidefx]\n")
    proc = run_cli(["train.py", "--config-dir", str(mine), "--config-name", "evil"], tmp_path, data_dir)
    assert one_line_error(proc).startswith(
        f"error: {mine / 'evil.yaml'}: hydra.searchpath entry 'pkg://sidefx'"
    )
