"""Prune the student to a latency target on one backend: `python prune.py ckpt=PATH target_fps=N`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("prune")
