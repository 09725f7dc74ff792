"""Hydra entry points with one-line errors: shared by train.py and the other root scripts."""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from cream.config import CONF_DIR, check_overrides
from cream.errors import exit_on_error


def run(task: Callable[[DictConfig], object], config_name: str) -> None:
    """Pre-check the overrides, then hand over to Hydra (which also handles -m multiruns)."""
    exit_on_error(check_overrides)(sys.argv[1:])

    @hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name=config_name)
    def main(cfg: DictConfig) -> None:
        exit_on_error(task)(cfg)

    main()


class CheckWritable(Callback):
    """Hydra callback: stop with one line if the run folder cannot be written, before Hydra makes it."""

    def _check(self, config: DictConfig, key: str) -> None:
        HydraConfig.instance().set_config(config)  # so ${hydra:...} in the folder name resolves
        folder = Path(str(OmegaConf.select(config, key)))
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                pass
        except OSError as err:
            print(
                f"error: output folder {folder} is not writable ({err.strerror or err}); "
                "set paths.log_dir=<a writable folder> (or hydra.run.dir=...)",
                file=sys.stderr,
                flush=True,
            )
            sys.exit(2)

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config, "hydra.sweep.dir")
