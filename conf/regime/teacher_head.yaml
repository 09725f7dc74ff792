# Fit the CReaM head of a pretrained teacher (teacher=hf or teacher=module) with the depth loss; the source
# network stays frozen. Students of t, tr and t_tr fit it themselves (teacher.head_epochs) when it is missing.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: teacher_head
epochs: 3
tensor_epochs: 0
tensor_loss_weight: 1.0
stage1: # this stage's optimiser; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
