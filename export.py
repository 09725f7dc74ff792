"""Export a trained student for a hardware profile: `python export.py ckpt=PATH hardware=tx2`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.cli import run  # noqa: E402
from cream.tasks.export import export  # noqa: E402

if __name__ == "__main__":
    run(export, "export")
