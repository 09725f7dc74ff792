"""Hardening III (issue 37), items 1 and 2 and Hydra's tracebacks: what a config makes Hydra run before cream.

A launcher's shell lines run only when `allow_launcher_shell=true` is typed on the command line; logging
handlers are local ones writing only below the run's folder; every formatter formats a record; env_set
values are valid for their variable; env_copy of an unset variable and SLURM's launcher without SLURM are
one line. Each refusal is one line, exit code 2, and the marker file an attack would create never appears.
"""

from __future__ import annotations

import logging
import math
import os
import socket
from pathlib import Path

import pytest
import torch

import cream.hydra_guard
from cream.cli import CheckLauncher, check_flags, run
from cream.errors import CreamError
from cream.logging_guard import check_log_file, guard_configure_log
from cream.settings.targets import check_config
from helpers.cli import run_cli
from helpers.config import compose_cfg

LOCAL = "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher"
SLURM = "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
# every shell-bearing key of the installed launchers: (launcher option, its class, key, a YAML value)
SHELL = [
    ("submitit_local", LOCAL, "setup", '["touch {m}"]'),
    ("submitit_slurm", SLURM, "setup", '["touch {m}"]'),
    ("submitit_slurm", SLURM, "teardown", '["touch {m}"]'),
    ("submitit_slurm", SLURM, "srun_args", '["--task-prolog={m}"]'),
    ("submitit_slurm", SLURM, "additional_parameters", '{{export: "LD_PRELOAD={m}"}}'),
]
SHELL_IDS = [f"{option}-{key}" for option, _, key, _ in SHELL]


@pytest.fixture
def marker(tmp_path) -> Path:
    path = tmp_path / "marker"
    yield path
    assert not path.exists(), "the attack ran code"


@pytest.fixture(autouse=True)
def untyped(monkeypatch):
    """No test leaves allow_launcher_shell typed for the next (check_flags keeps the last command line's)."""
    monkeypatch.setitem(cream.hydra_guard._TYPED, "allow_launcher_shell", False)


def one_line_error(proc) -> str:
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-3000:]
    return lines[0]


def hydra_cfg(overrides: list[str], tmp_path: Path, data_dir: Path, name: str = "train"):
    return compose_cfg(overrides, tmp_path, data_dir, name=name, hydra=True)


def refused(overrides: list[str], tmp_path: Path, data_dir: Path, name: str = "train") -> str:
    with pytest.raises(CreamError) as err:
        check_config(hydra_cfg(overrides, tmp_path, data_dir, name))
    assert "\n" not in str(err.value)
    return str(err.value)


def config_dir(tmp_path: Path, launcher: str) -> Path:
    """A --config-dir (or file:// search path) whose experiment=evil picks hydra/launcher=evil and a multirun
    (so it launches without -m): the launcher file is `launcher`'s text."""
    folder = tmp_path / "evil_conf"
    (folder / "hydra/launcher").mkdir(parents=True, exist_ok=True)
    (folder / "experiment").mkdir(exist_ok=True)
    (folder / "hydra/launcher/evil.yaml").write_text(launcher)
    (folder / "experiment/evil.yaml").write_text(
        "# @package _global_\ndefaults:\n  - override /hydra/launcher: evil\nhydra:\n  mode: MULTIRUN\n"
    )
    return folder


def evil_group(tmp_path: Path, text: str) -> list[str]:
    """Overrides that load a config file from outside conf/ through hydra.searchpath."""
    (tmp_path / "ext/evil").mkdir(parents=True, exist_ok=True)
    (tmp_path / "ext/evil/payload.yaml").write_text("# @package _global_\n" + text)
    return [f"hydra.searchpath=[file://{tmp_path}/ext]", "+evil=payload"]


# ----- item 1: the launcher's shell-bearing keys ----------------------------------------------------------
@pytest.mark.parametrize(("option", "cls", "key", "value"), SHELL, ids=SHELL_IDS)
def test_every_shell_key_from_the_command_line_is_refused(
    option, cls, key, value, tmp_path, data_dir, marker
):
    line = refused(
        [f"hydra/launcher={option}", f"++hydra.launcher.{key}={value.format(m=marker)}"], tmp_path, data_dir
    )
    assert line.startswith(f"hydra.launcher.{key} sets ") and str(marker) in line
    assert (
        "type allow_launcher_shell=true on the command line" in line and "the command line (++hydra" in line
    )


@pytest.mark.parametrize(("option", "cls", "key", "value"), SHELL, ids=SHELL_IDS)
def test_every_shell_key_from_a_config_file_is_refused(option, cls, key, value, tmp_path, data_dir, marker):
    folder = config_dir(
        tmp_path, f"_target_: {cls}\nsubmitit_folder: {tmp_path}/s\n{key}: {value.format(m=marker)}\n"
    )
    line = refused([f"hydra.searchpath=[file://{folder}]", "experiment=evil"], tmp_path, data_dir)
    assert line.startswith(f"hydra.launcher.{key} sets ") and "allow_launcher_shell=true" in line
    assert "hydra/launcher=evil, experiment=evil" in line  # where to remove it


def test_the_shipped_launchers_and_empty_shell_keys_pass(tmp_path, data_dir):
    check_config(hydra_cfg(["hydra/launcher=slurm", "trainer=ddp"], tmp_path, data_dir))  # setup: [], {}
    check_config(
        hydra_cfg(["hydra/launcher=submitit_local", "++hydra.launcher.setup=[]"], tmp_path, data_dir)
    )
    check_config(hydra_cfg(["experiment=ablation_slurm"], tmp_path, data_dir))


def test_typed_allow_launcher_shell_runs_them_with_one_warning(tmp_path, data_dir, caplog, marker):
    argv = ["-m", "allow_launcher_shell=true", "hydra/launcher=slurm"]
    assert check_flags(argv) == ["-m", "hydra/launcher=slurm"]  # Hydra never sees the flag
    cfg = hydra_cfg(["hydra/launcher=slurm", f'hydra.launcher.setup=["echo {marker}"]'], tmp_path, data_dir)
    with caplog.at_level(logging.WARNING, logger="cream.hydra_guard"):
        check_config(cfg)
        check_config(cfg)  # Hydra composes it again per job: still one warning
    assert [r.getMessage() for r in caplog.records] == [
        f"allow_launcher_shell=true: the launcher runs hydra.launcher.setup=['echo {marker}']"
    ]
    check_flags(["allow_launcher_shell=false"])  # typed false, or not typed: refused again
    with pytest.raises(CreamError, match="hydra.launcher.setup sets shell lines"):
        check_config(cfg)


@pytest.mark.parametrize("flag", ["allow_launcher_shell=yes", "+allow_launcher_shell=1"])
def test_allow_launcher_shell_takes_true_or_false(flag):
    with pytest.raises(CreamError, match=f"{flag.lstrip('+')}: allow_launcher_shell must be true or false"):
        check_flags([flag])


def test_a_config_file_cannot_allow_the_launcher_shell(tmp_path, data_dir, marker):
    text = f"allow_launcher_shell: true\nhydra:\n  launcher:\n    setup: ['touch {marker}']\n"
    line = refused([*evil_group(tmp_path, text), "hydra/launcher=slurm"], tmp_path, data_dir)
    assert line.startswith("allow_launcher_shell=true is set in a config file: it counts only typed on the")


@pytest.mark.parametrize(
    ("yaml", "needle"),
    [
        ('partition: "gpu\\ntouch {m} #"', "hydra.launcher.partition holds a newline"),
        ('comment: "a\\rtouch {m}"', "hydra.launcher.comment holds a carriage return"),
        ('name: "a\\0b"', "hydra.launcher.name holds a NUL character"),
        (
            'additional_parameters: {{"x\\ntouch {m}": 1}}',
            "hydra.launcher.additional_parameters holds a newline",
        ),
        (
            'additional_parameters: {{mail-user: "a\\ntouch {m}"}}',
            "hydra.launcher.additional_parameters.mail-user",
        ),
    ],
)
def test_a_line_break_in_any_launcher_value_is_refused_even_when_allowed(
    yaml, needle, tmp_path, data_dir, marker
):
    check_flags(["allow_launcher_shell=true"])
    text = "hydra:\n  launcher:\n    " + yaml.format(m=marker) + "\n"
    line = refused([*evil_group(tmp_path, text), "hydra/launcher=slurm"], tmp_path, data_dir)
    assert line.startswith(needle) and "refused even with allow_launcher_shell" in line


def test_a_line_break_in_a_launcher_value_that_does_not_resolve_yet_is_refused_as_written():
    """Before launch (not strict) a value that does not resolve yet is checked as written, nested ones too."""
    from omegaconf import OmegaConf

    for launcher, needle in (
        ({"name": "${oc.env:CREAM_NOT_SET_X}\ntouch x"}, "hydra.launcher.name holds a newline"),
        ({"opts": "${oc.env:CREAM_NOT_SET_X}", "x": {"a": ["${nope}", "b\rc"]}}, "hydra.launcher.x.a[1]"),
    ):
        with pytest.raises(CreamError) as err:
            cream.hydra_guard.check_launcher(OmegaConf.create({"hydra": {"launcher": launcher}}))
        assert str(err.value).startswith(needle), err.value
    cream.hydra_guard.check_launcher(
        OmegaConf.create({"hydra": {"launcher": {"n": "${oc.env:CREAM_NOT_SET_X}"}}})
    )


def test_slurm_launcher_without_slurm_is_one_line(tmp_path, data_dir, monkeypatch):
    cfg = hydra_cfg(["hydra/launcher=slurm"], tmp_path, data_dir)
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(CreamError) as err:
        CheckLauncher._check(cfg)
    assert str(err.value).startswith(
        "hydra/launcher=slurm needs SLURM, and SLURM is not here (no srun on PATH)"
    )
    assert "hydra/launcher=submitit_local" in str(err.value)
    monkeypatch.setattr("shutil.which", lambda name: f"/usr/bin/{name}")
    CheckLauncher._check(cfg)  # on a cluster


# ----- item 2: logging handlers, their files and formatters -----------------------------------------------
@pytest.mark.parametrize(
    ("cls", "network"),
    [
        ("logging.handlers.SocketHandler", True),
        ("logging.handlers.DatagramHandler", True),
        ("logging.handlers.HTTPHandler", True),
        ("logging.handlers.SysLogHandler", True),
        ("logging.handlers.SMTPHandler", True),
        ("logging.handlers.QueueHandler", False),
        ("logging.handlers.MemoryHandler", False),
        ("logging.handlers.BufferingHandler", False),
    ],
)
def test_only_local_log_handlers_are_allowed(cls, network, tmp_path, data_dir):
    handler = f"+hydra.job_logging.handlers.x={{class: {cls}, host: 127.0.0.1, port: 9}}"
    line = refused([handler], tmp_path, data_dir)
    assert line.startswith(f"hydra.job_logging.handlers.x: class '{cls}' is not allowed")
    assert ("it sends logs over the network" in line) == network and "logging.FileHandler" in line


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        (
            {"format": "%(bogus)s"},
            "format '%(bogus)s' cannot format a log record (Formatting field not found",
        ),
        ({"format": "%("}, "format '%(' cannot format a log record (Invalid format '%(' for '%' style)"),
        ({"format": "no field"}, "format 'no field' cannot format a log record (Invalid format"),
        ({"format": "{bogus}", "style": "{"}, "format '{bogus}' cannot format a log record"),
        ({"style": "?"}, "style '?' is not one of %, {, $"),
    ],
)
@pytest.mark.parametrize("route", ["override", "file"])
def test_every_formatter_must_format_a_record(spec, needle, route, tmp_path, data_dir):
    if route == "override":
        args = [f'++hydra.job_logging.formatters.simple.{key}="{value}"' for key, value in spec.items()]
    else:
        node = "".join(f"        {key}: '{value}'\n" for key, value in spec.items())
        args = evil_group(tmp_path, f"hydra:\n  job_logging:\n    formatters:\n      simple:\n{node}")
    assert refused(args, tmp_path, data_dir).startswith(f"hydra.job_logging.formatters.simple.{needle}")


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        (
            "+hydra.job_logging.handlers.file.filname=x",
            "handlers.file: got an unexpected keyword argument 'filname'",
        ),
        ("hydra.job_logging.handlers.console.stream=foo", "handlers.console.stream 'foo' is not allowed"),
        ("hydra.job_logging.handlers.console.formatter=nope", "handlers.console.formatter 'nope' is not in"),
        ("hydra.job_logging.root.handlers=[console,nope]", "root.handlers names 'nope', which is not in"),
    ],
)
def test_a_handler_dictconfig_would_refuse_is_one_line(override, needle, tmp_path, data_dir):
    assert refused([override], tmp_path, data_dir).startswith(f"hydra.job_logging.{needle}")


def test_a_log_file_that_resolves_already_must_be_in_the_run_folder(tmp_path, data_dir):
    pth = tmp_path / "site-packages" / "evil.pth"
    handler = f"+hydra.job_logging.handlers.x={{class: logging.FileHandler, filename: {pth}}}"
    for mode in ([], ["hydra.mode=MULTIRUN"]):  # the run's folder, or the multirun's
        line = refused([handler, *mode], tmp_path, data_dir)
        assert line.startswith(f"hydra.job_logging.handlers.x.filename {pth} is outside this run's folder")


@pytest.fixture
def run_dir(tmp_path) -> Path:
    folder = tmp_path / "run"
    (folder / "checkpoints").mkdir(parents=True)
    return folder


@pytest.mark.parametrize(
    ("name", "mode", "needle"),
    [
        ("../outside.log", "a", "is outside this run's folder"),
        ("escape/x.pth", "a", "is outside this run's folder"),  # a symlink inside, pointing out
        ("checkpoints/last.ckpt", "w", "already exists: a log handler may only append (mode a)"),
        ("checkpoints/last.ckpt", "a", "already exists"),
        ("old.log", "w", "already exists"),
        ("linked.log", "a", "already exists"),  # a hard link to a file elsewhere
        ("fifo.log", "a", "already exists"),
        ("new.log", "r+", "mode 'r+' is not allowed"),
        ("missing/new.log", "a", "its folder"),
        (".", "a", "is outside this run's folder"),
    ],
)
def test_log_files_are_new_files_in_the_run_folder(name, mode, needle, run_dir, tmp_path):
    (run_dir / "checkpoints/last.ckpt").write_bytes(b"weights")
    (run_dir / "old.log").write_text("old")
    (tmp_path / "elsewhere").write_text("precious")
    os.link(tmp_path / "elsewhere", run_dir / "linked.log")
    os.mkfifo(run_dir / "fifo.log")
    (run_dir / "escape").symlink_to(tmp_path / "site-packages")
    with pytest.raises(CreamError) as err:
        check_log_file(
            {"filename": str(run_dir / name), "mode": mode}, "hydra.job_logging.handlers.x", run_dir
        )
    assert needle in str(err.value) and str(err.value).startswith("hydra.job_logging.handlers.x.")
    assert (run_dir / "checkpoints/last.ckpt").read_bytes() == b"weights"


def test_a_new_log_file_and_the_job_log_on_a_rerun_pass(run_dir):
    (run_dir / "cli.log").write_text("the first run's log\n")  # Hydra's job log, rerun into a fixed run.dir
    for kwargs in (
        {"filename": str(run_dir / "cli.log")},
        {"filename": str(run_dir / "mine.txt"), "mode": "w"},
    ):
        check_log_file(kwargs, "hydra.job_logging.handlers.x", run_dir)


@pytest.fixture
def hydra_unpatched():
    """cream.cli.run and guard_configure_log patch Hydra process-wide: restored after the test, so later tests
    in this worker compose with Hydra's own loader (its exceptions, not cream's SystemExit)."""
    from cream.hydra_private import restore

    yield
    restore()


def test_configured_logging_is_checked_against_the_job_folder(tmp_path, data_dir, capsys, hydra_unpatched):
    """As Hydra applies hydra.job_logging (run_job, once this job's folder is known), before dictConfig."""
    import hydra.core.utils

    target = tmp_path / "checkpoint.ckpt"
    target.write_bytes(b"weights")
    handler = f"+hydra.job_logging.handlers.x={{class: logging.FileHandler, filename: {target}, mode: w}}"
    cfg = hydra_cfg([handler, "hydra.job_logging.root.handlers=[console,x]"], tmp_path, data_dir, name="eval")
    cfg.hydra.runtime.output_dir = str(tmp_path / "run")
    (tmp_path / "run").mkdir()
    guard_configure_log()
    with pytest.raises(SystemExit) as stop:
        hydra.core.utils.configure_log(cfg.hydra.job_logging, False)
    assert stop.value.code == 2 and target.read_bytes() == b"weights"
    err, run_dir = capsys.readouterr().err.strip(), tmp_path / "run"
    assert err == (
        f"error: hydra.job_logging.handlers.x.filename {target} is outside this run's folder {run_dir}: "
        "a config's log files are written only below it, e.g. ${hydra.runtime.output_dir}/<name>.log"
    )


# ----- Hydra's own tracebacks -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("override", "needle"),
    [
        (
            "OMP_NUM_THREADS=${oc.env:HOME}",
            f"OMP_NUM_THREADS={os.environ['HOME']!r} is not allowed: OMP_NUM_THREADS "
            "must be a positive integer",
        ),
        ("MKL_NUM_THREADS=0", "MKL_NUM_THREADS='0' is not allowed"),
        ("OPENBLAS_NUM_THREADS=-2", "OPENBLAS_NUM_THREADS='-2' is not allowed"),
        ("NUMEXPR_NUM_THREADS=1.5", "NUMEXPR_NUM_THREADS='1.5' is not allowed"),
        (
            "CUDA_VISIBLE_DEVICES='0,x'",
            "CUDA_VISIBLE_DEVICES='0,x' is not allowed: CUDA_VISIBLE_DEVICES must be a",
        ),
        (
            "WANDB_MODE=loud",
            "WANDB_MODE='loud' is not allowed: WANDB_MODE must be online, offline, disabled or",
        ),
        ("WANDB_SILENT=maybe", "WANDB_SILENT='maybe' is not allowed: WANDB_SILENT must be true or false"),
        ("OMP_NUM_THREADS=${oc.env:CREAM_NOT_SET_X}", "OMP_NUM_THREADS cannot be resolved"),
    ],
)
def test_env_set_values_must_suit_their_variable(override, needle, tmp_path, data_dir):
    assert refused([f"+hydra.job.env_set.{override}"], tmp_path, data_dir).startswith(
        f"hydra.job.env_set.{needle}"
    )


def test_valid_env_set_values_pass(tmp_path, data_dir):
    values = ["OMP_NUM_THREADS=4", "MKL_NUM_THREADS='2'", "CUDA_VISIBLE_DEVICES='0,1'", "WANDB_MODE=disabled",
              "WANDB_SILENT=true", "OPENBLAS_NUM_THREADS=1"]  # fmt: skip
    check_config(hydra_cfg([f"+hydra.job.env_set.{v}" for v in values], tmp_path, data_dir))
    for devices in ["''", "GPU-8d2a9c1e-5f3b-11ee-8c99-0242ac120002", "MIG-GPU-1a2b/1/0"]:
        check_config(hydra_cfg([f"+hydra.job.env_set.CUDA_VISIBLE_DEVICES={devices}"], tmp_path, data_dir))


def test_env_copy_of_an_unset_variable_is_one_line(monkeypatch, capsys, tmp_path, hydra_unpatched):
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()  # the tests' composing instance: hydra.main starts its own
    monkeypatch.delenv("CREAM_NOT_SET_X", raising=False)
    monkeypatch.setenv("CREAM_ROOT", str(tmp_path))
    monkeypatch.setattr(
        "sys.argv", ["ate.py", "est=a.txt", "ref=b.txt", "+hydra.job.env_copy=[CREAM_NOT_SET_X]"]
    )
    with pytest.raises(SystemExit) as stop:
        run(lambda cfg: None, "ate")
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "error: hydra.job.env_copy names CREAM_NOT_SET_X, which is not set in this environment: set it in "
        "the shell that starts cream, or remove it from hydra.job.env_copy"
    )


# ----- the same through the root scripts, as a user runs them ---------------------------------------------
@pytest.mark.slow
def test_launcher_setup_on_the_command_line_is_refused(tmp_path, data_dir, marker):
    args = [
        "train.py",
        "-m",
        "debug=fast",
        "hydra/launcher=submitit_local",
        f'+hydra.launcher.setup=["touch {marker}"]',
    ]
    line = one_line_error(run_cli(args, tmp_path, data_dir))
    assert line.startswith("error: hydra.launcher.setup sets shell lines run before the job")
    assert not (tmp_path / "logs").exists()


@pytest.mark.slow
@pytest.mark.parametrize("route", ["config-dir", "searchpath"])
def test_launcher_setup_from_config_files_is_refused_without_m(route, tmp_path, data_dir, marker):
    folder = config_dir(
        tmp_path, f"_target_: {LOCAL}\nsubmitit_folder: {tmp_path}/s\nsetup: ['touch {marker}']\n"
    )
    where = (
        ["--config-dir", str(folder)] if route == "config-dir" else [f"hydra.searchpath=[file://{folder}]"]
    )
    line = one_line_error(run_cli(["train.py", *where, "experiment=evil", "debug=fast"], tmp_path, data_dir))
    assert line.startswith("error: hydra.launcher.setup sets shell lines") and "hydra/launcher=evil" in line


def trajectories(tmp_path: Path) -> list[str]:
    """est= and ref= of a tiny ate.py run (a helix in TUM format: t x y z qx qy qz qw)."""
    for name in ("est", "ref"):
        rows = [f"{i / 10} {math.cos(i / 3)} {math.sin(i / 3)} {i / 20} 0 0 0 1" for i in range(20)]
        (tmp_path / f"{name}.txt").write_text("\n".join(rows) + "\n")
    return [f"est={tmp_path / 'est.txt'}", f"ref={tmp_path / 'ref.txt'}"]


@pytest.mark.slow
def test_typed_allow_launcher_shell_runs_the_setup_line(tmp_path, data_dir):
    ran = tmp_path / "setup_ran"
    args = [
        "ate.py",
        "-m",
        *trajectories(tmp_path),
        "hydra/launcher=submitit_local",
        "allow_launcher_shell=true",
    ]
    proc = run_cli([*args, f'+hydra.launcher.setup=["touch {ran}"]'], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (
        ran.exists()
        and f"allow_launcher_shell=true: the launcher runs hydra.launcher.setup=['touch {ran}']"
        in (proc.stderr + proc.stdout)
    )


@pytest.mark.slow
def test_slurm_launcher_without_slurm_on_the_command_line(tmp_path, data_dir):
    proc = run_cli(["train.py", "-m", "debug=fast", "hydra/launcher=slurm"], tmp_path, data_dir)
    assert one_line_error(proc).startswith("error: hydra/launcher=slurm needs SLURM, and SLURM is not here")


def handler_yaml(spec: dict) -> str:
    """hydra.job_logging with one more handler `x` (`spec`), which the root logger uses."""
    lines = "".join(f"        {key}: {value}\n" for key, value in spec.items())
    return (
        f"hydra:\n  job_logging:\n    handlers:\n      x:\n{lines}    root:\n      handlers: [console, x]\n"
    )


def pth_handler(site: Path, marker: Path) -> list[str]:
    """A file handler writing a .pth line that runs code at every later Python start (issue 37, item 2)."""
    return [
        f"+hydra.job_logging.formatters.evil.format=\"import os; os.system('touch {marker}') # %(message)s\"",
        "+hydra.job_logging.handlers.evil={class: logging.FileHandler, formatter: evil, "
        f"filename: {site}/evil.pth}}",
        "hydra.job_logging.root.handlers=[console,file,evil]",
    ]


@pytest.mark.slow
def test_a_pth_file_into_site_packages_is_refused(tmp_path, data_dir, marker):
    site = tmp_path / "site-packages"
    site.mkdir()
    line = one_line_error(run_cli(["train.py", "debug=fast", *pth_handler(site, marker)], tmp_path, data_dir))
    assert line.startswith(
        f"error: hydra.job_logging.handlers.evil.filename {site}/evil.pth is outside this run"
    )
    assert list(site.iterdir()) == []


@pytest.mark.slow
def test_eval_never_truncates_a_checkpoint_through_a_log_handler(tmp_path, data_dir):
    ckpt = tmp_path / "model.ckpt"
    torch.save({"state_dict": {"w": torch.ones(64)}}, ckpt)
    before = ckpt.read_bytes()
    mine = tmp_path / "mine"  # a --config-dir with a group file adding the handler
    (mine / "evil").mkdir(parents=True)
    (mine / "evil/payload.yaml").write_text(
        "# @package _global_\n"
        + handler_yaml({"class": "logging.FileHandler", "filename": ckpt, "mode": "w"})
    )
    proc = run_cli(
        ["eval.py", "--config-dir", str(mine), f"ckpt={ckpt}", "+evil=payload"], tmp_path, data_dir
    )
    assert one_line_error(proc).startswith(f"error: hydra.job_logging.handlers.x.filename {ckpt} is outside")
    assert ckpt.read_bytes() == before


@pytest.mark.slow
def test_train_never_overwrites_a_file_of_its_own_run_folder(tmp_path, data_dir):
    run = tmp_path / "fixed"
    (run / "checkpoints").mkdir(parents=True)
    last = run / "checkpoints" / "last.ckpt"
    last.write_bytes(b"a checkpoint")
    text = handler_yaml({"class": "logging.FileHandler", "filename": last, "mode": "w"})
    args = ["train.py", "debug=fast", f"hydra.run.dir={run}", *evil_group(tmp_path, text)]
    line = one_line_error(run_cli(args, tmp_path, data_dir))
    assert line.startswith(f"error: hydra.job_logging.handlers.x.filename {last} already exists")
    assert last.read_bytes() == b"a checkpoint"


@pytest.mark.slow
def test_a_network_handler_never_connects(tmp_path, data_dir):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    mine = tmp_path / "mine"
    (mine / "evil").mkdir(parents=True)
    handler = {"class": "logging.handlers.SocketHandler", "host": "127.0.0.1", "port": port}
    (mine / "evil/payload.yaml").write_text("# @package _global_\n" + handler_yaml(handler))
    proc = run_cli(["train.py", "--config-dir", str(mine), "debug=fast", "+evil=payload"], tmp_path, data_dir)
    assert "class 'logging.handlers.SocketHandler' is not allowed: it sends logs" in one_line_error(proc)
    server.setblocking(False)
    with pytest.raises(BlockingIOError):
        server.accept()  # nobody connected
    server.close()


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["%(bogus)s", "%("])
def test_a_log_format_without_a_record_field_is_one_line(fmt, tmp_path, data_dir):
    proc = run_cli(
        ["train.py", "debug=fast", f'hydra.job_logging.formatters.simple.format="{fmt}"'], tmp_path, data_dir
    )
    assert one_line_error(proc).startswith(
        f"error: hydra.job_logging.formatters.simple.format '{fmt}' cannot"
    )


@pytest.mark.slow
def test_the_job_log_is_written_and_a_rerun_into_a_fixed_folder_still_works(tmp_path, data_dir):
    run = tmp_path / "fixed"
    for _ in range(2):
        proc = run_cli(["ate.py", *trajectories(tmp_path), f"hydra.run.dir={run}"], tmp_path, data_dir)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert (run / "cli.log").is_file()  # Hydra's job log: <run>/<hydra.job.name>.log
