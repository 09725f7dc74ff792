"""Plain functions the tests share (no fixtures: those live in tests/conftest.py).

helpers.config   ROOT, CONF, compose_cfg: the config a root script would run, every path in the test's folders
helpers.cli      run_cli: a root script in a child process, as a user runs it
helpers.trainer  quiet_trainer: a CPU Lightning Trainer for in-process tests
helpers.metrics  reference_metrics: the 8 depth metrics from their definitions (numpy)
helpers.data     tiny dataset trees in the real layouts (also used by benchmarks/bench_data.py)

Test modules import from here and from cream, never from another test module or from conftest.
"""
