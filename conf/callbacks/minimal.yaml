# Checkpoints only (tests, batch jobs without a terminal).
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best-epoch{epoch:03d}
  auto_insert_metric_name: false
  monitor: val/delta1
  mode: max
  save_top_k: 1
  enable_version_counter: false
  save_last: true
step_checkpoint: # last.ckpt every N optimiser steps too, so a kill repeats at most N steps
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  every_n_train_steps: ${checkpoint_every_n_steps}
  save_top_k: 0
  save_last: true
  enable_version_counter: false # both callbacks write the one last.ckpt
