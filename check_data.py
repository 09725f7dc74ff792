"""Check a dataset before training: `python check_data.py dataset=<name> dataset.root=<folder> [dump=N]`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.cli import run  # noqa: E402
from cream.tasks.check_data import check_data  # noqa: E402

if __name__ == "__main__":
    run(check_data, "check_data")
