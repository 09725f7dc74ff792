"""Train a cream model: `python train.py [regime=r|t|tr|t_tr|teacher] [dataset=...] [key=value ...]`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("train")
