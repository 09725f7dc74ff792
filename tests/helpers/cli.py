"""The root scripts in a child process, as a user runs them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from helpers.config import ROOT


def run_cli(
    args: list[str], root: Path, data_dir: Path, timeout: int = 300, stdin: str | None = None
) -> subprocess.CompletedProcess:
    """Run a root script as a user would, with logs and data inside the test's folders (`stdin`: what a
    user would type at a prompt)."""
    env = {**os.environ, "CREAM_ROOT": str(root), "WANDB_SILENT": "true"}
    cmd = [sys.executable, str(ROOT / args[0]), *args[1:], f"paths.data_dir={data_dir}"]
    return subprocess.run(
        cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout, input=stdin
    )
