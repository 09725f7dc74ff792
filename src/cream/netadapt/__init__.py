"""prune.py's NetAdapt-style search: the search state (data, fine-tuning, timing on a backend, the
latency table, proposals: search.py) and what it writes (the Pareto points, pruned.ckpt and
pareto.json/.md/.png: pareto_outputs.py). The latency tables and block timing are cream.export's (the Jetson
bundles write them too)."""
