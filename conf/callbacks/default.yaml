model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best-epoch{epoch:03d}
  auto_insert_metric_name: false
  monitor: val/delta1 # keep the checkpoint with the best validation delta1
  mode: max
  save_top_k: 1
  save_last: true # and always the last one
rich_progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
model_summary:
  _target_: lightning.pytorch.callbacks.RichModelSummary
  max_depth: 2
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
depth_panels:
  _target_: cream.callbacks.DepthPanels
  num_images: 4 # validation images shown as RGB | ground truth | prediction
  every_n_epochs: 1
