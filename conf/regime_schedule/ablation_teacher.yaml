# @package _global_
# experiment=ablation, regime=teacher: a teacher worth learning from is trained on more than its students see.
# Twice the frames along each training room's walk (the students' 12 are its first 12: same rooms, same
# trajectories) and 8 epochs with the learning rate halved every 3: about 2.7x the students' optimiser steps.
regime:
  epochs: 8
  stage1:
    lr_step_epochs: 3
dataset:
  frames_per_scene: 24
