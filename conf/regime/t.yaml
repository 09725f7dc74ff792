# T: stage 1 matches the teacher's penultimate tensor (Eq. 2, solver frozen); stage 2 frees the solver
# and fine-tunes everything with the depth loss.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: t
tensor_epochs: 4 # stage 1, tensor loss
epochs: 2 # stage 2, depth loss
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
