"""Hydra entry points with one-line errors: shared by train.py and the other root scripts."""

from __future__ import annotations

import sys
from collections.abc import Callable

import hydra
from omegaconf import DictConfig

from cream.config import CONF_DIR, check_overrides
from cream.errors import exit_on_error


def run(task: Callable[[DictConfig], object], config_name: str) -> None:
    """Pre-check the overrides, then hand over to Hydra (which also handles -m multiruns)."""
    exit_on_error(check_overrides)(sys.argv[1:])

    @hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name=config_name)
    def main(cfg: DictConfig) -> None:
        exit_on_error(task)(cfg)

    main()
