# Video with given poses: video's self-supervision (conf/regime/video.yaml) with the dataset's camera poses in
# place of the pose network (the synthetic world's, TUM RGB-D's groundtruth.txt): a check of the geometry and an
# upper bound of what the pose network can give, with metric scale from the poses themselves.
defaults:
  - /schema@_here_: regime # types: cream.settings.schemas.RegimeConfig
  - _self_
name: video_given
epochs: 3
tensor_epochs: 0
tensor_loss_weight: 1.0
video:
  offsets: [-1, 1] # source frames relative to the target, in frames of the sequence (non-zero integers)
  smoothness: 0.001 # edge-aware smoothness of the mean-normalised inverse depth
  poses: given # fixed by this regime: the dataset's camera-to-world poses (metric scale), no pose network
  teacher_weight: 0.1 # video_kd only
stage1: # this stage's optimiser (the student); null keeps the optim group's value
  lr: null
  weight_decay: null
  lr_step_epochs: null
  lr_gamma: null
