# @package _global_
# experiment=few_labels, regime=t_video_kd: 2 tensor-loss epochs on every frame, then 2 video_kd epochs on the
# windows (4 x steps_per_epoch steps in all: compute-matched with every other student)
regime:
  tensor_epochs: 2
  epochs: 2
