"""Export a trained student for a hardware profile: `python export.py ckpt=PATH hardware=tx2`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("export")
