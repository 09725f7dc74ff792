# Weights & Biases, offline by default: runs land under the run folder; `wandb sync` uploads them later.
wandb:
  _target_: cream.reporting.wandb_online.WandbLogger # Lightning's WandbLogger; online: a key is checked first
  project: cream
  offline: true # no account, no network; set false (and `wandb login`) to stream online
  init_timeout: 30 # online: seconds to wait for the W&B server, then the run logs offline with one warning
  save_dir: ${paths.output_dir}
  group: ${experiment_name} # one experiment = one group
  job_type: ${regime.name} # one regime = one job type
  name: ${regime.name}-${dataset.name}-s${seed}
  tags: ["${dataset.name}", "${regime.name}", "${model.name}"]
  log_model: false
