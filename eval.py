"""Score a checkpoint: `python eval.py ckpt=PATH [dataset=...] [flip_tta=true] [diagnostics.teacher=auto]`."""

import os

os.environ.setdefault("CREAM_ROOT", os.path.dirname(os.path.abspath(__file__)))

from cream.__main__ import launch  # noqa: E402

if __name__ == "__main__":
    launch("eval")
