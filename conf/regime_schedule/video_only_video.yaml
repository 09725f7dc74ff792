# @package _global_
# experiment=video_only, regime=video: not a single depth label; 4 epochs of steps_per_epoch steps (compute-matched)
regime:
  epochs: 4
dataset:
  labelled_fraction: 0.0
