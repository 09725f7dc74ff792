# T, then Video+KD: stage 1 matches the teacher's penultimate tensor on every frame (T's Eq. 2, solver frozen);
# stage 2 is video_kd (video's self-supervised loss plus the teacher's depth on the same target frames, and the
# depth loss on labelled ones), the solver freed. The teacher comes as T's and kd's do (teacher.*, teacher.cache).
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: t_video_kd
tensor_epochs: 2 # stage 1, tensor loss
epochs: 2 # stage 2, video_kd
tensor_loss_weight: 1.0
distil_align: none # none: the teacher predicts metric depth; scale_shift: relative (aligned per image)
video:
  offsets: [-1, 1] # source frames relative to the target, in frames of the sequence (non-zero integers)
  smoothness: 0.001 # edge-aware smoothness of the mean-normalised inverse depth
  poses: net # net: a pose network trained with the student; given: the dataset's camera poses (metric)
  teacher_weight: 0.1 # the loss against the teacher's depth, beside the photometric loss's 1
stage1: # the tensor-loss stage: a fresh Adam and StepLR; null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
stage2: # the video_kd stage: a fresh Adam and StepLR again (the student and the pose network)
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
