# R with every training frame labelled (dataset.labelled_fraction ignored): the upper bound of a few-labels
# experiment, what the unlabelled frames would give if someone labelled them.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: r_all
epochs: 3
tensor_epochs: 0
tensor_loss_weight: 1.0
stage1: # this stage's optimiser; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
