# Video: self-supervision from the training split's own ordered frames (monodepth2): the student's depth and a
# pose network trained with it warp the source frames at regime.video.offsets into the target view; the
# photometric loss (auto-masked, per-pixel minimum over the sources) plus edge-aware smoothness, and the depth
# loss on the labelled frames beside it (their depth is the metric scale). poses=given uses the dataset's
# camera poses instead of the pose network. The pose network is never part of the student's checkpoint.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: video
epochs: 3
tensor_epochs: 0
tensor_loss_weight: 1.0
video:
  offsets: [-1, 1] # source frames relative to the target, in frames of the sequence (non-zero integers)
  smoothness: 0.001 # edge-aware smoothness of the mean-normalised inverse depth
  poses: net # net: a pose network trained with the student; given: the dataset's camera poses (metric)
  teacher_weight: 0.1 # video_kd only
stage1: # this stage's optimiser (the student and the pose network); null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
