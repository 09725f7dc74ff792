# TR: the teacher's solver is transplanted into the student and frozen; the depth loss trains the rest.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: tr
epochs: 6
tensor_epochs: 0
tensor_loss_weight: 1.0
stage1: # this stage's optimiser; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
