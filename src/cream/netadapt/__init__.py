"""prune.py's NetAdapt-style search: the search state (data, fine-tuning through the DepthModule, timing on
a backend, proposals: search.py), the steps from the starting network to the target (steps.py), the latency
tables (latency_table.py, stdlib-only: the Jetson bundle carries it) and how their entries are timed, fitted
and written as block files for a device (block_timing.py), and what a search writes (the Pareto points,
pruned.ckpt and pareto.json/.md/.png: pareto_outputs.py)."""

__all__ = [
    # the modules other packages may import (cream.netadapt.<module>); any other module is the package's own
    "block_timing",
    "latency_table",
    "pareto_outputs",
    "search",
    "steps",
]
