model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best-epoch{epoch:03d}
  auto_insert_metric_name: false
  monitor: val/delta1 # keep the checkpoint with the best validation delta1
  mode: max
  save_top_k: 1
  enable_version_counter: false
  save_last: true # and always the last one
step_checkpoint: # last.ckpt every N optimiser steps too, so a kill repeats at most N steps
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  every_n_train_steps: ${checkpoint_every_n_steps}
  save_top_k: 0
  save_last: true
  enable_version_counter: false # both callbacks write the one last.ckpt
rich_progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
model_summary:
  _target_: lightning.pytorch.callbacks.RichModelSummary
  max_depth: 2
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step # after the stage switch at an epoch start, so a new stage's fresh lr is what is logged
depth_panels:
  _target_: cream.callbacks.DepthPanels
  num_images: 4 # validation images shown as RGB | ground truth | prediction
  every_n_epochs: 1
onnx_export:
  _target_: cream.callbacks.ExportOnTrainEnd # students only (skips regime=teacher), best checkpoint, into <run>/export/<hardware>/
  hardware: ${hardware} # train.py's hardware group (hardware=xavier_nx): opset, TensorRT op check, timing bundle
  resolutions: [[240, 320]] # [H, W]; one keeps train.py fast; null = the profile's four (python export.py does all)
  parity_tol: 1.0e-4 # ONNX Runtime vs PyTorch max |diff| in metres; null skips the check
  bundle: true # also write the trtexec timing bundle for the profile
throughput:
  _target_: cream.callbacks.ThroughputLog # images/s and an ETA in the log where stdout is no terminal (no progress bar)
  every_s: 30 # seconds between lines
  first_s: 15 # the first line after this many seconds of training
