"""Depth for an image, a folder, a video or a camera: `python predict.py ckpt=PATH input=...`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("predict")
