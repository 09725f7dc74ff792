# Checkpoints only (tests, batch jobs without a terminal).
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best-epoch{epoch:03d}
  auto_insert_metric_name: false
  monitor: val/delta1
  mode: max
  save_top_k: 1
  save_last: true
