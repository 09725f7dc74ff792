"""Compare runs as the paper's Table II: `python report.py runs=logs/train/multiruns/<time>`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("report")
