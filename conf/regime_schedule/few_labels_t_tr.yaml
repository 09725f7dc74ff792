# @package _global_
# experiment=few_labels, regime=t_tr: 2 tensor-loss epochs on every frame, then 2 depth epochs on the labelled ones
# (4 x steps_per_epoch steps in all: compute-matched with every other student)
regime:
  tensor_epochs: 2
  epochs: 2
