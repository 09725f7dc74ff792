"""Table V on this machine for every available backend: `python bench.py ckpt=PATH|null`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.cli import run  # noqa: E402
from cream.tasks.bench import bench  # noqa: E402

if __name__ == "__main__":
    run(bench, "bench")
