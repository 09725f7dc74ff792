# TUM RGB-D sequence folders as they ship (rgb/, depth/, rgb.txt, depth.txt, groundtruth.txt).
defaults:
  - /schema/dataset@_here_: tum # types: cream.settings.dataset_schemas
  - augment: default # dataset.augment.*: conf/dataset/augment/ (default, none)
  - _self_
name: tum
root: ${paths.data_dir}/tum # the folder holding the sequence folders
sequences: # which sequence folders form each split
  train: [rgbd_dataset_freiburg1_desk, rgbd_dataset_freiburg1_room, rgbd_dataset_freiburg2_desk]
  val: [rgbd_dataset_freiburg1_xyz]
  test: [rgbd_dataset_freiburg3_long_office_household]
max_dt: 0.02 # greedy nearest-timestamp rgb/depth pairing within this many seconds
pose_max_gap: 0.1 # poses are interpolated between groundtruth entries at most this far apart (else NaN)
depth_scale: 5000.0 # PNG value / depth_scale = metres
frame_step: 1 # keep every n-th paired frame (consecutive frames at 30 Hz are near duplicates)
bag: null # TUM's own bags: a sequence's .bag (the sequence of that name reads it) or a folder of <sequence>.bag; relative: under root; null: the sequence folders
bag_pose_frames: [world, openni_rgb_optical_frame] # a bag without <sequence>-groundtruth.txt beside it: the poses of the 2nd frame in the 1st on its /tf (TUM's mocap world and the colour camera)
intrinsics: null # [fx, fy, cx, cy]; null: freiburg1/2/3 calibration picked from the sequence name
height: 240 # network input, 320x240 as for NYU (divisible by 8)
width: 320
min_depth: 0.001 # evaluation (and loss) caps in metres
max_depth: 10.0
crop: null # no evaluation crop
crop_fractional: false
batch_size: 12 # the paper's batch size
eval_batch_size: 12
num_workers: 4 # loader processes
hflip: true # random horizontal flip in training (updates K and the pose)
labelled_fraction: 1.0 # of the training split, the part whose depth trains (its first frames); the rest is unlabelled
unlabelled: null # extra frames without depth: a folder of images, a video file or a ROS bag (T's tensor stage and kd read them)
unlabelled_topic: null # a bag given as unlabelled: its colour topic (null: the bag's one colour topic)
unlabelled_step: 1 # keep every n-th unlabelled frame (a long video)
unlabelled_intrinsics: null # [fx, fy, cx, cy] of the unlabelled frames in the file's pixels: regime=video reads them as a sequence
max_image_pixels: 50000000 # an image or video frame of more pixels is refused before decoding (null: no cap)
skip_corrupt: false # true: skip (and count in the log) missing or corrupt training samples instead of failing
limit: {train: null, val: null, test: null} # frames per split (>= 1; null: all), e.g. 'dataset.limit={train: 24}'
