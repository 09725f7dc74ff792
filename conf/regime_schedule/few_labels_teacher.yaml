# @package _global_
# experiment=few_labels, regime=teacher: the pool teacher trained by hand as a student trains it on demand
# (keep these equal to teacher.pool in conf/experiment/few_labels.yaml): its 300-scene pool, every frame
# labelled, one pass an epoch, at the pool's seed.
seed: 0
steps_per_epoch: null
regime:
  epochs: 4
dataset:
  train_split: pool
  labelled_fraction: 1.0
