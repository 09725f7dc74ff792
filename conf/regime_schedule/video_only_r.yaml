# @package _global_
# experiment=video_only, regime=r: R with the world's 5 % of labelled frames, 4 epochs of steps_per_epoch steps
regime:
  epochs: 4
