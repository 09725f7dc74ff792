"""Check a dataset before training: `python check_data.py dataset=<name> dataset.root=<folder> [dump=N]`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("check_data")
