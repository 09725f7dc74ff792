"""Shared fixtures: one synthetic-world cache per test session, configs composed into the test's folders, the
session's two tiny trained runs. Plain helper functions live in tests/helpers/."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from omegaconf import DictConfig, open_dict

from helpers.config import compose_cfg

# Under pytest-xdist (-n N) the workers share the cores: one torch thread pool each, as wide as its share, and
# the same for the processes the tests start; threads that wait for a busy core slow training several times.
THREADS = max(1, min(2, os.cpu_count() or 1) // int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
if "PYTEST_XDIST_WORKER" in os.environ:
    os.environ["OMP_NUM_THREADS"] = str(THREADS)
torch.set_num_threads(THREADS)


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture
def make_cfg(tmp_path, data_dir):
    def make(overrides: list[str], root: Path | None = None) -> DictConfig:
        return compose_cfg(overrides, root or tmp_path, data_dir)

    return make


@pytest.fixture(scope="session")
def runs(tmp_path_factory, data_dir) -> dict[str, Path]:
    """A tiny teacher and a tiny R student (debug=fast, tested after fit), trained once per session for the
    eval, report and predict tests: {"root": their folder, "teacher" and "r": run folders, "teacher_file": the
    teacher's published weights (the path its metrics.json names)}."""
    import json

    from cream.tasks.train import train

    root = tmp_path_factory.mktemp("eval_runs")
    trained: dict[str, Path] = {"root": root}
    for regime in ("teacher", "r"):
        cfg = compose_cfg(["debug=fast", f"regime={regime}", "test_after_fit=true"], root, data_dir)
        with open_dict(cfg):
            cfg.paths.output_dir = str(root / f"run_{regime}")
        train(cfg)
        trained[regime] = root / f"run_{regime}"
    published = json.loads((trained["teacher"] / "metrics.json").read_text())["published_teacher"]
    trained["teacher_file"] = Path(published)
    return trained
