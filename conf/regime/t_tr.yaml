# T+TR: tensor loss for N1 epochs (paper: ~20), then transplant and freeze the solver and fine-tune with
# the depth loss for N2 epochs (paper: 5).
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: t_tr
tensor_epochs: 4 # N1
epochs: 2 # N2
tensor_loss_weight: 1.0
stage1: # the tensor-loss stage (N1): a fresh Adam and StepLR; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
stage2: # the depth stage (N2): a fresh Adam and StepLR again, so it never starts at a spent learning rate
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
