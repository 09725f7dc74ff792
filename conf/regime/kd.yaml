# KD: output distillation, the baseline a reviewer expects (Hinton et al. 2015; Hu et al. 2021 for depth): the
# student regresses the teacher's depth on every training frame, labelled or not, plus the depth loss on the
# labelled ones. A relative-depth teacher: distil_align=scale_shift fits it to the student per image.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: kd
epochs: 3
tensor_epochs: 0
tensor_loss_weight: 1.0
distil_weight: 1.0 # the loss against the teacher's depth, beside the depth loss's 1
distil_align: none # none: the teacher predicts metric depth (cream's own, or a fitted head); scale_shift: relative
stage1: # this stage's optimiser; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
