# @package _global_
# A seconds-long run of the whole pipeline: tiny world, one epoch per stage, no experiment logger.
defaults:
  - override /logger: none
  - override /callbacks: minimal
dataset:
  height: 48
  width: 64
  batch_size: 4
  eval_batch_size: 6
regime:
  epochs: 1
trainer:
  log_every_n_steps: 1
  enable_progress_bar: false
  enable_model_summary: false
