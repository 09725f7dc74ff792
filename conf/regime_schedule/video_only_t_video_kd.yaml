# @package _global_
# experiment=video_only, regime=t_video_kd: not a single depth label; 2 tensor-loss epochs on every frame, then
# 2 video_kd epochs on the windows (4 x steps_per_epoch steps in all: compute-matched)
regime:
  tensor_epochs: 2
  epochs: 2
dataset:
  labelled_fraction: 0.0
