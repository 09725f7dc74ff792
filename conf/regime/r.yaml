# R: MSRA-initialised student trained with the depth loss alone (Eq. 1).
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: r
epochs: 3 # the main job: 3 x 1,200 frames of 96x72 in under 5 minutes on a 2-core CPU
tensor_epochs: 0
tensor_loss_weight: 1.0
stage1: # this stage's optimiser; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
