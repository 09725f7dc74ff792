"""Score two trajectory files (TUM or KITTI format): `python ate.py est=PATH ref=PATH [alignment=sim3]`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("ate")
