"""Hydra composition against conf/ with every path inside the test's folders."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, open_dict

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf"


def compose_cfg(
    overrides: list[str], root: Path, data_dir: Path, name: str = "train", hydra: bool = False
) -> DictConfig:
    """The config `python train.py <overrides>` would run, with every path inside `root` (hydra=True: with
    the `hydra` node, as Hydra composes it before building its callbacks, logging and launcher)."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=name, overrides=overrides, return_hydra_config=hydra)
    with open_dict(cfg):
        cfg.paths.root_dir = str(root)
        cfg.paths.data_dir = str(data_dir)
        cfg.paths.output_dir = str(root / "run")
    return cfg
