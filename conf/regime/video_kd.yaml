# Video+KD: video's self-supervised loss plus the teacher's depth on the same target frames (NimbleD's recipe),
# weighted by regime.video.teacher_weight; the teacher comes as kd's does (teacher.*, teacher.cache), and a
# relative-depth teacher takes distil_align=scale_shift.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: video_kd
epochs: 3
tensor_epochs: 0
tensor_loss_weight: 1.0
distil_align: none # none: the teacher predicts metric depth; scale_shift: relative (aligned per image)
video:
  offsets: [-1, 1] # source frames relative to the target, in frames of the sequence (non-zero integers)
  smoothness: 0.001 # edge-aware smoothness of the mean-normalised inverse depth
  poses: net # net: a pose network trained with the student; given: the dataset's camera poses (metric)
  teacher_weight: 0.1 # the loss against the teacher's depth, beside the photometric loss's 1
stage1: # this stage's optimiser (the student and the pose network); null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
