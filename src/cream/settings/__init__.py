"""The settings layer: every check of a config key, in one place, below everything that is configured.

Modules: schemas (the ConfigStore schemas: regime, hardware, slam; dataset_schemas: the datasets'), nodes
(reading a node: missing keys, plain containers), ranges (a dataset node's numbers), checks (every other
key's value: seed, optim, loss, teacher, trainer, output folders), composed (the regime and dataset nodes
typed and checked across keys), targets (the `_target_` allow-list and building callbacks and loggers),
run_keys (what `${cream_sweep:}` and `${cream_key:...}` compute), hardware (a hardware profile,
resolutions), scoring (eval.py's: EvalSettings), data_check (check_data.py's), training (train.py's:
TrainSettings, TeacherSettings, the teacher's own run inside a student's job), deploy (predict.py's,
bench.py's, export.py's), prune_keys (prune.py's), slam_keys (slam.py's, the sequence sources'), report_keys
(report.py's and the W&B settings), video_keys (regime.video.*, the video regimes'). Each command turns
its composed config into its small frozen settings there, once. Importing the package registers the
schemas in Hydra's ConfigStore, as the commands need before Hydra composes (the resolvers:
cream.resolvers.register_resolvers, at start-up). It imports only the ground floor (cream.errors,
cream.typed, cream.regime_table, cream.registry, ...) and the Hydra glue (cream.hydra_guard,
cream.logging_guard), so every package can import its frozen types.
"""

from cream.settings import schemas  # noqa: F401  (registers the schemas)

__all__ = [
    # the modules other packages may import (cream.settings.<module>)
    "checks",
    "composed",
    "data_check",
    "dataset_schemas",
    "deploy",
    "hardware",
    "nodes",
    "prune_keys",
    "ranges",
    "report_keys",
    "run_keys",
    "schemas",
    "scoring",
    "slam_keys",
    "targets",
    "training",
    "video_keys",
]
