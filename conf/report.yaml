# cream report: `python report.py runs=<multirun folder>` or `runs=[<run or eval folder>,...]`
# Writes the paper's Table II/III layout (teacher as the baseline row) as report.md and report.csv, a bar chart
# (report.png) and report.json; each folder's metrics.json comes from train.py or eval.py.
defaults:
  - paths: default
  - hydra: default
  - _self_ # last, so the output folder below replaces the training one

task_name: report # top folder under logs/
runs: ??? # a multirun folder (logs/train/multiruns/<time>), one run/eval folder, or a list of them
title: null # a heading for report.md (and the W&B run name), e.g. "Table II, NYUv2"
allow_mixed: false # rows scored under different protocols: false refuses; true prints the protocol per row
wandb:
  enabled: true # also log the table (wandb.Table, per seed too) and the chart to Weights & Biases, offline by default
  offline: true # no account, no network: the run lands in the output folder; `wandb sync` uploads it
  init_timeout: 30 # online: seconds to wait for the W&B server, then the run logs offline with one warning
  project: cream # W&B project
  group: null # W&B group; null: the experiment of the runs (their metrics.json), so it sits in the ablation's group

hydra:
  run: # as conf/hydra/default.yaml, without a regime or dataset in the name
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}
