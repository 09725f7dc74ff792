"""Hydra composition against conf/ with every path inside the test's folders."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, open_dict

import cream.settings  # noqa: F401  (registers the ConfigStore schemas conf/ names, as the commands do)
from cream.resolvers import register_resolvers

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf"


_APP: list = []  # the Hydra instance hydra_app() initialised


def hydra_app():
    """Hydra initialised on conf/ once per test process (again only if a test replaced it): composing
    hundreds of configs without re-initialising each time. cream's resolvers are registered first, as
    cream.cli.run does at start-up."""
    register_resolvers()
    global_hydra = GlobalHydra.instance()
    if not (_APP and global_hydra.is_initialized() and global_hydra.hydra is _APP[0]):
        global_hydra.clear()
        initialize_config_dir(config_dir=str(CONF), version_base="1.3")
        _APP[:] = [global_hydra.hydra]
    return global_hydra.hydra


def config_groups() -> list[str]:
    """Every config group: each folder of conf/ holding option files (hydra/ is Hydra's own)."""
    dirs = (p for p in CONF.iterdir() if p.is_dir() and p.name != "hydra")
    return sorted(p.name for p in dirs if any(p.glob("*.yaml")))


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def compose_cfg(
    overrides: list[str], root: Path, data_dir: Path, name: str = "train", hydra: bool = False
) -> DictConfig:
    """The config `python train.py <overrides>` would run, with every path inside `root` (hydra=True: with
    the `hydra` node, as Hydra composes it before building its callbacks, logging and launcher)."""
    hydra_app()
    cfg = compose(config_name=name, overrides=overrides, return_hydra_config=hydra)
    with open_dict(cfg):
        cfg.paths.root_dir = str(root)
        cfg.paths.data_dir = str(data_dir)
        cfg.paths.output_dir = str(root / "run")
    return cfg


def composition_message(overrides: list[str], name: str = "train") -> str:
    """The one line a command prints when Hydra refuses to compose these overrides (cream.cli's message)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from cream.cli import composition_error

    hydra_app()
    try:
        compose(config_name=name, overrides=overrides)
    except (HydraException, OmegaConfBaseException) as err:
        return composition_error(err)
    raise AssertionError(f"{overrides} composed")
