"""Reports of scored runs: one row per result (rows), rows over seeds (seeds), Table II, CSV, chart, W&B.

Shared by `python report.py` and `python eval.py` (which writes its own one-row table).
"""

__all__ = [
    # the modules other packages may import (cream.reporting.<module>); any other module is the package's own
    "curve",
    "ledger",
    "rows",
    "scaled",
    "seeds",
    "tables",
    "wandb_online",
]
