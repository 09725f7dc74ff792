# Train the large teacher with the depth loss; it is published to teacher.checkpoint for the students.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: teacher
epochs: 6 # depth-loss epochs
tensor_epochs: 0
tensor_loss_weight: 1.0
stage1: # this stage's optimiser; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
