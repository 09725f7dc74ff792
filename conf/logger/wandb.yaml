# Weights & Biases, offline by default: runs land under the run folder; `wandb sync` uploads them later.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: cream
  offline: true # no account, no network; set false (and log in) to stream online
  save_dir: ${paths.output_dir}
  group: ${experiment_name} # one experiment = one group
  job_type: ${regime.name} # one regime = one job type
  name: ${regime.name}-${dataset.name}-s${seed}
  tags: ["${dataset.name}", "${regime.name}", "${model.name}"]
  log_model: false
