"""cream.hydra_private: the installed Hydra and OmegaConf are releases its private uses were checked against,
pyproject.toml pins that range, and each use still finds what it relies on; cream's resolvers are
registered at start-up, once, by cream.resolvers alone."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib.metadata import version

import pytest
from omegaconf import OmegaConf
from packaging.specifiers import SpecifierSet
from packaging.version import Version

from cream import hydra_private
from cream.resolvers import RESOLVERS, register_resolvers
from helpers.config import CONF, ROOT, compose_cfg

RECHECK = (
    "re-check each use in src/cream/hydra_private.py (and run tests/test_hydra_private.py, "
    "tests/test_hardening3_hydra.py, tests/test_hardening3_cli.py) against it, then add it to {name} "
    "and widen the {package} pin in pyproject.toml"
)


@pytest.mark.parametrize(
    ("package", "checked", "name"),
    [
        ("hydra-core", hydra_private.CHECKED_HYDRA, "CHECKED_HYDRA"),
        ("omegaconf", hydra_private.CHECKED_OMEGACONF, "CHECKED_OMEGACONF"),
    ],
)
def test_the_installed_release_is_one_cream_checked(package, checked, name):
    installed = version(package)
    assert installed in checked, (
        f"{package} {installed} is installed, but cream.hydra_private was checked against "
        f"{', '.join(checked)} only: " + RECHECK.format(name=name, package=package)
    )


@pytest.mark.parametrize(
    ("package", "checked"),
    [("hydra-core", hydra_private.CHECKED_HYDRA), ("omegaconf", hydra_private.CHECKED_OMEGACONF)],
)
def test_pyproject_pins_the_checked_range(package, checked):
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (spec,) = [d.removeprefix(package) for d in deps if re.match(rf"{package}\b", d)]
    pinned = SpecifierSet(spec)
    oldest = min(map(Version, checked))
    assert all(pinned.contains(v) for v in checked), f"{package}{spec} refuses a checked release {checked}"
    assert not pinned.contains(f"{oldest.major}.{oldest.minor}.{oldest.micro - 1}" if oldest.micro else "0")
    assert not pinned.contains(f"{oldest.major}.{oldest.minor + 1}.0"), f"{package}{spec}: no upper bound"


def test_hydras_parser_still_has_the_flags_check_flags_reads():
    args = hydra_private.args_parser().parse_args(
        ["--experimental-r", "x.pickle", "-cd", "/a", "-cp", "/b", "seed=1", "-m"]
    )
    assert (args.experimental_rerun, args.config_dir, args.config_path) == ("x.pickle", "/a", "/b")
    assert args.overrides == ["seed=1"] and args.multirun


def test_an_unset_env_copy_variable_is_still_told_apart(tmp_path, data_dir, monkeypatch):
    """Hydra still lets a bare KeyError out of its private composition for hydra.job.env_copy."""
    monkeypatch.delenv("CREAM_NOT_SET_X", raising=False)
    with pytest.raises(KeyError) as caught:
        compose_cfg(
            ["est=a.txt", "ref=b.txt", "+hydra.job.env_copy=[CREAM_NOT_SET_X]"], tmp_path, data_dir, "ate"
        )
    assert hydra_private.is_env_copy_error(caught.value)
    assert not hydra_private.is_env_copy_error(KeyError("CREAM_NOT_SET_X"))


def test_the_composition_wrapper_sees_every_config_and_is_undone(tmp_path, data_dir):
    seen = []

    def wrapper(load):
        def wrapped(*args, **kwargs):
            cfg = load(*args, **kwargs)
            seen.append(OmegaConf.select(cfg, "regime.name"))
            return cfg

        return wrapped

    try:
        hydra_private.wrap_composition(wrapper)
        hydra_private.wrap_composition(wrapper)  # once per process
        compose_cfg(["regime=r"], tmp_path, data_dir)
        assert seen == ["r"]
    finally:
        hydra_private.restore()
    compose_cfg(["regime=r"], tmp_path, data_dir)
    assert seen == ["r"]


def test_every_hydra_module_that_configures_logging_is_wrapped_and_undone():
    import importlib

    import hydra.core.utils

    original = hydra.core.utils.configure_log
    calls = []

    def wrapper(configure):
        def wrapped(*args, **kwargs):
            calls.append(args)
            return configure(*args, **kwargs)

        return wrapped

    try:
        hydra_private.wrap_configure_log(wrapper)
        for name in hydra_private.CONFIGURE_LOG_CALLERS:  # each still calls it by the name it imported
            module = importlib.import_module(name)
            assert module.configure_log is not original and module.configure_log.__name__ == "wrapped", name
    finally:
        hydra_private.restore()
    assert all(
        importlib.import_module(n).configure_log is original for n in hydra_private.CONFIGURE_LOG_CALLERS
    )


def test_hydras_own_launcher_and_sweeper_live_where_the_allow_list_says(tmp_path, data_dir):
    cfg = compose_cfg([], tmp_path, data_dir, hydra=True)
    for key in ("hydra.launcher._target_", "hydra.sweeper._target_"):
        assert str(OmegaConf.select(cfg, key)).startswith(hydra_private.CORE_PLUGINS + "."), key
    from cream.settings.targets import check_config

    check_config(cfg)  # the `_target_` allow-list lets Hydra's own through by that prefix


def test_a_nodes_key_and_root(tmp_path, data_dir):
    cfg = compose_cfg([], tmp_path, data_dir, hydra=True)
    assert hydra_private.node_key(cfg.hydra.job_logging) == "job_logging"
    assert hydra_private.node_root(cfg.hydra.hydra_logging) is cfg


# ----- the resolvers ----------------------------------------------------------------------------------------
def test_every_resolver_conf_names_is_registered_by_cream_resolvers():
    named = {m for p in CONF.rglob("*.yaml") for m in re.findall(r"\$\{(cream_\w+):", p.read_text())}
    assert named and named <= set(RESOLVERS), named - set(RESOLVERS)


def test_registering_twice_changes_nothing():
    register_resolvers()
    register_resolvers()
    cfg = OmegaConf.create({"a": "${cream_key:/x/model}", "b": "${cream_sweep:}"})
    assert cfg.a.startswith("model-") and cfg.b == "single"


@pytest.mark.slow
def test_no_import_registers_a_resolver():
    """Importing cream's modules (the commands' too) registers nothing: cream.cli.run does, at start-up."""
    code = (
        "import cream.cli, cream.settings, cream.tasks.evaluate, cream.tasks.train\n"
        "from omegaconf import OmegaConf\nfrom cream.resolvers import RESOLVERS\n"
        "print([n for n in RESOLVERS if OmegaConf.has_resolver(n)])\n"
        "from cream.resolvers import register_resolvers\nregister_resolvers()\n"
        "print(all(OmegaConf.has_resolver(n) for n in RESOLVERS))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.split() == ["[]", "True"], out.stderr[-2000:]
