# @package _global_
# experiment=few_labels, regime=video_given: 4 epochs of steps_per_epoch steps (compute-matched with every other student)
regime:
  epochs: 4
